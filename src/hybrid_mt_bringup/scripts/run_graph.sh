#!/usr/bin/env bash
# Start the hybrid machine tool graph node by node with `ros2 run`, the way a user scripts it:
# the same nodes, parameters and parameter-file order as launch/hybrid_mt.launch.yaml, with the
# launch file's arguments and defaults.
#
#   run_graph.sh [name:=value ...]        e.g. run_graph.sh trajectory:=one clock_mode:=realtime
#   run_graph.sh --help                   the arguments and their defaults
#
# Needs a sourced ROS 2 Jazzy environment with this workspace (source install/setup.bash).
# Ctrl-C (or SIGTERM) stops every node it started; if a node exits by itself, the others are
# stopped too and the script exits 1.
set -euo pipefail

# name|default|description: the launch file's arguments (test_run_graph_script checks they match).
ARGUMENTS=(
  "trajectory|three|one, two, three, a trajectory CSV path or a part program (.ngc, .nc, .gcode, .tap)"
  "control_level|CCPM|US, CCS or CCPM (Table 1)"
  "allocation_strategy|ga|ga, exact or fixed"
  "clock_mode|lockstep|lockstep (sim driver owns /clock) or realtime"
  "driver_package|hybrid_mt_sim|package of the card driver"
  "driver_executable|pci8134_sim|card driver executable"
  "gains_file|\$(find-pkg-share hybrid_mt_bringup)/config/gains_\$(eval '\"\$(var trajectory)\" if \"\$(var trajectory)\" in [\"one\", \"two\", \"three\"] else \"general\"').yaml|ccpm_controller gains (ROS parameter YAML, tune_offline writes it); default: a paper trajectory's shipped file, gains_general.yaml for a CSV trajectory or a part program"
  "machine_file|\$(find-pkg-share hybrid_mt_control)/config/machine.yaml|the machine description, given to every node"
  "allocation_seed|1|seed of the online GA's random streams"
  "allocation_profile|recommended|online GA's options: recommended (warm start, w = 1000), paper (Table 8) or custom"
  "allocation_warm_start|false|with allocation_profile custom: the previous mu and (1, 1) in the GA's initial population"
  "allocation_change_weight|0.0|with allocation_profile custom: weight of the GA's penalty on |mu(n) - mu(n-1)|"
  "process_niceness|0|nice value of the loop nodes' processes (-20..19)"
  "realtime_priority|0|SCHED_FIFO priority of the loop nodes' processes (0: the normal scheduler; 1-98 needs CAP_SYS_NICE; clock_mode:=realtime only)"
  "process_cpu|-1|the CPU the loop nodes' processes run on (-1: any)"
  "lockstep_autostart|true|lockstep: start at once; false: the driver waits for a /hmt/start call"
  "composed|false|true: the loop nodes in one process with one executor (composed_graph); a card driver of another package stays in its own"
  "composed_exclude||with composed:=true: comma-separated nodes left to their own processes (e.g. mu_allocator)"
  "live_view|false|true: start live_view, a Foxglove WebSocket server of the machine's 3D scene and plots"
  "live_view_port|8765|port of live_view's WebSocket server (127.0.0.1)"
  "record|false|true: start the recorder (rosbag2 bag, MCAP storage)"
  "bag_path||bag directory for record:=true (must not exist); empty: out/bags/run_<timestamp>"
)
# The launch file's choice lists.
declare -A CHOICES=(
  [control_level]="US CCS CCPM"
  [allocation_strategy]="ga exact fixed"
  [clock_mode]="lockstep realtime"
  [allocation_profile]="recommended paper custom"
  [allocation_warm_start]="true false"
  [lockstep_autostart]="true false"
  [composed]="true false"
)

fail() { echo "run_graph: error: $*" >&2; exit 2; }

declare -A arg given
for entry in "${ARGUMENTS[@]}"; do
  IFS='|' read -r name default _ <<< "$entry"
  arg[$name]=$default
done

for item in "$@"; do
  case "$item" in
    -h | --help)
      echo "usage: run_graph.sh [name:=value ...]   (the arguments of hybrid_mt.launch.yaml)"
      for entry in "${ARGUMENTS[@]}"; do
        IFS='|' read -r name default description <<< "$entry"
        printf '  %s:=%s\n      %s\n' "$name" "$default" "$description"
      done
      exit 0 ;;
    *:=*) name=${item%%:=*} ;;
    *) fail "arguments are name:=value, got '$item' (see --help)" ;;
  esac
  [ -v "arg[$name]" ] || fail "unknown argument '$name' (see --help)"
  arg[$name]=${item#*:=}
  given[$name]=1
done

for name in "${!CHOICES[@]}"; do
  [[ " ${CHOICES[$name]} " == *" ${arg[$name]} "* ]] ||
    fail "$name:='${arg[$name]}': must be one of ${CHOICES[$name]// /, }"
done
# record is a launch condition (if:), which takes true/1 and false/0 in any case.
case "${arg[live_view],,}" in
  true | 1) arg[live_view]=true ;;
  false | 0) arg[live_view]=false ;;
  *) fail "live_view:='${arg[live_view]}': must be true or false (or 1 / 0, any case)" ;;
esac
case "${arg[record],,}" in
  true | 1) arg[record]=true ;;
  false | 0) arg[record]=false ;;
  *) fail "record:='${arg[record]}': must be true or false (or 1 / 0, any case)" ;;
esac

# package_prefix PACKAGE [WHAT]: the first prefix on AMENT_PREFIX_PATH that holds PACKAGE, as
# ament_index_python finds it for `ros2 run` and $(find-pkg-share).
package_prefix() {
  local prefix
  IFS=: read -ra prefixes <<< "${AMENT_PREFIX_PATH:-}"
  for prefix in "${prefixes[@]}"; do
    if [ -e "$prefix/share/ament_index/resource_index/packages/$1" ]; then
      echo "$prefix"
      return
    fi
  done
  fail "${2:-package} '$1' not found on AMENT_PREFIX_PATH (source the workspace's install/setup.bash)"
}

trajectory=${arg[trajectory]}
# The default gains: a paper trajectory's shipped file, else the shipped general set.
case "$trajectory" in
  one | two | three) gains_name=$trajectory ;;
  *)
    [ -f "$trajectory" ] || fail "trajectory:='$trajectory': not one of one, two, three and no such CSV file"
    gains_name=general
    ;;
esac
if [ ! -v "given[gains_file]" ]; then
  prefix=$(package_prefix hybrid_mt_bringup)
  arg[gains_file]="$prefix/share/hybrid_mt_bringup/config/gains_$gains_name.yaml"
fi
if [ ! -v "given[machine_file]" ]; then
  prefix=$(package_prefix hybrid_mt_control)
  arg[machine_file]="$prefix/share/hybrid_mt_control/config/machine.yaml"
fi
[ -f "${arg[gains_file]}" ] || fail "gains_file:='${arg[gains_file]}': no such gains file"
[ -f "${arg[machine_file]}" ] || fail "machine_file:='${arg[machine_file]}': no such machine file"
if [ "${arg[record]}" = true ] && [ -e "${arg[bag_path]:-/nonexistent}" ]; then
  fail "bag_path:='${arg[bag_path]}': already exists; a bag is never overwritten"
fi
driver="${arg[driver_package]}/${arg[driver_executable]}"
prefix=$(package_prefix "${arg[driver_package]}" driver_package)
[ -x "$prefix/lib/$driver" ] || fail "driver_package/driver_executable:='$driver': no such executable"

if [ "${arg[clock_mode]}" = lockstep ]; then
  use_sim_time=true allocation_budget_s=2.0
else
  use_sim_time=false allocation_budget_s=0.005
fi

# A node's name/value parameters go into a parameter file of its own, keyed by the node name and
# given after its other files, as ros2 launch does: a node-keyed entry wins over a `/**` one and a
# later file over an earlier one, so a launch argument (control_level) overrides a gains file's
# value. `-p name:=value` would not: rclpy lets any node-keyed file entry win over it.
params_dir=$(mktemp -d "${TMPDIR:-/tmp}/hmt-run-graph.XXXXXX")

# yaml_scalar VALUE: VALUE for a parameter file, typed by YAML as ros2 launch types it
# (true, 7, 0.0, three); empty or unusual text as a quoted string.
yaml_scalar() {
  if [ -z "$1" ]; then
    echo "''"
  elif [[ "$1" =~ ^[A-Za-z0-9_./+-]+$ ]]; then
    echo "$1"
  else
    echo "'${1//\'/\'\'}'"
  fi
}

# node_params NODE NAME VALUE [NAME VALUE ...]: writes NODE's parameter file, prints its path.
node_params() {
  local file="$params_dir/$1.yaml"
  {
    printf '%s:\n  ros__parameters:\n' "$1"
    shift
    while [ $# -gt 0 ]; do
      printf '    %s: %s\n' "$1" "$(yaml_scalar "$2")"
      shift 2
    done
  } > "$file"
  echo "$file"
}

pids=()
declare -A node_of
# start PACKAGE EXECUTABLE NODE [--params-file FILE ...]: `ros2 run` in its own process group
# (job control), so a stop reaches the node as well as `ros2 run`, whose child it is.
start() {
  set -m
  ros2 run "$1" "$2" --ros-args -r "__node:=$3" "${@:4}" &
  set +m
  pids+=($!)
  node_of[$!]=$3
}

# composed:=true: a loop node hosted by composed_graph (as composed_graph decides it: the sim
# package's driver, every node not in composed_exclude) leaves its parameter files to that one
# process, in the same order; each file is keyed by its node's name, so each reaches its node.
composed_files=()
composed_nodes=()
hosted() {
  [ "${arg[composed]}" = true ] || return 1
  [[ ",${arg[composed_exclude]// /}," == *",$1,"* ]] && return 1
  [ "$1" != pci8134_sim ] || [ "${arg[driver_package]}" = hybrid_mt_sim ]
}
# loop_node PACKAGE EXECUTABLE NODE [--params-file FILE ...]: start it, or leave it to the
# composed process.
loop_node() {
  if hosted "$3"; then
    composed_files+=("${@:4}")
    composed_nodes+=("$3")
  else
    start "$@"
  fi
}

# SIGINT to every process group (rclpy shuts down cleanly on it), then SIGTERM, then SIGKILL.
stop() {
  trap '' INT TERM
  local sig pid tries groups
  for sig in INT TERM KILL; do
    groups=()
    for pid in "${pids[@]}"; do
      if kill -0 -- "-$pid" 2> /dev/null; then groups+=("-$pid"); fi
    done
    [ ${#groups[@]} -gt 0 ] || break
    kill -s "$sig" -- "${groups[@]}" 2> /dev/null || true
    [ "$sig" = INT ] && tries=50 || tries=20
    while [ $((tries--)) -gt 0 ] && kill -0 -- "${groups[@]}" 2> /dev/null; do sleep 0.1; done
  done
  wait || true
  rm -rf -- "$params_dir"
}
trap stop EXIT
trap 'exit 0' INT TERM

machine=(--params-file "${arg[machine_file]}")
niceness=${arg[process_niceness]}

if [ "${arg[record]}" = true ]; then
  start hybrid_mt_bringup recorder recorder --params-file "$(node_params recorder \
    output "${arg[bag_path]}" \
    use_sim_time "$use_sim_time" \
    metadata.trajectory "$trajectory" \
    metadata.control_level "${arg[control_level]}" \
    metadata.allocation_strategy "${arg[allocation_strategy]}" \
    metadata.allocation_seed "${arg[allocation_seed]}" \
    metadata.allocation_profile "${arg[allocation_profile]}" \
    metadata.allocation_warm_start "${arg[allocation_warm_start]}" \
    metadata.allocation_change_weight "${arg[allocation_change_weight]}" \
    metadata.clock_mode "${arg[clock_mode]}" \
    metadata.gains_file "${arg[gains_file]}" \
    metadata.driver "$driver")"
fi

loop_node "${arg[driver_package]}" "${arg[driver_executable]}" pci8134_sim "${machine[@]}" \
  --params-file "$(node_params pci8134_sim \
    process_niceness "$niceness" \
    realtime_priority "${arg[realtime_priority]}" \
    process_cpu "${arg[process_cpu]}" \
    machine_file "${arg[machine_file]}" \
    clock_mode "${arg[clock_mode]}" \
    start_trajectory "$trajectory" \
    lockstep_autostart "${arg[lockstep_autostart]}")"

loop_node hybrid_mt_control trajectory_generator trajectory_generator "${machine[@]}" \
  --params-file "$(node_params trajectory_generator \
    process_niceness "$niceness" \
    realtime_priority "${arg[realtime_priority]}" \
    process_cpu "${arg[process_cpu]}" \
    machine_file "${arg[machine_file]}" \
    trajectory "$trajectory" \
    clock_mode "${arg[clock_mode]}")"

loop_node hybrid_mt_control ccpm_controller ccpm_controller "${machine[@]}" \
  --params-file "${arg[gains_file]}" \
  --params-file "$(node_params ccpm_controller \
    process_niceness "$niceness" \
    realtime_priority "${arg[realtime_priority]}" \
    process_cpu "${arg[process_cpu]}" \
    machine_file "${arg[machine_file]}" \
    control_level "${arg[control_level]}" \
    clock_mode "${arg[clock_mode]}")"

loop_node hybrid_mt_control ik_splitter ik_splitter "${machine[@]}" \
  --params-file "$(node_params ik_splitter \
    process_niceness "$niceness" \
    realtime_priority "${arg[realtime_priority]}" \
    process_cpu "${arg[process_cpu]}" \
    machine_file "${arg[machine_file]}" \
    allocation_strategy "${arg[allocation_strategy]}" \
    allocation_budget_s "$allocation_budget_s")"

loop_node hybrid_mt_ga mu_allocator mu_allocator "${machine[@]}" \
  --params-file "$(node_params mu_allocator \
    process_niceness "$niceness" \
    realtime_priority "${arg[realtime_priority]}" \
    process_cpu "${arg[process_cpu]}" \
    machine_file "${arg[machine_file]}" \
    strategy "${arg[allocation_strategy]}" \
    seed "${arg[allocation_seed]}" \
    profile "${arg[allocation_profile]}" \
    warm_start "${arg[allocation_warm_start]}" \
    change_weight "${arg[allocation_change_weight]}")"

if [ "${arg[live_view]}" = true ]; then
  start hybrid_mt_bringup live_view live_view --params-file "$(node_params live_view \
    machine_file "${arg[machine_file]}" \
    port "${arg[live_view_port]}")"
fi

if [ ${#composed_nodes[@]} -gt 0 ]; then
  set -m
  ros2 run hybrid_mt_bringup composed_graph --driver-package "${arg[driver_package]}" \
    --driver "${arg[driver_executable]}" "--exclude=${arg[composed_exclude]}" \
    --ros-args "${composed_files[@]}" &
  set +m
  pids+=($!)
  node_of[$!]="composed_graph (${composed_nodes[*]})"
fi

echo "run_graph: started ${#pids[@]} processes (trajectory $trajectory, ${arg[allocation_strategy]} allocation, ${arg[clock_mode]})"
# Until a stop is asked for (the traps) or a node exits by itself.
status=0
wait -n -p exited "${pids[@]}" || status=$?
echo "run_graph: error: ${node_of[$exited]} exited with status $status; stopping the others" >&2
exit 1
