# Source this to get the workspace environment: the venv's tools first on PATH and the
# colcon install overlay (AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH).
_hmt_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$_hmt_root/.venv/bin:$PATH"
# shellcheck disable=SC1091
source "$_hmt_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _hmt_root
