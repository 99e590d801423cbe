#!/usr/bin/env bash
# The main job: set up, then run the rig on the paper's parameters end to end and write
# the report (out/rig/report.md with PNG plots and CSV). Arguments go to the launcher,
# e.g. scripts/rig.sh --freqs-hz 1.3 10.6 --dwell-s 10; see `scripts/rig.sh --help`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
source "$root/scripts/env.sh"
cd "$root"
exec python -m skyhook_bringup.launcher "$@"
