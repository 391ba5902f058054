"""Test-only peer for the hybrid_mt_msgs interfaces across processes.

Roles (first argument):
  pub N               publish N TaskSpaceReference/AxisCommand samples once a subscriber is seen
  sub N               receive N samples and print each as a JSON record
  alloc_server        serve AllocateMotion (a test server: echoes inputs into the response)
  alloc_client        call AllocateMotion once and print the response
  tune_server         serve TuneGains (a test server: 3 feedbacks, then a result; honours cancel)
  tune_client [cancel]  send a goal, print feedback and the result (or cancel after feedback 1)
Each prints one JSON object per line on stdout; the test compares them.
"""

import json
import sys
import time

import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from hybrid_mt_msgs.action import TuneGains
from hybrid_mt_msgs.msg import AxisCommand, TaskSpaceReference
from hybrid_mt_msgs.srv import AllocateMotion

DEADLINE_S = 30.0


def emit(**record):
    print(json.dumps(record), flush=True)


def reference_sample(i: int) -> TaskSpaceReference:
    msg = TaskSpaceReference()
    msg.header.frame_id = "hmt_base"
    msg.header.stamp.sec = 100 + i
    msg.header.stamp.nanosec = 20_000_000 * i
    msg.step_index = i
    msg.total_steps = 501
    msg.trajectory = "three"
    msg.pose.x, msg.pose.y, msg.pose.z = 0.1 * i, -0.2 * i, 285.0 + 1e-9 * i
    msg.pose.alpha, msg.pose.beta, msg.pose.gamma = 1e-3 * i, -2e-3 * i, 0.0
    msg.velocity.x = 1.0 / 3.0
    msg.acceleration.y = -2.5
    msg.next_increment.z = 0.02
    msg.final = i == 4
    return msg


def axis_sample(i: int) -> AxisCommand:
    msg = AxisCommand()
    msg.step_index = i
    msg.leg_command = [float(k) + 0.125 * i for k in range(6)]
    msg.base_command = [-1.5 * i, 2.25]
    msg.mu_x, msg.mu_y = 0.25, 1.0
    msg.allocation_source = AxisCommand.ALLOCATION_FALLBACK
    return msg


def run_pub(node: Node, count: int):
    ref_pub = node.create_publisher(TaskSpaceReference, "/hmt/test_reference", 10)
    axis_pub = node.create_publisher(AxisCommand, "/hmt/test_axis_command", 10)
    start = time.monotonic()
    while ref_pub.get_subscription_count() == 0 or axis_pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - start > DEADLINE_S:
            raise SystemExit("no subscriber appeared")
    time.sleep(0.3)  # let the reliable writers finish matching before the first sample
    for i in range(count):
        ref_pub.publish(reference_sample(i))
        axis_pub.publish(axis_sample(i))
        rclpy.spin_once(node, timeout_sec=0.02)
    time.sleep(1.0)  # keep the writers alive while reliable delivery completes


def run_sub(node: Node, count: int):
    got = {"reference": [], "axis": []}
    node.create_subscription(
        TaskSpaceReference, "/hmt/test_reference", lambda m: got["reference"].append(m), 10
    )
    node.create_subscription(
        AxisCommand, "/hmt/test_axis_command", lambda m: got["axis"].append(m), 10
    )
    start = time.monotonic()
    while len(got["reference"]) < count or len(got["axis"]) < count:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - start > DEADLINE_S:
            break
    for m in got["reference"]:
        emit(
            kind="reference",
            equal=(m == reference_sample(m.step_index)),
            step_index=m.step_index,
            z=m.pose.z,
            stamp_ns=m.header.stamp.nanosec,
            trajectory=m.trajectory,
        )
    for m in got["axis"]:
        emit(
            kind="axis",
            equal=(m == axis_sample(m.step_index)),
            step_index=m.step_index,
            leg_command=list(m.leg_command),
            base_command=list(m.base_command),
        )


def run_alloc_server(node: Node):
    def handle(request, response):
        response.success = True
        response.mu_x = min(1.0, abs(request.delta_pose.x))
        response.mu_y = min(1.0, abs(request.delta_pose.y))
        response.objective_mm2 = request.platform_pose.z
        response.allocation_relevant = True
        response.strategy = request.strategy
        response.evaluations = request.step_index
        response.message = "test server"
        return response

    node.create_service(AllocateMotion, "/hmt/allocate_motion", handle)
    emit(kind="ready")
    start = time.monotonic()
    while time.monotonic() - start < DEADLINE_S:
        rclpy.spin_once(node, timeout_sec=0.05)


def run_alloc_client(node: Node):
    client = node.create_client(AllocateMotion, "/hmt/allocate_motion")
    if not client.wait_for_service(timeout_sec=DEADLINE_S):
        raise SystemExit("service not available")
    request = AllocateMotion.Request()
    request.step_index = 42
    request.delta_pose.x, request.delta_pose.y = 0.375, 0.5
    request.platform_pose.z = 283.25
    request.strategy = AllocateMotion.Request.STRATEGY_EXACT
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=DEADLINE_S)
    r = future.result()
    emit(
        kind="response",
        success=r.success,
        mu_x=r.mu_x,
        mu_y=r.mu_y,
        objective=r.objective_mm2,
        strategy=r.strategy,
        evaluations=r.evaluations,
        message=r.message,
    )


def run_tune_server(node: Node):
    def execute(goal_handle):
        goal = goal_handle.request
        for generation in range(1, 4):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result = TuneGains.Result(
                    success=False, message="cancelled", evaluations=generation - 1
                )
                return result
            feedback = TuneGains.Feedback()
            feedback.generation = generation
            feedback.generations = 3
            feedback.best_cost = 1.0 / generation
            feedback.best_gains.kc = [float(goal.seed)] * 6
            goal_handle.publish_feedback(feedback)
            time.sleep(0.3)
        goal_handle.succeed()
        result = TuneGains.Result(
            success=True,
            message=f"tuned {goal.trajectory}, law {goal.law}",
            evaluations=goal.population * 3,
        )
        result.gains.kv = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        result.gains.kp = [0.5, 1.5, 2.5, 3.5, 4.5, 5.5]
        result.gains_on_bound = ["kc_x"]
        return result

    ActionServer(
        node,
        TuneGains,
        "/hmt/tune_gains",
        execute_callback=execute,
        cancel_callback=lambda _goal: CancelResponse.ACCEPT,
    )
    emit(kind="ready")
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    start = time.monotonic()
    while time.monotonic() - start < DEADLINE_S:
        executor.spin_once(timeout_sec=0.05)


def run_tune_client(node: Node, cancel: bool):
    client = ActionClient(node, TuneGains, "/hmt/tune_gains")
    if not client.wait_for_server(timeout_sec=DEADLINE_S):
        raise SystemExit("action server not available")
    goal = TuneGains.Goal(
        trajectory="one",
        control_level=TuneGains.Goal.LEVEL_ALL,
        population=40,
        seed=7,
        law="paper",
    )
    feedbacks = []
    send = client.send_goal_async(goal, feedback_callback=lambda f: feedbacks.append(f.feedback))
    rclpy.spin_until_future_complete(node, send, timeout_sec=DEADLINE_S)
    handle = send.result()
    emit(kind="accepted", accepted=handle.accepted)
    if cancel:
        while not feedbacks:
            rclpy.spin_once(node, timeout_sec=0.05)
        cancel_future = handle.cancel_goal_async()
        rclpy.spin_until_future_complete(node, cancel_future, timeout_sec=DEADLINE_S)
    result_future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, result_future, timeout_sec=DEADLINE_S)
    wrapped = result_future.result()
    for f in feedbacks:
        emit(
            kind="feedback",
            generation=f.generation,
            best_cost=f.best_cost,
            kc=list(f.best_gains.kc),
        )
    r = wrapped.result
    emit(
        kind="result",
        status=wrapped.status,
        success=r.success,
        message=r.message,
        evaluations=r.evaluations,
        kv=list(r.gains.kv),
        kp=list(r.gains.kp),
        gains_on_bound=list(r.gains_on_bound),
    )


def main():
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node(f"interface_peer_{role}")
    try:
        if role == "pub":
            run_pub(node, int(sys.argv[2]))
        elif role == "sub":
            run_sub(node, int(sys.argv[2]))
        elif role == "alloc_server":
            run_alloc_server(node)
        elif role == "alloc_client":
            run_alloc_client(node)
        elif role == "tune_server":
            run_tune_server(node)
        elif role == "tune_client":
            run_tune_client(node, cancel=len(sys.argv) > 2 and sys.argv[2] == "cancel")
        else:
            raise SystemExit(f"unknown role {role}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
