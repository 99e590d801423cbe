#!/usr/bin/env bash
# paper_figures: reproduce the paper's figures (averaging, delayed numerics, stability,
# Floquet comparison) into out/paper, or --out DIR. Sets itself up first.
# Example: bash scripts/paper.sh --delay-model paper --tau-s 0.01 --quick
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
source "$root/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$root/ros2_ws/install/skyhook_analysis/lib/skyhook_analysis/paper_figures" "$@"
