# Source this to get the workspace environment: the venv's tools first on PATH and the
# colcon install overlay (AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH).
_hmt_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$_hmt_root/.venv/bin:$PATH"
# shellcheck disable=SC1091
source "$_hmt_root/install/setup.bash"
# numba's compiled kernels, kept with the build: a rebuild clears them (numba's own cache does not
# notice when a kernel's callee in another file changes).
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$_hmt_root/build/numba-cache}"
# Faster Fast DDS discovery announcements for a graph on one host (see the file's comment).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_hmt_root/src/hybrid_mt_bringup/config/fastdds_single_host.xml}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _hmt_root
