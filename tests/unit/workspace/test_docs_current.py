"""The generated parameter tables in docs/nodes/ match the nodes' specs, and the README stays a guide."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def test_parameter_tables_are_current():
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'render_docs.py'), '--check'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_every_declared_parameter_is_in_its_node_page():
    from skyhook_analysis.parameters import ANALYSIS
    from skyhook_controller.parameters import CONTROLLER
    from skyhook_plant.parameters import PLANT, ROAD
    from skyhook_recording.parameters import LIVE_VIEW, RECORDER, REPLAY
    pages = {'road_node': ROAD, 'plant_node': PLANT, 'controller_node': CONTROLLER, 'analysis_node': ANALYSIS,
             'recorder_node': RECORDER, 'replay_node': REPLAY, 'live_view_node': LIVE_VIEW}
    for page, spec in pages.items():
        text = (ROOT / 'docs' / 'nodes' / f'{page}.md').read_text(encoding='utf-8')
        rows = [line for line in spec.markdown().splitlines() if line.startswith('| `')]
        assert len(rows) == len(spec.parameters) and all(row in text for row in rows), page


def test_readme_is_a_guide_of_at_most_12_kb_that_starts_with_the_two_commands():
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(readme.encode()) <= 12 * 1024
    first_block = readme.split('```')[1]
    assert 'scripts/rig.sh' in first_block and 'scripts/test.sh' in first_block
