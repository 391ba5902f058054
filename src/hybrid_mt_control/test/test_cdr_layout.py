"""Messages published without being built (hybrid_mt_control.cdr_layout): the packed bytes are
the serialization of the message built field by field, for every stream the loop publishes."""

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from hybrid_mt_control.cdr_layout import CdrLayout
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand

doubles = st.floats(allow_nan=False, width=64)
u32 = st.integers(0, 2**32 - 1)


def built(msg_type, frame_id="base", **fields):
    msg = msg_type()
    msg.header.frame_id = frame_id
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@settings(max_examples=50, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    u32,
    u32,
    st.lists(doubles, min_size=24, max_size=24),
)
def test_a_motion_command_packs_to_its_serialization(sec, nanosec, step, values):
    paths = (
        "header.stamp",
        "step_index",
        "delta_pose",
        "reference_increment",
        "platform_pose",
        "position_contour_error",
        "orientation_contour_error",
    )
    layout = CdrLayout(built(MotionCommand, control_level=2), paths)
    msg = built(MotionCommand, control_level=2, step_index=step)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    for k, name in enumerate(("x", "y", "z", "alpha", "beta", "gamma")):
        for j, vector in enumerate((msg.delta_pose, msg.reference_increment, msg.platform_pose)):
            setattr(vector, name, values[6 * j + k])
    for j, vector in enumerate((msg.position_contour_error, msg.orientation_contour_error)):
        vector.x, vector.y, vector.z = values[18 + 3 * j : 21 + 3 * j]
    assert layout.pack((sec, nanosec, step, *values)) == serialize_message(msg)


@settings(max_examples=50, deadline=None)
@given(u32, st.lists(doubles, min_size=10, max_size=10), st.integers(0, 2), st.booleans())
def test_an_axis_command_packs_to_its_serialization_with_its_source_and_stop(
    step, values, source, stop
):
    layout = CdrLayout(
        built(AxisCommand),
        ("step_index", "leg_command", "base_command", "mu_x", "mu_y", "allocation_source", "stop"),
    )
    msg = built(
        AxisCommand,
        step_index=step,
        leg_command=values[:6],
        base_command=values[6:8],
        mu_x=values[8],
        mu_y=values[9],
        allocation_source=source,
        stop=stop,
    )
    raw = layout.pack((step, *values, source, stop))
    assert raw == serialize_message(msg)
    assert deserialize_message(raw, AxisCommand).stop is stop


def test_a_controller_state_and_a_pose_pack_to_their_serializations():
    rng = np.random.default_rng(5)
    v = rng.normal(size=30)
    state = CdrLayout(
        built(ControllerState, mode=1, control_level=2),
        ("header.stamp", "step_index", "reference_pose", "actual_pose", "platform_pose")
        + (
            "position_contour_error_mm",
            "orientation_contour_error_rad",
            "position_path_distance_mm",
            "iae_position_mm",
            "iae_orientation_rad",
            "er_max_position_mm",
            "er_max_orientation_rad",
            "fk_iterations",
        ),
    )
    msg = built(ControllerState, mode=1, control_level=2, step_index=7, fk_iterations=3)
    msg.header.stamp.sec = 4
    for j, vector in enumerate((msg.reference_pose, msg.actual_pose, msg.platform_pose)):
        for k, name in enumerate(("x", "y", "z", "alpha", "beta", "gamma")):
            setattr(vector, name, float(v[6 * j + k]))
    scalars = [float(x) for x in v[18:25]]
    (
        msg.position_contour_error_mm,
        msg.orientation_contour_error_rad,
        msg.position_path_distance_mm,
        msg.iae_position_mm,
        msg.iae_orientation_rad,
        msg.er_max_position_mm,
        msg.er_max_orientation_rad,
    ) = scalars
    assert state.pack((4, 0, 7, *v[:18], *scalars, 3)) == serialize_message(msg)
    pose = CdrLayout(built(PoseStamped), ("header.stamp", "pose"))
    msg = built(PoseStamped)
    msg.pose.position.x, msg.pose.orientation.w = 1.5, 0.25
    assert pose.pack((0, 0, 1.5, 0, 0, 0, 0, 0, 0.25)) == serialize_message(msg)


def test_a_string_a_wrong_order_or_a_wrong_count_is_refused():
    with pytest.raises(ValueError, match="hold_reason: string has no fixed layout"):
        CdrLayout(ControllerState(), ("hold_reason",))
    with pytest.raises(ValueError, match="field order"):
        CdrLayout(AxisCommand(), ("mu_x", "step_index"))
    layout = CdrLayout(AxisCommand(), ("mu_x", "mu_y"))
    with pytest.raises(ValueError, match="expected 2 values, got 1"):
        layout.pack((1.0,))
