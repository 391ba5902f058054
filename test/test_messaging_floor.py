"""The messaging-floor stand-in graph (the bench's bound on lockstep speed) runs to its end over
DDS: five stand-in processes, the real topics, types, QoS and allocation service."""

import math

from hybrid_mt_bringup import messaging_floor


def test_stand_in_graph_runs_every_step_and_reports_a_speed(isolated_domain):
    speed = messaging_floor.measure(steps=60, timeout_s=90.0)
    # 59 periods of 20 ms of machine time in a positive, finite wall time
    assert math.isfinite(speed) and speed > 0.0
