# Source this file (bash) to use skyhook rig from a shell: the project's venv, the built
# ROS 2 workspace (as `source install/setup.bash` would) and discovery kept on this host.
# Run scripts/setup.sh first.
_skyhook_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export VIRTUAL_ENV="$_skyhook_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export SKYHOOK_ROOT="$_skyhook_root"
# The wheels' ROS packages (rclpy, the message packages) live in the venv's ament index:
# on AMENT_PREFIX_PATH, ros2cli and ament_index see them (`ros2 interface show`).
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
# colcon's setup scripts read unset variables; keep them out of a caller's `set -u`.
case $- in *u*) _skyhook_nounset=1; set +u ;; *) _skyhook_nounset= ;; esac
COLCON_CURRENT_PREFIX="$_skyhook_root/ros2_ws/install" . "$_skyhook_root/ros2_ws/install/local_setup.sh"
[ -n "$_skyhook_nounset" ] && set -u
unset _skyhook_root _skyhook_nounset
