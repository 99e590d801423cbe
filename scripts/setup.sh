#!/usr/bin/env bash
# Set up skyhook rig on this machine: a project-local Python 3.12 venv with the pinned
# dependencies, then `colcon build` of the ROS 2 workspace (the layout `ros2 run` uses).
# Idempotent: a second run only rebuilds what changed. Source scripts/env.sh afterwards.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"

find_python312() {
  local candidate
  for candidate in "${SKYHOOK_PYTHON:-}" python3.12 "$(PYENV_VERSION=3.12 pyenv which python3.12 2>/dev/null || true)" \
      /root/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
    [ -n "$candidate" ] || continue
    if "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then
      command -v "$candidate" || echo "$candidate"
      return 0
    fi
  done
  return 1
}

if [ ! -x "$venv/bin/python" ]; then
  python312="$(find_python312)" || { echo "setup: Python 3.12 not found (set SKYHOOK_PYTHON=/path/to/python3.12)" >&2; exit 1; }
  echo "setup: creating $venv with $python312"
  "$python312" -m venv "$venv"
fi

req_stamp="$venv/.skyhook-requirements"
req_hash="$(cat "$root/requirements.txt" "$root/constraints.txt" | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$req_stamp" 2>/dev/null)" != "$req_hash" ]; then
  echo "setup: installing pinned dependencies into .venv"
  # uv (pinned in constraints.txt, into the venv) installs the same set twice as fast as
  # pip; pip does it where uv cannot be installed. Bytecode is compiled at install, as pip
  # does: every node and test process imports rclpy and numpy, and a caller's
  # PYTHONDONTWRITEBYTECODE would otherwise make each of them compile the sources anew.
  if "$venv/bin/python" -m pip install --quiet --disable-pip-version-check uv -c "$root/constraints.txt" >/dev/null 2>&1; then
    "$venv/bin/uv" pip install --quiet --compile-bytecode --python "$venv/bin/python" \
      -r "$root/requirements.txt" -c "$root/constraints.txt"
  else
    echo "setup: uv not available, installing with pip"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
      -r "$root/requirements.txt" -c "$root/constraints.txt"
  fi
  echo "$req_hash" > "$req_stamp"
fi

ws="$root/ros2_ws"
build_stamp="$ws/install/.skyhook-sources"
src_hash="$(cd "$ws/src" && find . -type f \( -name '*.xml' -o -name 'setup.py' -o -name 'setup.cfg' -o -path '*/resource/*' -o -path '*/launch/*' -o -path '*/config/*' -o -path '*/campaigns/*' \) -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
src_hash="$src_hash-$(cd "$ws/src" && find . -name '*.py' | sort | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$build_stamp" 2>/dev/null)" != "$src_hash" ]; then
  echo "setup: colcon build (symlink install) of ros2_ws"
  (
    cd "$ws"
    export PATH="$venv/bin:$PATH"
    colcon --log-base log build --symlink-install --event-handlers console_cohesion- summary- >build.log 2>&1 \
      || { cat build.log >&2; echo "setup: colcon build failed (log above)" >&2; exit 1; }
  )
  echo "$src_hash" > "$build_stamp"
fi
