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
    sys.path.insert(0, str(ROOT / 'scripts'))
    import render_docs
    for page, table in render_docs.parameter_tables().items():
        text = (ROOT / 'docs' / 'nodes' / page).read_text(encoding='utf-8')
        rows = [line for line in table.splitlines() if line.startswith('| `')]
        assert rows and all(row in text for row in rows), page


def test_readme_is_a_guide_of_at_most_12_kb_that_starts_with_the_two_commands():
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(readme.encode()) <= 12 * 1024
    first_block = readme.split('```')[1]
    assert 'scripts/rig.sh' in first_block and 'scripts/test.sh' in first_block
