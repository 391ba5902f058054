"""`make bench`: speed figures of the stack, written to out/bench/bench.json.

Every figure is measured in this run on this machine; targets are compared as ratios measured
in the same run where the target is a ratio, so a noisy shared machine slows both sides alike.
Each entry: name, value, unit, target (text), met (bool or null when there is no target).

    python -m hybrid_mt_bringup.bench [--only BENCH ...] [--output out/bench/bench.json]
        [--realtime-s 120]   # BENCH: kinematics tuning allocation console part_program graph;
                             # realtime alone
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    import numpy as np


# The stack's modules compile numba kernels on import (about 4 s) and numpy takes a few tenths:
# each bench imports what it uses, so --help answers at once.

Figure = dict


def figure(
    name: str,
    value: float | None,
    unit: str,
    target: str | None = None,
    met: bool | None = None,
    **extra,
) -> Figure:
    return {
        "name": name,
        "value": None if value is None else float(value),
        "unit": unit,
        "target": target,
        "met": met,
        **extra,
    }


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls (s): the least disturbed measurement."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def workspace_poses(n: int, seed: int = 0) -> np.ndarray:
    import numpy as np

    from hybrid_mt_control.kinematics import PlatformGeometry

    rng = np.random.default_rng(seed)
    home = PlatformGeometry().home_pose()
    spread = np.array([15.0, 15.0, 10.0, np.radians(6), np.radians(6), np.radians(6)])
    return home + rng.uniform(-1, 1, (n, 6)) * spread


def bench_kinematics() -> list[Figure]:
    import numpy as np

    from hybrid_mt_control.kinematics import (
        PlatformGeometry,
        forward_kinematics,
        inverse_kinematics,
    )
    from hybrid_mt_control.trajectories import paper_trajectory

    geometry = PlatformGeometry()
    poses = workspace_poses(4000)
    lengths = inverse_kinematics(poses, geometry)
    start = poses + np.array([0.05, -0.05, 0.05, 1e-3, -1e-3, 1e-3])  # a warm start nearby
    n_loop = 400
    ik_batch = best_time(lambda: inverse_kinematics(poses, geometry), 5) / len(poses)
    ik_loop = (
        best_time(lambda: [inverse_kinematics(p, geometry) for p in poses[:n_loop]], 3) / n_loop
    )
    fk_batch = best_time(lambda: forward_kinematics(lengths, geometry, start), 5) / len(poses)
    fk_loop = (
        best_time(
            lambda: [forward_kinematics(lengths[k], geometry, start[k]) for k in range(n_loop)], 3
        )
        / n_loop
    )
    # Newton iterations with warm start along trajectory three (platform under the tool).
    traj = paper_trajectory("three")
    platform = traj.pose.copy()
    platform[:, :2] = 0.0
    legs = inverse_kinematics(platform, geometry)
    iterations, previous = [], platform[0]
    for k in range(traj.n_samples):
        result = forward_kinematics(legs[k], geometry, previous)
        iterations.append(int(result.iterations))
        previous = result.pose
    ik_ratio, fk_ratio = ik_loop / ik_batch, fk_loop / fk_batch
    return [
        figure("kinematics.ik_batch_throughput", 1 / ik_batch, "poses/s", batch=len(poses)),
        figure("kinematics.ik_loop_throughput", 1 / ik_loop, "poses/s"),
        figure("kinematics.ik_batch_speedup", ik_ratio, "x", ">= 20x the loop", ik_ratio >= 20),
        figure("kinematics.fk_batch_throughput", 1 / fk_batch, "poses/s", batch=len(poses)),
        figure("kinematics.fk_loop_throughput", 1 / fk_loop, "poses/s"),
        figure("kinematics.fk_batch_speedup", fk_ratio, "x", ">= 20x the loop", fk_ratio >= 20),
        figure(
            "kinematics.fk_warm_iterations_median",
            statistics.median(iterations),
            "iterations",
            note="trajectory three, warm start from the previous sample",
        ),
        figure("kinematics.fk_warm_iterations_max", max(iterations), "iterations"),
    ]


def bench_tuning() -> list[Figure]:
    from hybrid_mt_ga import tuning_bench

    return tuning_bench.figures()


def bench_allocation() -> list[Figure]:
    try:
        from hybrid_mt_ga import allocation_bench
    except ImportError:  # the allocation issue adds it
        return []
    return allocation_bench.figures()


def _circle_csv(path: Path, duration_s: float, period_s: float = 0.02) -> Path:
    """A closed 10 s circle (x-y 8 mm radius, small z and tilt waves) repeated for duration_s:
    the samples of ``long_paths.bench_circle``, written as a trajectory CSV."""
    from hybrid_mt_control.long_paths import bench_circle
    from hybrid_mt_control.trajectories import write_trajectory_csv

    return write_trajectory_csv(bench_circle(duration_s, period_s), path)


#: Nice value of the loop nodes in the realtime bench (launch argument process_niceness).
REALTIME_NICENESS = -10
#: Lockstep runs of the graph and of its messaging floor in the bench (medians are reported).
LOCKSTEP_RUNS = 3


def circle_gains(directory: Path, seed: int = 1) -> Path:
    """Gains tuned (loop-wise, up to CCPM, at mu = 1) on two laps of the circle path, written to
    ``directory``/gains_circle.yaml. The realtime runs use them: gains tuned for trajectory three
    track the circle badly even without any latency (contour error up to 25 mm in the in-process
    simulator, which trips the 10 mm following-error HOLD), so they would measure the gains,
    not the timing."""
    from hybrid_mt_control.gains import LEVEL_CCPM
    from hybrid_mt_control.trajectories import trajectory_from_csv
    from hybrid_mt_ga.gains_file import write_gains_file
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.tuning import tune_loopwise

    laps = trajectory_from_csv(_circle_csv(directory / "circle_two_laps.csv", 20.0))
    outcome = tune_loopwise(laps, settings=GASettings(seed=seed))
    path = directory / "gains_circle.yaml"
    level = outcome.levels[-1]
    write_gains_file(
        path,
        level.gains,
        LEVEL_CCPM,
        f"tuned on two laps of the bench circle, seed {seed}: IAE "
        f"{level.iae_position_mm:.4f} mm, Er,max {level.er_max_position_mm:.4f} mm",
    )
    return path


def bench_graph(realtime_s: float = 120.0) -> list[Figure]:
    """Lockstep speed, the allocation service's round trip, realtime jitter with a busy core."""
    import numpy as np
    import rclpy
    from rclpy.node import Node

    from hybrid_mt_bringup import messaging_floor
    from hybrid_mt_bringup.monitor import wait_until_finished
    from hybrid_mt_bringup.runner import Graph, NodeSpec, default_launch_file, parse_launch
    from hybrid_mt_control.graph_interface import SERVICE_ALLOCATE, array_to_vector, make_executor
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_msgs.srv import AllocateMotion

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    figures = []
    # 1. Lockstep: machine time per wall second through the whole graph, trajectory three, and
    # the same graph with no laws; alternated, three of each, medians (single runs vary by
    # +-10 % on a shared machine).
    speeds, floors, finished = [], [], True
    for run in range(LOCKSTEP_RUNS):
        _, nodes = parse_launch(
            default_launch_file(), {"trajectory": "three", "allocation_strategy": "ga"}
        )
        graph = Graph(nodes, log_dir=Path(f"out/logs/bench_lockstep_{run}"))
        try:
            # A states-only observer: the speed of the graph, not of the graph plus a recorder of
            # every command (which costs about 0.3x; the tests record everything).
            record = wait_until_finished(graph, 300, start=graph.start, record_commands=False)
        finally:
            graph.stop()
        speeds.append(record.speed_vs_realtime())
        finished = finished and record.finished
        floors.append(messaging_floor.measure())
    speed, floor = statistics.median(speeds), statistics.median(floors)
    figures.append(
        figure(
            "graph.lockstep_speed_vs_realtime",
            speed,
            "x",
            ">= 10x",
            speed >= 10,
            note=f"median of {LOCKSTEP_RUNS} runs: trajectory three (10 s), CCPM, GA "
            "allocation (allocation_profile recommended, the graph's default), five processes "
            "over DDS, states-only observer",
            runs=[round(v, 2) for v in speeds],
            finished=finished,
        )
    )
    figures.append(
        figure(
            "graph.lockstep_messaging_floor_vs_realtime",
            floor,
            "x",
            note=f"median of {LOCKSTEP_RUNS} runs: the same topics, types, QoS and service "
            "with every law taken out (hybrid_mt_bringup.messaging_floor): the most "
            "rclpy and Fast DDS allow the graph here",
            runs=[round(v, 2) for v in floors],
        )
    )
    figures.append(
        figure(
            "graph.lockstep_step_compute_ms",
            20.0 / speed - 20.0 / floor,
            "ms",
            note="wall time per step the laws and their shells add to the messaging floor",
        )
    )

    # 2. The allocation service's round trip over DDS, from a client in this process.
    server = Graph(
        [NodeSpec("hybrid_mt_ga", "mu_allocator", "mu_allocator", params=[("strategy", "ga")])],
        log_dir=Path("out/logs/bench_service"),
    ).start()
    rclpy.init(args=[])
    node = Node("hmt_bench_client")
    executor = make_executor()
    executor.add_node(node)
    client = node.create_client(AllocateMotion, SERVICE_ALLOCATE)
    traj = paper_trajectory("three")
    try:
        deadline = time.monotonic() + 60
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for strategy in ("ga", "exact"):
            rtts = []
            for n in range(1, 501):
                platform = traj.pose[n].copy()
                platform[:2] = 0.0
                request = AllocateMotion.Request(
                    step_index=n,
                    strategy=strategy,
                    delta_pose=array_to_vector(traj.increments[n]),
                    platform_pose=array_to_vector(platform),
                )
                started = time.perf_counter()
                future = client.call_async(request)
                while not future.done():
                    executor.spin_once(timeout_sec=0.01)
                rtts.append(time.perf_counter() - started)
            rtts_ms = np.array(rtts[20:]) * 1e3  # the first calls warm up discovery and caches
            p99 = float(np.percentile(rtts_ms, 99))
            # The GA's options are the service's default: profile recommended (machine.yaml).
            labels = {"note": "GA with profile recommended"} if strategy == "ga" else {}
            figures.append(
                figure(
                    f"graph.allocation_service_rtt_{strategy}_median",
                    np.median(rtts_ms),
                    "ms",
                    **labels,
                )
            )
            figures.append(
                figure(
                    f"graph.allocation_service_rtt_{strategy}_p99", p99, "ms", "< 2 ms", p99 < 2.0
                )
            )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        server.stop()

    # 3. Realtime (its own function: `--only realtime` runs it alone).
    figures += bench_realtime(realtime_s)
    return figures


def chain_budget_figures(diag: dict[str, dict[str, str]]) -> list[Figure]:
    """The realtime chain's budget from the nodes' own /diagnostics at the window's end
    (their last 6000 periods): the driver's readings -> axis command latency, and the
    controller's period by stage (hybrid_mt_control.period_timing)."""
    driver = diag.get(DRIVER_STATUS, {})
    controller = diag.get("hmt: ccpm_controller", {})
    splitter = diag.get("hmt: ik_splitter", {})

    def value(source: dict, key: str) -> float | None:
        return float(source[key]) if key in source else None  # None: the node did not say

    def within(v: float | None, limit: float) -> bool:
        return v is not None and v <= limit

    latency_p99 = value(driver, "command_latency_ms_p99")
    period_median = value(controller, "period_ms_median")
    period_p99 = value(controller, "period_ms_p99")
    stages = {
        f"{stage}_ms_{q}": value(controller, f"{stage}_ms_{q}")
        for stage in ("decode", "law", "command", "state")
        for q in ("median", "p99")
    }
    splitter_stages = {
        f"{stage}_ms_{q}": value(splitter, f"{stage}_ms_{q}")
        for stage in ("decode", "allocation", "split")
        for q in ("median", "p99")
    }
    return [
        figure(
            "graph.realtime_splitter_period_median",
            value(splitter, "period_ms_median"),
            "ms",
            note="the splitter's motion command in -> axis command out, the allocation "
            "service's round trip included",
            p99_ms=value(splitter, "period_ms_p99"),
            **splitter_stages,
        ),
        figure(
            "graph.realtime_command_latency_median",
            value(driver, "command_latency_ms_median"),
            "ms",
            note="readings out -> axis command in, as the driver measures it",
            answers=value(driver, "command_latencies_kept"),
        ),
        figure(
            "graph.realtime_command_latency_p99",
            latency_p99,
            "ms",
            "<= 4 ms",
            within(latency_p99, 4.0),
            max_ms=value(driver, "command_latency_ms_max"),
        ),
        figure(
            "graph.realtime_controller_period_median",
            period_median,
            "ms",
            "<= 0.5 ms",
            within(period_median, 0.5),
            note="the controller's work per period, readings in to its state out",
            **stages,
        ),
        figure(
            "graph.realtime_controller_period_p99",
            period_p99,
            "ms",
            "<= 1 ms",
            within(period_p99, 1.0),
        ),
    ]


def bench_realtime(realtime_s: float = 120.0) -> list[Figure]:
    """The graph in realtime for ``realtime_s`` with the other core busy: period jitter, the
    driver's late commands and overruns, and which of those a host stall explains (a gap seen by
    hybrid_mt_bringup.stall_monitor, run beside the graph). Part of ``graph``; ``--only
    realtime`` runs it alone."""
    import signal
    import subprocess

    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from hybrid_mt_bringup import stall_monitor
    from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
    from hybrid_mt_control.graph_interface import (
        LOOP_QOS,
        OBSERVER_QOS,
        TOPIC_CONTROLLER_STATE,
        TOPIC_JOINT_STATES,
        make_executor,
    )
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_msgs.msg import ControllerState

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    figures = []
    # The control period's jitter over realtime_s, with the other core kept busy.
    machine = load_machine("")
    csv = _circle_csv(Path("out/bench/circle.csv"), realtime_s + 5.0)
    _, nodes = parse_launch(
        default_launch_file(),
        {
            # The graph's defaults otherwise: the GA allocation in the chain, the general gains
            # (config/gains_general.yaml; it tracks this circle within 0.17 mm, simulated).
            "trajectory": str(csv.resolve()),
            "clock_mode": "realtime",
            # Ahead of the busy core's loop, as a controller is run on a shared machine.
            "process_niceness": str(REALTIME_NICENESS),
        },
    )
    # The stall monitor beside the graph: a 1 ms sleep loop at the highest priority it gets.
    stalls_file = Path("out/bench/stall_monitor.json")
    stalls_file.unlink(missing_ok=True)
    monitor = subprocess.Popen(
        [sys.executable, "-m", "hybrid_mt_bringup.stall_monitor", "--output", str(stalls_file)]
    )
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        graph = Graph(nodes, log_dir=Path("out/logs/bench_realtime")).start()
    except BaseException:
        _stop(monitor, signal.SIGTERM)
        busy.kill()
        raise
    rclpy.init(args=[])
    node = Node("hmt_bench_probe")
    executor = make_executor()
    executor.add_node(node)
    stamps, diag = [], {}
    # Every report of the driver: (monotonic time received, its miss_events or None if absent).
    driver_reports: list[tuple[float, set | None]] = []
    node.create_subscription(
        JointState,
        TOPIC_JOINT_STATES,
        lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
        LOOP_QOS,
    )

    def on_diagnostics(msg) -> None:
        received = time.monotonic()
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            diag[status.name] = values
            if status.name == DRIVER_STATUS:
                events = values.get("miss_events")
                driver_reports.append(
                    (received, None if events is None else stall_monitor.parse_miss_events(events))
                )

    states = []
    node.create_subscription(ControllerState, TOPIC_CONTROLLER_STATE, states.append, OBSERVER_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    try:
        deadline = time.monotonic() + 60
        while not (states and DRIVER_STATUS in diag) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)

        # The window starts once the controller runs: the driver's count so far is start-up
        # (readings out before the other processes were up), not an overrun of the loop.
        def driver_count(key: str, missing: str) -> int:
            return int(diag.get(DRIVER_STATUS, {}).get(key, missing))

        late_before = driver_count("commands_late", "0")
        overrun_before = driver_count("commands_overrun", "0")
        reports_before = len(driver_reports)
        first = len(stamps)
        steal_before = _steal_ms()
        end = time.monotonic() + realtime_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        steal = _steal_ms() - steal_before
        late = driver_count("commands_late", "-1") - late_before
        overruns = driver_count("commands_overrun", "-1") - overrun_before
        holds = int(diag.get("hmt: ccpm_controller", {}).get("holds", "-1"))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        _stop(monitor, signal.SIGTERM)
        graph.stop()
        busy.kill()
    intervals_ms = np.diff(np.array(stamps[first:])) * 1e3
    jitter = np.abs(intervals_ms - 20.0)
    figures += [
        figure(
            "graph.realtime_period_jitter_median",
            np.median(jitter),
            "ms",
            note=f"{realtime_s:g} s, other core busy, loop nodes at nice {REALTIME_NICENESS}",
        ),
        figure(
            "graph.realtime_period_jitter_p99",
            np.percentile(jitter, 99),
            "ms",
            "< 2 ms",
            bool(np.percentile(jitter, 99) < 2.0),
        ),
        figure("graph.realtime_period_jitter_max", jitter.max(), "ms"),
        figure(
            "graph.realtime_late_commands",
            late,
            "commands",
            "0",
            late == 0,
            note="instants whose axis command missed the driver's 8 ms compute window (a card "
            "deadline: it may act a card cycle later), driver's count; start-up excluded",
            startup_late=late_before,
        ),
        figure(
            "graph.realtime_overruns",
            overruns,
            "periods",
            "0 overruns",
            overruns == 0,
            note="instants whose axis command had not come by the next instant's readings (or "
            "never came): the control period overran; start-up excluded",
            startup_overruns=overrun_before,
        ),
        figure("graph.realtime_holds", holds, "holds", "0", holds == 0),
        *chain_budget_figures(diag),
        figure(
            "graph.realtime_cpu_steal",
            steal,
            "ms",
            note="CPU time the hypervisor took from this VM during the window, all cores "
            "(/proc/stat steal): stalls no process here can prevent",
        ),
        figure("graph.realtime_periods", len(intervals_ms), "periods"),
    ]
    figures += stall_figures(
        stalls_file,
        driver_reports,
        reports_before,
        {stall_monitor.LATE: late, stall_monitor.OVERRUN: overruns},
        stall_monitor.event_windows(machine.control_period_s, machine.command_wait_s),
    )
    return figures


#: The card driver's status on /diagnostics.
DRIVER_STATUS = "hmt: pci8134_sim"
#: Host stalls listed (the longest) in graph.realtime_host_stalls.
STALLS_LISTED = 20


def _stop(process, signum: int, timeout_s: float = 10.0) -> None:
    """Send ``signum`` to ``process`` and wait for it; kill it if it does not end in time."""
    if process.poll() is None:
        process.send_signal(signum)
        try:
            process.wait(timeout=timeout_s)
        except Exception:
            process.kill()
            process.wait()


def stall_figures(
    stalls_file: Path,
    driver_reports: list,
    reports_before: int,
    counted: dict[str, int],
    windows: dict[str, float],
) -> list[Figure]:
    """Host stalls in the window and the driver's misses they explain.

    The window is the span of the driver's counters: from its last report before the window
    (``driver_reports[reports_before - 1]``) to its last report. Its events are those its reports
    in the window carry and that last report before it did not (the counters' delta, without the
    start-up's). A miss the counters have but no report carries (more than 256 in a second)
    counts as unexplained."""
    from hybrid_mt_bringup import stall_monitor

    try:
        stalls = json.loads(stalls_file.read_text())
    except (OSError, ValueError):
        stalls = None
    t_start = driver_reports[reports_before - 1][0] if reports_before else None
    t_end = driver_reports[-1][0] if driver_reports else None
    if stalls is None or t_end is None:
        gaps = None
    else:
        low = stalls["started_at_s"] if t_start is None else t_start
        gaps = stall_monitor.gaps_in(stalls["gaps"], low, t_end, stalls["min_gap_s"])
    before = driver_reports[reports_before - 1][1] if reports_before else None
    events = stall_monitor.reported_in_window(
        before, [events for _, events in driver_reports[reports_before:]]
    )
    priority = None if stalls is None else stalls["priority"]
    monitor = (
        "no stall monitor output"
        if stalls is None
        else f"stall monitor at {priority}, a sample every {stalls['period_s'] * 1e3:g} ms"
    )
    lengths_ms = sorted((round((e - s) * 1e3, 2) for s, e in gaps or ()), reverse=True)
    longest_ms = lengths_ms[0] if lengths_ms else None
    stall_note = (
        f"intervals of more than {(stalls['period_s'] + stalls['min_gap_s']) * 1e3:g} ms between "
        f"two samples of the stall monitor ({monitor}) in the window: times in which even it did "
        "not run, a stall of the host (kernel, hypervisor); a monitor at a nice value also sees "
        "CPU contention"
        if stalls is not None
        else monitor
    )
    figures = [
        figure(
            "graph.realtime_host_stalls",
            None if gaps is None else len(gaps),
            "stalls",
            note=stall_note,
            longest_ms=longest_ms,
            longest_stalls_ms=None if gaps is None else lengths_ms[:STALLS_LISTED],
            monitor_priority=priority,
            monitor_samples=None if stalls is None else stalls["samples"],
        )
    ]
    slack_ms = stall_monitor.SLACK_S * 1e3
    windows_text = ", ".join(f"{kind} {w * 1e3:g} ms" for kind, w in windows.items())
    explained = (
        f"explained: a host stall (graph.realtime_host_stalls) overlaps the instant's window, "
        f"from {slack_ms:g} ms before its readings went out to its window ({windows_text}) "
        f"plus {slack_ms:g} ms after"
    )
    if gaps is None or events is None:
        why = "no events recorded by the driver" if events is None else monitor
        for name, kind in (("overruns", stall_monitor.OVERRUN), ("late", stall_monitor.LATE)):
            figures.append(
                figure(
                    f"graph.realtime_{name}_unexplained",
                    None,
                    "periods" if kind == stall_monitor.OVERRUN else "commands",
                    "0" if kind == stall_monitor.OVERRUN else None,
                    None,
                    note=f"{why} ({explained})",
                )
            )
        return figures
    result = stall_monitor.attribute({e for e in events if e[0] in windows}, gaps, windows)
    for name, kind, unit, target in (
        ("overruns", stall_monitor.OVERRUN, "periods", "0"),
        ("late", stall_monitor.LATE, "commands", None),
    ):
        reported = result.explained[kind] + result.unexplained[kind]
        unreported = max(0, counted[kind] - reported)
        value = result.unexplained[kind] + unreported
        figures.append(
            figure(
                f"graph.realtime_{name}_unexplained",
                value,
                unit,
                target,
                (value == 0) if target else None,
                note=explained,
                explained=result.explained[kind],
                reported=reported,
                unreported=unreported,
                unexplained_at_s=[round(t, 6) for k, t in result.unexplained_events if k == kind],
            )
        )
    return figures


def _steal_ms() -> float:
    """CPU time stolen by the hypervisor so far, all cores, ms (/proc/stat; 0 where absent)."""
    try:
        with open("/proc/stat") as stat:
            fields = stat.readline().split()
        return int(fields[8]) * 1e3 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def get_share(package: str) -> str:
    from ament_index_python.packages import get_package_share_directory

    return get_package_share_directory(package)


#: The issue's bound for a refusal, a --help and a dead node's report, s.
CONSOLE_TARGET_S = 2.0


def _wall_s(command: list[str], repeats: int = 3) -> tuple[float, int]:
    """(median wall time of ``command`` over ``repeats`` runs, s; its last exit status)."""
    import subprocess

    times, code = [], 0
    for _ in range(repeats):
        began = time.perf_counter()
        code = subprocess.run(command, capture_output=True, timeout=120).returncode
        times.append(time.perf_counter() - began)
    return statistics.median(times), code


def synthetic_program(lines: int, seed: int = 1) -> str:
    """A part program of ``lines`` motion blocks (two G1 of 0.5-3 mm with z steps, then a G2/G3
    R arc, repeated) wandering inside +/-40 mm of the datum: the planner's benchmark load."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = ["G21 G90 G17", "G0 X0 Y0 Z0", "F600"]
    x = y = 0.0
    for i in range(lines):
        nx = float(np.clip(x + rng.uniform(-3, 3), -40, 40))
        ny = float(np.clip(y + rng.uniform(-3, 3), -40, 40))
        chord = float(np.hypot(nx - x, ny - y))
        if i % 3 == 2 and chord > 1e-3:
            out.append(f"G{2 + i % 2} X{nx:.3f} Y{ny:.3f} R{chord / 2 + 0.5:.3f}")
        else:
            out.append(f"G1 X{nx:.3f} Y{ny:.3f} Z{rng.uniform(-2, 2):.3f}")
        x, y = nx, ny
    out.append("M30")
    return "\n".join(out) + "\n"


def bench_part_program() -> list[Figure]:
    """Parsing and feed planning of a 1000-line program (median of 3 after a warm-up), and the
    planned result checked on all eight drives at every sample."""
    from hybrid_mt_control.feed_planning import AxisLimits, limit_violations, plan_program
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.part_program import parse_program

    machine = load_machine()
    limits = AxisLimits.from_machine(machine)
    text = synthetic_program(1000)

    def plan():
        program = parse_program(text, "synthetic.ngc", machine.program_datum_mm)
        return plan_program(
            program,
            machine.control_period_s,
            limits,
            machine.geometry,
            machine.base_travel_mm,
            rapid_feed_mm_s=machine.rapid_feed_mm_min / 60.0,
        )

    plan()
    times = []
    for _ in range(3):
        start = time.perf_counter()
        planned = plan()
        times.append(time.perf_counter() - start)
    seconds = statistics.median(times)
    violations = limit_violations(
        planned.trajectory.pose,
        machine.control_period_s,
        machine.geometry,
        limits,
        planned.feed_mm_s,
    )
    return [
        figure(
            "part_program.plan_1000_lines_s",
            seconds,
            "s",
            "<= 1 s",
            seconds <= 1.0,
            samples=planned.trajectory.n_samples,
        ),
        figure(
            "part_program.limit_violations",
            float(len(violations)),
            "samples x axes",
            "0",
            not violations,
        ),
    ]


def bench_console() -> list[Figure]:
    """What a user waits for at the console: the runner refusing a bad setting (a name, and an
    unreachable CSV trajectory, the slowest check: it loads the kinematics), and the slowest
    --help of every installed executable."""
    import tempfile

    import numpy as np
    from ament_index_python.packages import get_package_prefix

    runner = [sys.executable, "-m", "hybrid_mt_bringup.runner", "--until-finished"]
    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "far.csv"
        t = np.arange(0.0, 2.0, 0.02)
        csv.write_text(
            "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n"
            + "".join(f"{s:.2f},0,0,{257.5 + 100 * s:.3f},0,0,0\n" for s in t)
        )
        gains = Path(get_share("hybrid_mt_bringup")) / "config" / "gains_one.yaml"
        cases = {
            "trajectory_name": ["trajectory:=four"],
            "unreachable_csv": [f"trajectory:={csv}", f"gains_file:={gains}"],
        }
        for name, arguments in cases.items():
            took, code = _wall_s(runner + arguments)
            figures.append(
                figure(
                    f"console.refusal_{name}_s",
                    took,
                    "s",
                    f"<= {CONSOLE_TARGET_S:g} s, exit 2",
                    took <= CONSOLE_TARGET_S and code == 2,
                )
            )
    slowest, which = 0.0, ""
    for package in ("hybrid_mt_control", "hybrid_mt_ga", "hybrid_mt_sim", "hybrid_mt_bringup"):
        lib = Path(get_package_prefix(package)) / "lib" / package
        for exe in sorted(p for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)):
            took, code = _wall_s([str(exe), "--help"], repeats=1)
            if took > slowest or code != 0:
                slowest, which = max(took, slowest), exe.name + ("" if code == 0 else " (failed)")
    figures.append(
        figure(
            "console.help_slowest_s",
            slowest,
            "s",
            f"<= {CONSOLE_TARGET_S:g} s, exit 0",
            slowest <= CONSOLE_TARGET_S and "failed" not in which,
            executable=which,
        )
    )
    return figures


BENCHES = {
    "kinematics": bench_kinematics,
    "tuning": bench_tuning,
    "allocation": bench_allocation,
    "console": bench_console,
    "part_program": bench_part_program,
    "graph": bench_graph,
    # Section 3 of graph alone (its figures keep their graph. names); not in the default run.
    "realtime": bench_realtime,
}
#: Run by default: every bench once (graph includes realtime).
DEFAULT_BENCHES = ["kinematics", "tuning", "allocation", "console", "part_program", "graph"]


def machine_info() -> dict:
    import numpy as np

    return {
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--only",
        nargs="*",
        default=DEFAULT_BENCHES,
        choices=list(BENCHES),
        help="benches to run (realtime is the realtime section of graph alone)",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=Path("out/bench/bench.json"),
        help="JSON file of the figures (figures already in it and not run now are kept)",
    )
    parser.add_argument(
        "--realtime-s",
        type=float,
        default=120.0,
        help="length of the realtime window of graph / realtime, s",
    )
    args = parser.parse_args(argv)
    timed = {"graph", "realtime"}
    existing = {}
    if args.output.exists():
        existing = {f["name"]: f for f in json.loads(args.output.read_text()).get("figures", [])}
    for name in args.only:
        print(f"bench: {name} ...", flush=True)
        run = BENCHES[name]
        for fig in run(args.realtime_s) if name in timed else run():
            existing[fig["name"]] = fig
            mark = "" if fig["met"] is None else ("  [met]" if fig["met"] else "  [NOT MET]")
            target = f"  target {fig['target']}" if fig["target"] else ""
            value = "n/a" if fig["value"] is None else f"{fig['value']:.6g}"
            print(f"  {fig['name']:<48} {value:>14} {fig['unit']}{target}{mark}", flush=True)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps({"machine": machine_info(), "figures": list(existing.values())}, indent=2)
    )
    print(f"bench: wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
