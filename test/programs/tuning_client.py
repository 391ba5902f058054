"""Test-only TuneGains client for test_tuning_action.py: sends a goal to the gain_tuner server.

Usage: tuning_client.py GOAL_JSON [--cancel-at LEVEL GENERATION] [--second-goal]
GOAL_JSON: TuneGains.Goal fields ({"trajectory": ..., "range_min": {"kc": [...]}, ...}); sent
as given, without client-side validation, so the server's own checks are exercised.
--cancel-at L G: cancel the goal on the feedback of level L, generation G (1-based).
--second-goal: on that feedback, first send the same goal again (the server must reject it).
Prints one JSON object per line: accepted, second_accepted, feedback..., result, diagnostics.
"""

import argparse
import json
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile

from hybrid_mt_msgs.action import TuneGains

DEADLINE_S = 45.0


def emit(**record):
    print(json.dumps(record, allow_nan=True), flush=True)


def gain_set(msg):
    return {"kc": list(msg.kc), "ke": list(msg.ke), "kv": list(msg.kv), "kp": list(msg.kp)}


def goal_from_json(fields: dict) -> TuneGains.Goal:
    goal = TuneGains.Goal()
    for key, value in fields.items():
        if isinstance(value, dict):
            target = getattr(goal, key)
            for family, values in value.items():
                setattr(target, family, [float(v) for v in values])
        elif isinstance(value, list):  # trajectories
            setattr(goal, key, [str(v) for v in value])
        else:
            setattr(goal, key, value)
    return goal


def spin_until(node, done, timeout_s=DEADLINE_S):
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise SystemExit("timed out")
        rclpy.spin_once(node, timeout_sec=0.02)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("goal")
    parser.add_argument("--cancel-at", type=int, nargs=2)
    parser.add_argument("--second-goal", action="store_true")
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("tuning_test_client")
    diagnostics = []
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: diagnostics.extend(s for s in m.status if s.hardware_id == "gain_tuner"),
        10,
    )
    client = ActionClient(
        node, TuneGains, "/hmt/tune_gains", feedback_sub_qos_profile=QoSProfile(depth=1000)
    )
    try:
        if not client.wait_for_server(timeout_sec=DEADLINE_S):
            raise SystemExit("action server not available")
        goal = goal_from_json(json.loads(args.goal))
        feedbacks = []
        state = {"second": None, "cancel_pending": False}

        def on_feedback(wrapped):
            f = wrapped.feedback
            feedbacks.append(f)
            if args.cancel_at and [f.control_level, f.generation] == args.cancel_at:
                if args.second_goal:
                    state["second"] = client.send_goal_async(goal)
                state["cancel_pending"] = True

        send = client.send_goal_async(goal, feedback_callback=on_feedback)
        spin_until(node, send.done)
        handle = send.result()
        emit(kind="accepted", accepted=handle.accepted)
        if not handle.accepted:
            # The reason: the server publishes /diagnostics at once on a rejection.
            spin_until(
                node,
                lambda: any(
                    kv.key == "last_rejection" and kv.value for s in diagnostics for kv in s.values
                ),
                5.0,
            )
            status = diagnostics[-1]
            values = {kv.key: kv.value for kv in status.values}
            level = status.level
            emit(
                kind="diagnostics",
                level=level[0] if isinstance(level, bytes) else int(level),
                message=status.message,
                last_rejection=values["last_rejection"],
                goals_rejected=int(values["goals_rejected"]),
            )
            return
        result_future = handle.get_result_async()
        cancel_sent_at = None
        while not result_future.done():
            rclpy.spin_once(node, timeout_sec=0.02)
            if state["cancel_pending"] and cancel_sent_at is None:
                if state["second"] is not None:
                    spin_until(node, state["second"].done)
                    emit(kind="second_accepted", accepted=state["second"].result().accepted)
                handle.cancel_goal_async()
                cancel_sent_at = len(feedbacks)
        wrapped = result_future.result()
        for f in feedbacks:
            emit(
                kind="feedback",
                level=f.control_level,
                generation=f.generation,
                generations=f.generations,
                best_cost=f.best_cost,
                mean_cost=f.mean_cost,
                best_cost_so_far=f.best_cost_so_far,
                evaluations=f.evaluations,
                best_gains=gain_set(f.best_gains),
            )
        r = wrapped.result
        emit(
            kind="result",
            status=wrapped.status,
            success=r.success,
            message=r.message,
            gains=gain_set(r.gains),
            evaluations=r.evaluations,
            wall_time_s=r.wall_time_s,
            gains_on_bound=list(r.gains_on_bound),
            usable=r.usable,
            refusal=r.refusal,
            cancel_sent_after_feedbacks=cancel_sent_at,
            levels=[
                {
                    "control_level": lv.control_level,
                    "gains": gain_set(lv.gains),
                    "iae_position_mm": lv.iae_position_mm,
                    "iae_orientation_rad": lv.iae_orientation_rad,
                    "er_max_position_mm": lv.er_max_position_mm,
                    "er_max_orientation_rad": lv.er_max_orientation_rad,
                    "best_cost": lv.best_cost,
                    "evaluations": lv.evaluations,
                    "wall_time_s": lv.wall_time_s,
                    "gains_on_bound": list(lv.gains_on_bound),
                    "allocation_check": list(lv.allocation_check),
                    "late_command_check": lv.late_command_check,
                    "certificate_refusal": lv.certificate_refusal,
                    "distinct_genomes": lv.distinct_genomes,
                    "certified_genomes": lv.certified_genomes,
                    "usable": lv.usable,
                    "per_path": [
                        {name: getattr(p, name) for name in p.get_fields_and_field_types()}
                        for p in lv.per_path
                    ],
                }
                for lv in r.levels
            ],
        )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
