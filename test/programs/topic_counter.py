"""Test-only observer: counts what is published on the graph's command and stream topics.

Uses only rclpy and the message packages, with literal topic names and QoS of its own (nothing
of the nodes' code). Prints ``ready`` once its subscriptions exist, then, on SIGINT or SIGTERM,
one JSON object: topic -> messages received.

    topic_counter.py
"""

import json
import signal
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference

TOPICS = {
    "/hmt/motion_command": MotionCommand,
    "/hmt/axis_command": AxisCommand,
    "/hmt/reference": TaskSpaceReference,
    "/hmt/controller_state": ControllerState,
    "/joint_states": JointState,
}
#: Transient-local and reliable: it also receives what was published before it matched.
LISTEN = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def main() -> None:
    rclpy.init(args=[])
    node = Node("hmt_test_topic_counter")
    counts = dict.fromkeys(TOPICS, 0)
    for topic, kind in TOPICS.items():
        node.create_subscription(
            kind, topic, lambda _m, t=topic: counts.__setitem__(t, counts[t] + 1), LISTEN
        )
    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__("now", True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    print("ready", flush=True)
    while not stop["now"]:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps(counts), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
