"""Test-only observer: counts what reaches the graph's streams while a node is refused.

Uses only rclpy, the message packages and literal topic names / QoS profiles of its own (none of
the nodes' code), as an outside party on the bus would. Subscribes reliable and transient-local
(so a latched or kept sample published before the match still arrives), prints
{"ready": true} once subscribed; for each line on stdin it spins 1 s more (for messages still
in flight), then prints {"counts": {topic: n}} (what arrived since it started); it exits when
stdin is closed.

    startup_observer.py
"""

import json
import select
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hybrid_mt_msgs.msg import (
    AxisCommand,
    ControllerState,
    MotionCommand,
    TaskSpaceReference,
)

KEPT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: /clock and /diagnostics: best effort, volatile, which matches a writer of any kind.
ANY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
TOPICS = {
    "/hmt/reference": (TaskSpaceReference, KEPT),
    "/hmt/planned_path": (Path, KEPT),
    "/hmt/motion_command": (MotionCommand, KEPT),
    "/hmt/axis_command": (AxisCommand, KEPT),
    "/hmt/joint_states": (JointState, KEPT),
    "/hmt/controller_state": (ControllerState, KEPT),
    "/hmt/platform_pose": (PoseStamped, KEPT),
    "/clock": (Clock, ANY),
    "/diagnostics": (DiagnosticArray, ANY),
}


#: How long a question waits for messages still in flight before the counts are given, s.
SETTLE_S = 1.0


def main() -> None:
    rclpy.init()
    node = Node("hmt_startup_observer")
    counts = dict.fromkeys(TOPICS, 0)

    def counter(topic):
        def on_message(_msg) -> None:
            counts[topic] += 1

        return on_message

    for topic, (kind, qos) in TOPICS.items():
        node.create_subscription(kind, topic, counter(topic), qos)
    print(json.dumps({"ready": True}), flush=True)
    answer_at = None
    while True:
        rclpy.spin_once(node, timeout_sec=0.02)
        if answer_at is not None and time.monotonic() >= answer_at:
            print(json.dumps({"counts": counts}), flush=True)
            answer_at = None
        if answer_at is None and select.select([sys.stdin], [], [], 0)[0]:
            if not sys.stdin.readline():
                break  # stdin closed: the test is done
            answer_at = time.monotonic() + SETTLE_S
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
