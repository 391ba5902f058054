"""The messaging floor of a lockstep step: the graph's topology with every law taken out.

Five processes stand in for the five loop nodes and pass the same message types over the same
topics, QoS and service as the real graph, in the same order per step, but compute nothing:

  driver      on axis command n: /clock = (n+1)T, then joint states of instant n+1
  generator   on /clock nT: reference sample n + 10 (the real generator's lookahead)
  controller  on joint states n: motion command, platform pose, controller state of step n
  splitter    on motion command n: AllocateMotion request; on its answer: axis command n
  allocator   AllocateMotion service, answers at once

plus a states-only observer, like the bench's monitor. The rate this reaches is what rclpy and
Fast DDS allow the real graph's step on this machine before any kinematics, control law, GA or
plant runs: the real graph's lockstep speed cannot exceed it. Used by ``make bench``
(``graph.lockstep_messaging_floor_vs_realtime``); ``python -m hybrid_mt_bringup.messaging_floor``
runs it alone.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

PERIOD_S = 0.02
ROLES = ("driver", "generator", "controller", "splitter", "allocator")


def _node(role: str, steps: int):
    """(node, start, ready) of the stand-in of ``role``: its publishers, subscriptions and
    pass-through callbacks; for the driver, ``start()`` publishes instant 0 and ``ready()`` says
    when the chain and the observer are matched (None for the other roles)."""
    import rclpy.task
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState

    from hybrid_mt_control.graph_interface import (
        CLOCK_QOS,
        JOINT_NAMES,
        LOOP_QOS,
        SERVICE_ALLOCATE,
        STREAM_QOS,
        TOPIC_AXIS_COMMAND,
        TOPIC_CONTROLLER_STATE,
        TOPIC_JOINT_STATES,
        TOPIC_MOTION_COMMAND,
        TOPIC_PLATFORM_POSE,
        TOPIC_REFERENCE,
        stamp_to_step,
        step_to_stamp,
    )
    from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference
    from hybrid_mt_msgs.srv import AllocateMotion

    node = Node(f"hmt_floor_{role}")
    start = ready = None
    if role == "driver":
        clock_pub = node.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
        joint_pub = node.create_publisher(JointState, TOPIC_JOINT_STATES, STREAM_QOS)

        def publish_instant(n: int) -> None:
            clock = ClockMsg()
            clock.clock.sec, clock.clock.nanosec = step_to_stamp(n, PERIOD_S)
            clock_pub.publish(clock)
            msg = JointState()
            msg.header.stamp = clock.clock
            msg.name = list(JOINT_NAMES)
            msg.position = [0.0] * len(JOINT_NAMES)
            joint_pub.publish(msg)

        current = [-1]  # instant whose readings are out

        def on_command(msg: AxisCommand) -> None:
            if msg.step_index == current[0] and current[0] + 1 < steps:
                current[0] += 1
                publish_instant(current[0])

        def resend() -> (
            None
        ):  # a sample lost while the graph starts up (the real driver does this too)
            if current[0] >= 0:
                publish_instant(current[0])

        node.create_subscription(AxisCommand, TOPIC_AXIS_COMMAND, on_command, LOOP_QOS)
        node.create_timer(0.2, resend)

        def start() -> None:
            current[0] = 0
            publish_instant(0)

        def ready() -> bool:  # the chain and the observer are matched
            return (
                joint_pub.get_subscription_count() >= 1
                and clock_pub.get_subscription_count() >= 1
                and node.count_publishers(TOPIC_AXIS_COMMAND) >= 1
                and node.count_subscribers(TOPIC_CONTROLLER_STATE) >= 1
            )
    elif role == "generator":
        ref_pub = node.create_publisher(TaskSpaceReference, TOPIC_REFERENCE, STREAM_QOS)

        def on_clock(msg: ClockMsg) -> None:
            n = stamp_to_step(msg.clock.sec, msg.clock.nanosec, PERIOD_S) + 10
            ref = TaskSpaceReference()
            ref.header.stamp.sec, ref.header.stamp.nanosec = step_to_stamp(n, PERIOD_S)
            ref.step_index, ref.total_steps = n, steps
            ref_pub.publish(ref)

        node.create_subscription(ClockMsg, "/clock", on_clock, CLOCK_QOS)
    elif role == "controller":
        command_pub = node.create_publisher(MotionCommand, TOPIC_MOTION_COMMAND, STREAM_QOS)
        state_pub = node.create_publisher(ControllerState, TOPIC_CONTROLLER_STATE, STREAM_QOS)
        pose_pub = node.create_publisher(PoseStamped, TOPIC_PLATFORM_POSE, STREAM_QOS)
        node.create_subscription(TaskSpaceReference, TOPIC_REFERENCE, lambda msg: None, STREAM_QOS)

        def on_readings(msg: JointState) -> None:
            n = stamp_to_step(msg.header.stamp.sec, msg.header.stamp.nanosec, PERIOD_S)
            command = MotionCommand()
            command.header.stamp = msg.header.stamp
            command.step_index = n
            command_pub.publish(command)
            pose = PoseStamped()
            pose.header.stamp = msg.header.stamp
            pose_pub.publish(pose)
            state = ControllerState()
            state.header.stamp = msg.header.stamp
            state.step_index = n
            state.mode = (
                ControllerState.MODE_FINISHED if n == steps - 1 else ControllerState.MODE_RUNNING
            )
            state_pub.publish(state)

        node.create_subscription(JointState, TOPIC_JOINT_STATES, on_readings, LOOP_QOS)
    elif role == "splitter":
        client = node.create_client(AllocateMotion, SERVICE_ALLOCATE)
        axis_pub = node.create_publisher(AxisCommand, TOPIC_AXIS_COMMAND, STREAM_QOS)

        def on_answer(msg: MotionCommand, future) -> None:
            out = AxisCommand()
            out.header = msg.header
            out.step_index = msg.step_index
            out.leg_command = [0.0] * 6
            out.base_command = [0.0] * 2
            out.mu_x, out.mu_y = future.result().mu_x, future.result().mu_y
            axis_pub.publish(out)

        def on_command(msg: MotionCommand) -> None:
            if not client.service_is_ready():  # the real splitter's fallback
                future = rclpy.task.Future()
                future.set_result(AllocateMotion.Response(success=True, mu_x=1.0, mu_y=1.0))
                on_answer(msg, future)
                return
            request = AllocateMotion.Request(
                step_index=msg.step_index,
                delta_pose=msg.reference_increment,
                platform_pose=msg.platform_pose,
                strategy="ga",
            )
            client.call_async(request).add_done_callback(lambda f, m=msg: on_answer(m, f))

        node.create_subscription(MotionCommand, TOPIC_MOTION_COMMAND, on_command, LOOP_QOS)
    elif role == "allocator":

        def on_request(request, response):
            response.success, response.mu_x, response.mu_y = True, 1.0, 1.0
            return response

        node.create_service(AllocateMotion, SERVICE_ALLOCATE, on_request)
    else:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    return node, start, ready


def run_role(role: str, steps: int) -> None:
    """Spin the stand-in of ``role`` until SIGINT (the driver: until it has started the run)."""
    import rclpy

    from hybrid_mt_control.graph_interface import end_process_middleware, make_executor

    rclpy.init(args=[])
    node, start, ready = _node(role, steps)
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if start is not None and ready():
                time.sleep(0.5)  # let the remaining matches settle (the real graph's start-up)
                start()
                start = None
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown(timeout_sec=2.0)
        end_process_middleware(node)


def measure(steps: int = 501, timeout_s: float = 120.0) -> float:
    """Lockstep speed (machine time per wall second) of the stand-in graph over ``steps`` steps,
    timed from the observer's first to its last controller state, as the real graph is."""
    from hybrid_mt_bringup.monitor import wait_until_finished
    from hybrid_mt_bringup.runner import Graph

    class _Processes(Graph):
        def start(self):
            for role in ROLES:
                self.processes[role] = subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "hybrid_mt_bringup.messaging_floor",
                        "--role",
                        role,
                        "--steps",
                        str(steps),
                    ],
                    env=self.env,
                )
            return self

    graph = _Processes([])
    try:
        record = wait_until_finished(graph, timeout_s, start=graph.start, record_commands=False)
    finally:
        graph.stop()
    if not record.finished:
        raise RuntimeError(f"the stand-in graph did not finish: {record.summary()}")
    return record.speed_vs_realtime(PERIOD_S)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="messaging_floor", description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=ROLES, help="run one stand-in node (used by measure())")
    parser.add_argument("--steps", type=int, default=501)
    args = parser.parse_args(argv)
    if args.role:
        run_role(args.role, args.steps)
        return 0
    print(f"messaging floor: {measure(args.steps):.1f}x real time ({args.steps} steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
