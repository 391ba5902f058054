"""One lockstep run of the whole node graph at CCPM, and its outcome as the demo's tables show it
(the paper's job and ``demo --program`` both run the graph through here)."""

from __future__ import annotations

from pathlib import Path

# The graph runner and monitor are imported by run_graph (rclpy), so importing this is cheap.


def outcome(record) -> str:
    """A run's outcome in the demo's tables: finished, or where and why it held."""
    if record.finished:
        return "finished"
    return f"HOLD at step {record.last.step_index}: {record.hold_reason}"


def run_graph(
    trajectory: str, strategy: str, gains: Path, log_dir: Path, timeout_s: float, extra: dict
):
    from hybrid_mt_bringup.monitor import wait_until_finished
    from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch

    _, nodes = parse_launch(
        default_launch_file(),
        {
            "trajectory": trajectory,
            "allocation_strategy": strategy,
            "clock_mode": "lockstep",
            "control_level": "CCPM",
            "gains_file": str(gains.resolve()),
            "lockstep_autostart": "false",
            **extra,
        },
    )
    graph = Graph(nodes, log_dir=log_dir)
    try:
        record = wait_until_finished(graph, timeout_s, start=graph.start, start_lockstep=True)
    finally:
        graph.stop()
    return record
