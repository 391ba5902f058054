"""The graph bench: the lockstep graph's speed and its messaging floor, the allocation service's
round trip, and (bench_realtime) realtime jitter with a busy core."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

from hybrid_mt_bringup.bench_figures import Figure, figure
from hybrid_mt_bringup.bench_realtime import bench_realtime

# numpy, rclpy and the stack's modules (numba kernels) are imported where they are used, so
# bench --help answers at once.


#: Lockstep runs of the graph and of its messaging floor in the bench (medians are reported).
LOCKSTEP_RUNS = 3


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
    speeds, floors, finished = {"false": [], "true": []}, [], True
    for run in range(LOCKSTEP_RUNS):
        for composed, runs in speeds.items():
            _, nodes = parse_launch(
                default_launch_file(),
                {"trajectory": "three", "allocation_strategy": "ga", "composed": composed},
            )
            graph = Graph(nodes, log_dir=Path(f"out/logs/bench_lockstep_{run}_{composed}"))
            try:
                # A states-only observer: the speed of the graph, not of the graph plus a
                # recorder of every command (which costs about 0.3x; the tests record everything).
                record = wait_until_finished(graph, 300, start=graph.start, record_commands=False)
            finally:
                graph.stop()
            runs.append(record.speed_vs_realtime())
            finished = finished and record.finished
        floors.append(messaging_floor.measure())
    floor = statistics.median(floors)
    speed, composed_speed = (statistics.median(speeds[k]) for k in ("false", "true"))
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
            runs=[round(v, 2) for v in speeds["false"]],
            finished=finished,
        )
    )
    figures.append(
        figure(
            "graph.lockstep_composed_speed_vs_realtime",
            composed_speed,
            "x",
            note=f"median of {LOCKSTEP_RUNS} runs, alternated with the above: the same graph "
            "composed (composed:=true, one process, one executor)",
            runs=[round(v, 2) for v in speeds["true"]],
        )
    )
    best = max(speed, composed_speed)
    figures.append(
        figure(
            "graph.lockstep_vs_messaging_floor",
            best / floor,
            "ratio",
            ">= 1.0 (goal 2)",
            best / floor >= 1.0,
            note="the faster mode's lockstep speed over the multi-process messaging floor of "
            "the same run",
            faster_mode="composed" if composed_speed > speed else "processes",
            processes_ratio=round(speed / floor, 3),
            composed_ratio=round(composed_speed / floor, 3),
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
