import sys
from pathlib import Path

# Test helpers beside the test folders (topic_probe) import as top-level modules, and so does
# benchmarks/soak.py, whose RecordedRig starts the recorded closed-loop rig for these tests too.
_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(_ROOT / 'tests'))
sys.path.insert(0, str(_ROOT / 'benchmarks'))
