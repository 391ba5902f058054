"""The input gate without a graph: stamps are (sec, nanosec) tuples, times fake-clock floats."""

from hypothesis import given
from hypothesis import strategies as st

from hybrid_mt_control.input_gate import (
    RejectionLog,
    ResendLimit,
    StampOrder,
    reference_window_refusal,
    topic_key,
)
from hybrid_mt_control.splitter_policy import AllocationBreaker
from hybrid_mt_control.validation import frame_refusal, validate_axis_command


def test_a_stale_or_duplicated_stamp_is_refused_and_only_a_taken_one_moves_the_order():
    order = StampOrder()
    assert order.refusal((1, 0)) == ""
    order.taken((1, 0))
    assert order.refusal((1, 0)).startswith("stale: stamped 1.000000 s")
    assert order.refusal((0, 980_000_000)).startswith("stale")
    assert order.refusal((1, 1)) == ""  # a driver catching up: any later stamp
    assert order.refusal((1, 20_000_000)) == ""
    # Not taken (its content failed): the order still stands at 1.0 s.
    assert order.refusal((1, 10_000_000)) == ""


def test_the_drivers_order_takes_a_repeat_of_the_last_instant_but_not_an_earlier_one():
    order = StampOrder(repeat_ok=True)
    order.taken((1, 20))
    assert order.refusal((1, 20)) == ""
    assert order.refusal((1, 0)).startswith("stale")


@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 999_999_999)), max_size=40))
def test_the_taken_stamps_strictly_increase_whatever_arrives(stamps):
    order, taken = StampOrder(), []
    for key in stamps:
        if not order.refusal(key):
            order.taken(key)
            taken.append(key)
    assert all(a < b for a, b in zip(taken, taken[1:]))


def test_a_repeat_is_answered_at_most_once_per_interval_and_the_memory_is_bounded():
    limit = ResendLimit(0.05, keep=4)
    assert limit.allow(7, 0.0)
    assert not limit.allow(7, 0.01)
    assert limit.allow(8, 0.01)  # another key
    assert limit.allow(7, 0.06)
    for k in range(100):
        limit.allow(k, 1.0)
    assert len(limit.sent_at) <= 5


def test_the_reference_window_refuses_behind_and_too_far_ahead():
    assert reference_window_refusal(10, 10, 2000) == ""
    assert reference_window_refusal(2009, 10, 2000) == ""
    assert "behind" in reference_window_refusal(9, 10, 2000)
    assert "2000 or more samples ahead of 10" in reference_window_refusal(2010, 10, 2000)


def test_rejections_are_counted_per_topic_and_duplicates_apart():
    log = RejectionLog(["/hmt/reference", "/hmt/joint_states"])
    log.reject("/hmt/reference", "a")
    log.reject("/hmt/reference", "b")
    log.duplicate()
    values = log.values()
    assert values["rejected_reference"] == "2" and values["rejected_joint_states"] == "0"
    assert values["duplicates_dropped"] == "1" and values["last_rejection"] == "b"
    assert log.total == 2
    assert topic_key("/hmt/axis_command") == "axis_command"


def test_a_wrong_frame_names_topic_field_expected_and_got():
    assert frame_refusal("/hmt/axis_command", "hmt_base", "hmt_base") == ""
    assert (
        frame_refusal("/hmt/axis_command", "map", "hmt_base")
        == "/hmt/axis_command header.frame_id: expected 'hmt_base', got 'map'"
    )
    assert "got ''" in frame_refusal("/hmt/reference", "", "hmt_base")


def test_a_non_finite_leg_command_names_the_leg():
    legs = [0.0] * 6
    legs[3] = float("nan")
    assert validate_axis_command(legs, [0.0, 0.0], 1e4).startswith("leg_command.leg_4 ")
    assert validate_axis_command([0.0] * 6, [0.0, float("inf")], 1e4).startswith(
        "base_command.base_y "
    )


def test_the_breaker_opens_on_a_timeout_probes_once_a_period_and_closes_on_an_answer():
    breaker = AllocationBreaker(probe_period_s=1.0)
    assert breaker.state == "closed" and not breaker.probe_due(0.0)
    assert breaker.timed_out(10.0) and breaker.state == "open"
    assert not breaker.timed_out(10.1)  # already open: one trip
    assert not breaker.probe_due(10.5)
    assert breaker.probe_due(11.0) and not breaker.probe_due(11.5)
    assert breaker.probe_due(12.0)
    assert breaker.answered() and breaker.state == "closed"
    assert not breaker.answered()
    assert (breaker.trips, breaker.probes) == (1, 2)
    assert breaker.timed_out(20.0) and breaker.trips == 2


def test_the_header_read_in_place_is_the_decoded_one():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from hybrid_mt_control.input_gate import cdr_header
    from hybrid_mt_msgs.msg import AxisCommand, MotionCommand, TaskSpaceReference

    for frame in ("hmt_base", "", "a", "abcd", "map12"):  # every alignment of the step after it
        for kind in (AxisCommand, MotionCommand, TaskSpaceReference):
            msg = kind(step_index=4_000_000_007)
            msg.header.frame_id = frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = -3, 999_999_999
            assert cdr_header(serialize_message(msg)) == ((-3, 999_999_999), frame, 4_000_000_007)
        reading = JointState(name=["leg_1"], position=[0.28])
        reading.header.frame_id = frame
        reading.header.stamp.sec = 12
        assert cdr_header(serialize_message(reading), with_step=False) == ((12, 0), frame, None)
    assert cdr_header(b"\x00\x01\x00\x00") is None
    assert cdr_header(serialize_message(AxisCommand())[:18]) is None
