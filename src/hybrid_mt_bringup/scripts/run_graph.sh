#!/usr/bin/env bash
# Start the hybrid machine tool graph node by node with `ros2 run`, the way a user scripts it.
#
#   run_graph.sh [trajectory] [allocation_strategy] [clock_mode]
#   e.g. run_graph.sh three ga lockstep      (defaults)
#
# Needs a sourced ROS 2 Jazzy environment with this workspace (source install/setup.bash).
# Ctrl-C (or SIGTERM) stops every node it started. The same graph as
# `ros2 launch hybrid_mt_bringup hybrid_mt.launch.yaml`; swap the card driver with
# HMT_DRIVER_PACKAGE / HMT_DRIVER_EXECUTABLE.
set -euo pipefail

TRAJECTORY="${1:-three}"
STRATEGY="${2:-ga}"
CLOCK_MODE="${3:-lockstep}"
CONFIG="${HMT_CONFIG_DIR:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../config" && pwd)}"
# The machine description hybrid_mt_control installs (found as ament_index finds it).
MACHINE="${HMT_MACHINE_FILE:-}"
if [ -z "$MACHINE" ]; then
  IFS=: read -ra prefixes <<< "${AMENT_PREFIX_PATH:-}"
  for prefix in "${prefixes[@]}"; do
    if [ -f "$prefix/share/hybrid_mt_control/config/machine.yaml" ]; then
      MACHINE="$prefix/share/hybrid_mt_control/config/machine.yaml"
      break
    fi
  done
fi
GAINS="${HMT_GAINS_FILE:-$CONFIG/gains_$TRAJECTORY.yaml}"
if [ ! -f "$GAINS" ]; then
  echo "run_graph: no gains file $GAINS (set HMT_GAINS_FILE, e.g. to tune_offline's output)" >&2
  exit 2
fi
[ -f "$MACHINE" ] || { echo "run_graph: no machine file '$MACHINE' (source the workspace or set HMT_MACHINE_FILE)" >&2; exit 2; }
M=(--params-file "$MACHINE" -p machine_file:="$MACHINE")
DRIVER_PACKAGE="${HMT_DRIVER_PACKAGE:-hybrid_mt_sim}"
DRIVER_EXECUTABLE="${HMT_DRIVER_EXECUTABLE:-pci8134_sim}"
# false: in lockstep the driver waits for `ros2 service call /hmt/start std_srvs/srv/Trigger`,
# e.g. to start `ros2 bag record` first.
AUTOSTART="${HMT_LOCKSTEP_AUTOSTART:-true}"
# As the launch file: the loop nodes take their time from what they process, not use_sim_time.
if [ "$CLOCK_MODE" = lockstep ]; then BUDGET=2.0; else BUDGET=0.005; fi

pids=()
stop() {
  trap - INT TERM EXIT
  [ ${#pids[@]} -gt 0 ] && kill -INT "${pids[@]}" 2>/dev/null || true
  wait || true
}
trap stop INT TERM EXIT

ros2 run "$DRIVER_PACKAGE" "$DRIVER_EXECUTABLE" --ros-args -r __node:=pci8134_sim \
  "${M[@]}" -p clock_mode:="$CLOCK_MODE" -p start_trajectory:="$TRAJECTORY" \
  -p lockstep_autostart:="$AUTOSTART" &
pids+=($!)
ros2 run hybrid_mt_control trajectory_generator --ros-args "${M[@]}" \
  -p trajectory:="$TRAJECTORY" -p clock_mode:="$CLOCK_MODE" &
pids+=($!)
ros2 run hybrid_mt_control ccpm_controller --ros-args "${M[@]}" \
  --params-file "$GAINS" -p clock_mode:="$CLOCK_MODE" &
pids+=($!)
ros2 run hybrid_mt_control ik_splitter --ros-args "${M[@]}" \
  -p allocation_strategy:="$STRATEGY" -p allocation_budget_s:=$BUDGET &
pids+=($!)
ros2 run hybrid_mt_ga mu_allocator --ros-args "${M[@]}" -p strategy:="$STRATEGY" &
pids+=($!)

echo "run_graph: started ${#pids[@]} nodes (trajectory $TRAJECTORY, $STRATEGY allocation, $CLOCK_MODE)"
wait
