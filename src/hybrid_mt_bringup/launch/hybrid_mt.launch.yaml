# The whole hybrid machine tool graph. On a ROS 2 Jazzy install:
#   ros2 launch hybrid_mt_bringup hybrid_mt.launch.yaml trajectory:=three clock_mode:=lockstep
# Here (no ros2 launch): python -m hybrid_mt_bringup.runner trajectory:=three ...
# Both read this file; the runner supports the subset used here (arg, node with if/unless, param
# name/value and from, $(var), $(find-pkg-share), $(eval) of simple comparisons).
# Recording: record:=true bag_path:=out/bags/my_run writes a rosbag2 bag (MCAP) of every /hmt
# topic, /clock and /diagnostics (docs/recording-and-report.md).
launch:
- arg: {name: trajectory, default: "three", description: "one, two, three, a trajectory CSV path or a part program (.ngc, .nc, .gcode, .tap)"}
- arg: {name: control_level, default: "CCPM", description: "US, CCS or CCPM (Table 1)",
        choice: [{value: US}, {value: CCS}, {value: CCPM}]}
- arg: {name: allocation_strategy, default: "ga", description: "ga, exact or fixed",
        choice: [{value: ga}, {value: exact}, {value: fixed}]}
- arg: {name: clock_mode, default: "lockstep", description: "lockstep (sim driver owns /clock) or realtime",
        choice: [{value: lockstep}, {value: realtime}]}
- arg: {name: driver_package, default: "hybrid_mt_sim", description: "package of the card driver"}
- arg: {name: driver_executable, default: "pci8134_sim", description: "card driver executable"}
# The gains default: the shipped file of a paper trajectory (gains_one.yaml ...), else the shipped
# general set (gains_general.yaml) for a CSV trajectory or a part program.
- arg: {name: gains_file, default: "$(find-pkg-share hybrid_mt_bringup)/config/gains_$(eval '\"$(var trajectory)\" if \"$(var trajectory)\" in [\"one\", \"two\", \"three\"] else \"general\"').yaml",
        description: "ROS parameter YAML with the ccpm_controller gains (tune_offline writes it); the
          default is the shipped file of a paper trajectory, gains_general.yaml for a CSV trajectory or a part program"}
- arg: {name: machine_file, default: "$(find-pkg-share hybrid_mt_control)/config/machine.yaml",
        description: "the machine description (periods, limits, scales, geometry): passed to every
          node as parameters and as its machine_file, whose limits no parameter may exceed"}
- arg: {name: allocation_seed, default: "1", description: "seed of the online GA's random streams"}
- arg: {name: allocation_profile, default: "recommended",
        description: "online GA's options: recommended (warm start, mu-change penalty w = 1000),
          paper (Table 8 as published) or custom (allocation_warm_start, allocation_change_weight)",
        choice: [{value: recommended}, {value: paper}, {value: custom}]}
- arg: {name: allocation_warm_start, default: "false",
        description: "with allocation_profile custom: the previous mu and (1, 1) in the online GA's initial population (not the paper's)",
        choice: [{value: "true"}, {value: "false"}]}
- arg: {name: allocation_change_weight, default: "0.0",
        description: "with allocation_profile custom: weight of the online GA's penalty on |mu(n) - mu(n-1)| (0: the paper's)"}
- arg: {name: process_niceness, default: "0",
        description: "nice value of the loop nodes' processes (-20..19; below 0 needs CAP_SYS_NICE): a negative value keeps the control loop ahead of other work on the cores"}
- arg: {name: realtime_priority, default: "0",
        description: "SCHED_FIFO priority of the loop nodes' processes (0: the normal scheduler;
          1-98 needs CAP_SYS_NICE; clock_mode:=realtime only): the loop runs before any other work"}
- arg: {name: process_cpu, default: "-1",
        description: "the CPU the loop nodes' processes run on (-1: any)"}
- arg: {name: lockstep_autostart, default: "true",
        description: "lockstep: start at once; false: the driver waits for a /hmt/start call",
        choice: [{value: "true"}, {value: "false"}]}
- arg: {name: composed, default: "false",
        description: "true: the loop nodes in one process with one executor (composed_graph); a
          card driver of another package stays in its own",
        choice: [{value: "true"}, {value: "false"}]}
- arg: {name: composed_exclude, default: "",
        description: "with composed:=true: comma-separated nodes left to their own processes
          (e.g. mu_allocator)"}
- arg: {name: live_view, default: "false",
        description: "true: start live_view, a Foxglove WebSocket server of the machine's 3D scene and plots"}
- arg: {name: live_view_port, default: "8765", description: "port of live_view's WebSocket server (127.0.0.1)"}
- arg: {name: record, default: "false", description: "true: start the recorder (rosbag2 bag, MCAP storage)"}
- arg: {name: bag_path, default: "",
        description: "bag directory for record:=true (must not exist); empty: out/bags/run_<timestamp>"}

# Only the recorder follows /clock through use_sim_time (its log time is machine time). The loop
# nodes take their time from the stamps of what they process (readings, commands) and the
# trajectory generator subscribes to /clock itself: a use_sim_time clock subscription would cost
# each of them one more Python callback per control period for a clock they never read.
# The recorder first, so it subscribes before the graph's first sample (the streams are
# transient-local depth 100 as well, for a recorder that joins a little late).
- node:
    pkg: hybrid_mt_bringup
    exec: recorder
    name: recorder
    if: "$(var record)"
    param:
    - {name: output, value: "$(var bag_path)"}
    - {name: use_sim_time, value: "$(eval '\"$(var clock_mode)\" == \"lockstep\"')"}
    - {name: metadata.trajectory, value: "$(var trajectory)"}
    - {name: metadata.control_level, value: "$(var control_level)"}
    - {name: metadata.allocation_strategy, value: "$(var allocation_strategy)"}
    - {name: metadata.allocation_seed, value: "$(var allocation_seed)"}
    - {name: metadata.allocation_profile, value: "$(var allocation_profile)"}
    - {name: metadata.allocation_warm_start, value: "$(var allocation_warm_start)"}
    - {name: metadata.allocation_change_weight, value: "$(var allocation_change_weight)"}
    - {name: metadata.clock_mode, value: "$(var clock_mode)"}
    - {name: metadata.gains_file, value: "$(var gains_file)"}
    - {name: metadata.driver, value: "$(var driver_package)/$(var driver_executable)"}

- node:
    pkg: "$(var driver_package)"
    exec: "$(var driver_executable)"
    name: pci8134_sim
    unless: "$(eval '\"$(var composed)\" == \"true\" and \"$(var driver_package)\" == \"hybrid_mt_sim\" and \"pci8134_sim\" not in \"$(var composed_exclude)\"')"
    param:
    - {name: process_niceness, value: "$(var process_niceness)"}
    - {name: realtime_priority, value: "$(var realtime_priority)"}
    - {name: process_cpu, value: "$(var process_cpu)"}
    - {from: "$(var machine_file)"}
    - {name: machine_file, value: "$(var machine_file)"}
    - {name: clock_mode, value: "$(var clock_mode)"}
    - {name: start_trajectory, value: "$(var trajectory)"}
    - {name: lockstep_autostart, value: "$(var lockstep_autostart)"}

- node:
    pkg: hybrid_mt_control
    exec: trajectory_generator
    name: trajectory_generator
    unless: "$(eval '\"$(var composed)\" == \"true\" and \"trajectory_generator\" not in \"$(var composed_exclude)\"')"
    param:
    - {name: process_niceness, value: "$(var process_niceness)"}
    - {name: realtime_priority, value: "$(var realtime_priority)"}
    - {name: process_cpu, value: "$(var process_cpu)"}
    - {from: "$(var machine_file)"}
    - {name: machine_file, value: "$(var machine_file)"}
    - {name: trajectory, value: "$(var trajectory)"}
    - {name: clock_mode, value: "$(var clock_mode)"}

- node:
    pkg: hybrid_mt_control
    exec: ccpm_controller
    name: ccpm_controller
    unless: "$(eval '\"$(var composed)\" == \"true\" and \"ccpm_controller\" not in \"$(var composed_exclude)\"')"
    param:
    - {name: process_niceness, value: "$(var process_niceness)"}
    - {name: realtime_priority, value: "$(var realtime_priority)"}
    - {name: process_cpu, value: "$(var process_cpu)"}
    - {from: "$(var machine_file)"}
    - {name: machine_file, value: "$(var machine_file)"}
    - {from: "$(var gains_file)"}
    - {name: control_level, value: "$(var control_level)"}
    - {name: clock_mode, value: "$(var clock_mode)"}

- node:
    pkg: hybrid_mt_control
    exec: ik_splitter
    name: ik_splitter
    unless: "$(eval '\"$(var composed)\" == \"true\" and \"ik_splitter\" not in \"$(var composed_exclude)\"')"
    param:
    - {name: process_niceness, value: "$(var process_niceness)"}
    - {name: realtime_priority, value: "$(var realtime_priority)"}
    - {name: process_cpu, value: "$(var process_cpu)"}
    - {from: "$(var machine_file)"}
    - {name: machine_file, value: "$(var machine_file)"}
    - {name: allocation_strategy, value: "$(var allocation_strategy)"}
    - {name: allocation_budget_s, value: "$(eval '2.0 if \"$(var clock_mode)\" == \"lockstep\" else 0.005')"}

- node:
    pkg: hybrid_mt_ga
    exec: mu_allocator
    name: mu_allocator
    unless: "$(eval '\"$(var composed)\" == \"true\" and \"mu_allocator\" not in \"$(var composed_exclude)\"')"
    param:
    - {name: process_niceness, value: "$(var process_niceness)"}
    - {name: realtime_priority, value: "$(var realtime_priority)"}
    - {name: process_cpu, value: "$(var process_cpu)"}
    - {from: "$(var machine_file)"}
    - {name: machine_file, value: "$(var machine_file)"}
    - {name: strategy, value: "$(var allocation_strategy)"}
    - {name: seed, value: "$(var allocation_seed)"}
    - {name: profile, value: "$(var allocation_profile)"}
    - {name: warm_start, value: "$(var allocation_warm_start)"}
    - {name: change_weight, value: "$(var allocation_change_weight)"}

- node:
    pkg: hybrid_mt_bringup
    exec: live_view
    name: live_view
    if: "$(var live_view)"
    param:
    - {name: machine_file, value: "$(var machine_file)"}
    - {name: port, value: "$(var live_view_port)"}

# composed:=true: the nodes above that are not started on their own, in one process. The
# name/value parameters are the same as above, as NODE:PARAM:=VALUE (PARAM:=VALUE: every hosted
# node), which composed_graph places after the parameter files so that they win, as above.
- node:
    pkg: hybrid_mt_bringup
    exec: composed_graph
    if: "$(var composed)"
    args: >-
      --driver-package $(var driver_package) --driver $(var driver_executable)
      '--exclude=$(var composed_exclude)'
      process_niceness:=$(var process_niceness)
      realtime_priority:=$(var realtime_priority)
      process_cpu:=$(var process_cpu)
      'machine_file:=$(var machine_file)'
      pci8134_sim:clock_mode:=$(var clock_mode)
      trajectory_generator:clock_mode:=$(var clock_mode)
      ccpm_controller:clock_mode:=$(var clock_mode)
      'pci8134_sim:start_trajectory:=$(var trajectory)'
      pci8134_sim:lockstep_autostart:=$(var lockstep_autostart)
      'trajectory_generator:trajectory:=$(var trajectory)'
      ccpm_controller:control_level:=$(var control_level)
      ik_splitter:allocation_strategy:=$(var allocation_strategy)
      ik_splitter:allocation_budget_s:=$(eval '2.0 if "$(var clock_mode)" == "lockstep" else 0.005')
      mu_allocator:strategy:=$(var allocation_strategy)
      mu_allocator:seed:=$(var allocation_seed)
      mu_allocator:profile:=$(var allocation_profile)
      mu_allocator:warm_start:=$(var allocation_warm_start)
      mu_allocator:change_weight:=$(var allocation_change_weight)
    param:
    - {from: "$(var machine_file)"}
    - {from: "$(var gains_file)"}
