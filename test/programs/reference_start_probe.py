"""Test-only: subscribe to /hmt/reference for ``wait_s`` with no controller up (no publisher of
/hmt/motion_command), then publish on /hmt/motion_command and keep listening; print JSON: the
samples seen before and after, and the first step after. rclpy, the message packages and literal
topic names only."""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from hybrid_mt_msgs.msg import MotionCommand, TaskSpaceReference


def main():
    wait_s = float(sys.argv[1])
    rclpy.init(args=[])
    node = Node("reference_start_probe")
    qos = QoSProfile(
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    steps = []
    node.create_subscription(
        TaskSpaceReference, "/hmt/reference", lambda m: steps.append(m.step_index), qos
    )
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    before = len(steps)
    node.create_publisher(MotionCommand, "/hmt/motion_command", 10)
    end = time.monotonic() + 20.0
    while time.monotonic() < end and len(steps) < before + 10:
        rclpy.spin_once(node, timeout_sec=0.05)
    after = steps[before:]
    print(
        json.dumps(
            {"before": before, "after": len(after), "first_after": after[0] if after else None}
        )
    )
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
