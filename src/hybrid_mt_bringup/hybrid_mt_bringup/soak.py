"""Soak test (not part of `make test`): the realtime graph for minutes on a looping path.

    python -m hybrid_mt_bringup.soak --minutes 10 [--program FILE] [--output out/soak/soak.json]

The path is a closed 10 s loop (an 8 mm circle in x-y with small z and tilt waves, the shape of
trajectory three's motion but periodic, so it can repeat without a jump), repeated for the
whole run, with the GA allocation by default and the bench's circle gains. With ``--program``, a
part program or CSV that ends where it starts (``long_paths.repeat_closed_path``) is repeated
instead, on the graph's default gains for it (config/gains_general.yaml) unless ``--gains-file``.

Reported every 30 s and at the end: control periods, late commands (missed their instant's
8 ms window) and overruns (not in by the next instant), the driver's counts, HOLDs, IAE and
Er,max so far, the allocation breaker and the inputs the nodes rejected, and the resident
memory of every node (growth = leaks or unbounded caches). At the end, as `make bench` does:
the p99 of the reading interval, and which late commands and overruns a host stall explains
(hybrid_mt_bringup.stall_monitor beside the graph).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hybrid_mt_bringup import stall_monitor
from hybrid_mt_bringup.bench_circle import _circle_csv, circle_gains
from hybrid_mt_bringup.bench_realtime import DRIVER_STATUS, _stop, stall_figures
from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_control.graph_interface import (
    LOOP_QOS,
    OBSERVER_QOS,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    make_executor,
)
from hybrid_mt_control.long_paths import repeat_closed_path
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.trajectories import write_trajectory_csv
from hybrid_mt_control.trajectory_loading import load_checked_trajectory
from hybrid_mt_msgs.msg import ControllerState


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="soak",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:]),
    )
    parser.add_argument("--minutes", type=float, default=10.0, help="run length, min (> 0)")
    parser.add_argument("--output", type=Path, default=Path("out/soak/soak.json"))
    parser.add_argument("--allocation", default="ga", choices=["exact", "ga", "fixed"])
    parser.add_argument(
        "--program",
        metavar="FILE",
        help="a closed part program (.ngc ...) or CSV to repeat instead of the circle",
    )
    parser.add_argument(
        "--gains-file",
        type=Path,
        help="gains YAML (default: the circle's tuned gains; with --program the graph's default)",
    )
    args = parser.parse_args(argv)
    if not (math.isfinite(args.minutes) and args.minutes > 0.0):
        parser.error(f"--minutes must be finite and > 0, got {args.minutes:g}")
    if args.gains_file is not None and not args.gains_file.is_file():
        parser.error(f"--gains-file {args.gains_file}: no such file")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    duration_s = args.minutes * 60.0
    loop_csv = args.output.parent / "loop.csv"
    launch_args = {"clock_mode": "realtime", "allocation_strategy": args.allocation}
    if args.program:
        machine = load_machine("")
        try:
            path = load_checked_trajectory(
                args.program,
                machine.control_period_s,
                geometry=machine.geometry,
                base_travel_mm=machine.base_travel_mm,
                machine=machine,
            )
            write_trajectory_csv(repeat_closed_path(path, duration_s + 30.0), loop_csv)
        except ValueError as error:  # TrajectoryError: unreadable, infeasible or not closed
            parser.error(f"--program {args.program}: {error}")
    else:
        _circle_csv(loop_csv, duration_s + 30.0)
        if args.gains_file is None:
            args.gains_file = circle_gains(args.output.parent)
    if args.gains_file is not None:
        launch_args["gains_file"] = str(args.gains_file.resolve())
    launch_args["trajectory"] = str(loop_csv.resolve())
    _, nodes = parse_launch(default_launch_file(), launch_args)
    stalls_file = args.output.parent / "stall_monitor.json"
    stalls_file.unlink(missing_ok=True)
    monitor = subprocess.Popen(
        [sys.executable, "-m", "hybrid_mt_bringup.stall_monitor", "--output", str(stalls_file)]
    )
    graph = Graph(nodes, log_dir=args.output.parent / "logs").start()
    rclpy.init(args=[])
    node = Node("hmt_soak_probe")
    executor = make_executor()
    executor.add_node(node)
    last = {"state": None}
    diag: dict = {}
    node.create_subscription(
        ControllerState, TOPIC_CONTROLLER_STATE, lambda m: last.update(state=m), OBSERVER_QOS
    )
    driver_reports: list = []  # (monotonic time, the driver's miss_events)
    # The driver's counters and reports when the controller first runs: before is start-up
    # (readings out before the other processes were up), as in make bench.
    first_counts: dict = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            diag[status.name] = values
            if status.name == DRIVER_STATUS and "miss_events" in values:
                events = stall_monitor.parse_miss_events(values["miss_events"])
                driver_reports.append((time.monotonic(), events))
                running = (
                    last["state"] is not None
                    and last["state"].mode == ControllerState.MODE_RUNNING
                )
                if running and not first_counts:
                    first_counts.update(
                        late=int(values.get("commands_late", "0")),
                        overrun=int(values.get("commands_overrun", "0")),
                        reports=len(driver_reports),
                    )

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    stamps: list = []
    node.create_subscription(
        JointState,
        TOPIC_JOINT_STATES,
        lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
        LOOP_QOS,
    )
    samples = []
    try:
        start = time.monotonic()
        next_report = start
        while time.monotonic() - start < duration_s:
            executor.spin_once(timeout_sec=0.05)
            if graph.dead():
                print(f"soak: node(s) died: {graph.dead()}")
                break
            if time.monotonic() >= next_report:
                next_report += 30.0
                rss = {
                    name: psutil.Process(p.pid).memory_info().rss / 2**20
                    for name, p in graph.processes.items()
                    if p.poll() is None
                }
                st = last["state"]
                sample = {
                    "t_s": round(time.monotonic() - start, 1),
                    "steps": st.step_index if st else 0,
                    "mode": st.mode if st else -1,
                    "hold_reason": st.hold_reason if st else "",
                    "iae_position_mm": st.iae_position_mm if st else None,
                    "er_max_position_mm": st.er_max_position_mm if st else None,
                    "commands_late": int(
                        diag.get("hmt: pci8134_sim", {}).get("commands_late", "0")
                    ),
                    "commands_overrun": int(
                        diag.get("hmt: pci8134_sim", {}).get("commands_overrun", "0")
                    ),
                    "holds": int(diag.get("hmt: ccpm_controller", {}).get("holds", "0")),
                    "allocation_fallbacks": int(
                        diag.get("hmt: ik_splitter", {}).get("allocation_fallbacks", "0")
                    ),
                    "allocation_breaker": diag.get("hmt: ik_splitter", {}).get(
                        "allocation_breaker", ""
                    ),
                    "breaker_trips": int(
                        diag.get("hmt: ik_splitter", {}).get("breaker_trips", "0")
                    ),
                    "inputs_rejected": {
                        name: int(diag.get(f"hmt: {name}", {}).get(key, "0"))
                        for name, key in (
                            ("ccpm_controller", "inputs_rejected"),
                            ("ik_splitter", "commands_refused"),
                            ("pci8134_sim", "commands_rejected"),
                        )
                    },
                    "rss_mb": {k: round(v, 1) for k, v in rss.items()},
                }
                samples.append(sample)
                print(f"soak: {json.dumps(sample)}", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        _stop(monitor, signal.SIGTERM)
        graph.stop()
    machine = load_machine("")
    final_diag = diag.get(DRIVER_STATUS, {})
    stalls = stall_figures(
        stalls_file,
        driver_reports,
        first_counts.get("reports", 0),
        {
            stall_monitor.LATE: int(final_diag.get("commands_late", "0"))
            - first_counts.get("late", 0),
            stall_monitor.OVERRUN: int(final_diag.get("commands_overrun", "0"))
            - first_counts.get("overrun", 0),
        },
        stall_monitor.event_windows(machine.control_period_s, machine.command_wait_s),
    )
    intervals_ms = np.diff(np.array(stamps)) * 1e3
    growth = {}
    if len(samples) >= 3:
        first, final = samples[1]["rss_mb"], samples[-1]["rss_mb"]  # after start-up settles
        growth = {k: round(final[k] - first[k], 1) for k in final if k in first}
    result = {
        "minutes": args.minutes,
        "allocation": args.allocation,
        "path": args.program or "bench circle",
        "gains_file": launch_args.get("gains_file", "the graph's default"),
        "samples": samples,
        "rss_growth_mb_after_first_30s": growth,
        "final": samples[-1] if samples else None,
        "reading_interval_p99_ms": float(np.percentile(intervals_ms, 99))
        if intervals_ms.size
        else None,
        "stall_attribution": stalls,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2))
    print(f"soak: wrote {args.output}; memory growth after the first 30 s (MB): {growth}")
    for item in stalls:
        print(f"soak: {item['name']} = {item['value']} {item['unit']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
