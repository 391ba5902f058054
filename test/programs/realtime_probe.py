"""Test-only: start the graph in realtime mode, observe it from this fresh process, print JSON.

Run as a program (not in the pytest process) so no earlier rclpy use there can affect it.
Prints one JSON object: states seen, the last mode, the arrival rates of the reference and the
scale readings over the last 100 messages of each, and the card driver's late, overrun and
timed-out command counts (its /diagnostics).
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_control.graph_interface import (
    LOOP_QOS,
    OBSERVER_QOS,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    TOPIC_REFERENCE,
    make_executor,
)
from hybrid_mt_msgs.msg import ControllerState, TaskSpaceReference


def rate(stamps):
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0


def main():
    log_dir = sys.argv[1]
    _, nodes = parse_launch(
        default_launch_file(),
        {"trajectory": "three", "clock_mode": "realtime", "allocation_strategy": "exact"},
    )
    rclpy.init(args=[])
    node = Node("hmt_realtime_probe")
    executor = make_executor()
    executor.add_node(node)
    states, arrivals = [], {TOPIC_REFERENCE: [], TOPIC_JOINT_STATES: []}
    node.create_subscription(ControllerState, TOPIC_CONTROLLER_STATE, states.append, OBSERVER_QOS)
    node.create_subscription(
        TaskSpaceReference,
        TOPIC_REFERENCE,
        lambda m: arrivals[TOPIC_REFERENCE].append(time.monotonic()),
        LOOP_QOS,
    )
    node.create_subscription(
        JointState,
        TOPIC_JOINT_STATES,
        lambda m: arrivals[TOPIC_JOINT_STATES].append(time.monotonic()),
        LOOP_QOS,
    )
    timing = {}

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name.endswith("pci8134_sim"):
                timing.update(
                    {
                        kv.key: int(kv.value)
                        for kv in status.values
                        if kv.key in ("commands_late", "commands_overrun", "command_timeouts")
                    }
                )

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    graph = Graph(nodes, log_dir=__import__("pathlib").Path(log_dir)).start()
    dead = {}
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and len(states) < 150:
            executor.spin_once(timeout_sec=0.01)
            dead = graph.dead()
            if dead:
                break
        settle = time.monotonic() + 1.2  # the driver's diagnostics come once a second
        while not dead and time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()
    last = states[-1] if states else None
    print(
        json.dumps(
            {
                "states": len(states),
                "dead": dead,
                "mode": last.mode if last else None,
                "hold_reason": last.hold_reason if last else "",
                "iae_position_mm": last.iae_position_mm if last else None,
                "driver_timing": timing,
                "rates_hz": {t: rate(a[-100:]) for t, a in arrivals.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
