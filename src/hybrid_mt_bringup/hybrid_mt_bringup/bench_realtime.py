"""The realtime bench: the graph in realtime with the other core busy, period jitter, the driver's
late commands and overruns, and the host stalls that explain them."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from hybrid_mt_bringup.bench_circle import _circle_csv
from hybrid_mt_bringup.bench_figures import Figure, figure

# numpy, rclpy and the stack's modules (numba kernels) are imported where they are used, so
# bench --help answers at once.


#: Nice value of the loop nodes in the realtime bench (launch argument process_niceness).
REALTIME_NICENESS = -10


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


#: The composed window's scheduling: SCHED_FIFO below the stall monitor's (50), on the last CPU.
COMPOSED_PRIORITY = 40


def bench_realtime(realtime_s: float = 120.0) -> list[Figure]:
    """The graph in realtime for ``realtime_s`` with the other core busy, twice: as the launch
    file starts it by default (``graph.realtime_*``), then composed at SCHED_FIFO on one CPU
    (``graph.realtime_composed_*``; docs/graph.md). Part of ``graph``; ``--only realtime`` runs
    it alone."""
    cpu = (os.cpu_count() or 1) - 1
    default = realtime_window(realtime_s)
    composed = realtime_window(realtime_s, composed=True, priority=COMPOSED_PRIORITY, cpu=cpu)
    for fig in composed:
        fig["name"] = fig["name"].replace("graph.realtime_", "graph.realtime_composed_", 1)
        fig["mode"] = f"composed:=true realtime_priority:={COMPOSED_PRIORITY} process_cpu:={cpu}"
    return default + composed + live_view_figures(realtime_s, default)


def live_view_figures(realtime_s: float, without: list[Figure]) -> list[Figure]:
    """The default window again with live_view:=true: the loop's latency and the controller's
    period against the window without it (``without``), same run."""
    with_view = {f["name"]: f["value"] for f in realtime_window(realtime_s, live_view=True)}
    base = {f["name"]: f["value"] for f in without}
    figures = []
    for key, label in (
        ("graph.realtime_command_latency_median", "readings out -> axis command in"),
        ("graph.realtime_controller_period_median", "the controller's period"),
    ):
        a, b = with_view.get(key), base.get(key)
        ratio = None if a is None or not b else a / b
        figures.append(
            figure(
                key.replace("graph.realtime_", "graph.realtime_live_view_") + "_ratio",
                ratio,
                "ratio",
                "<= 1.1",
                None if ratio is None else ratio <= 1.1,
                note=f"{label}, median, with the live view on over the window without it "
                "(the launch file's defaults otherwise)",
                with_view_ms=a,
                without_ms=b,
                late_with_view=with_view.get("graph.realtime_late_commands"),
                late_without=base.get("graph.realtime_late_commands"),
            )
        )
    return figures


def realtime_window(
    realtime_s: float,
    composed: bool = False,
    priority: int = 0,
    cpu: int = -1,
    live_view: bool = False,
) -> list[Figure]:
    """One realtime window: period jitter, the driver's late commands and overruns, and which of
    those a host stall explains (a gap seen by hybrid_mt_bringup.stall_monitor, run beside the
    graph); ``composed``, ``priority`` and ``cpu`` are the launch arguments composed,
    realtime_priority and process_cpu."""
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
            "composed": "true" if composed else "false",
            "realtime_priority": str(priority),
            "process_cpu": str(cpu),
            "live_view": "true" if live_view else "false",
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
