"""The loop's messages serialized in place (hybrid_mt_control.loop_messages) are the bytes of the
same messages built field by field, as the nodes built them before."""

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message

from hybrid_mt_control.graph_interface import FRAME_BASE, array_to_vector
from hybrid_mt_control.loop_messages import (
    axis_command_bytes,
    controller_state_bytes,
    motion_command_bytes,
    pose_bytes,
    pose_stamped,
)
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand

RNG = np.random.default_rng(27)
STAMP = Time(sec=12, nanosec=340_000_000)


def test_a_motion_command_is_the_message_built_field_by_field():
    delta, increment, platform = RNG.normal(size=(3, 6))
    position_error, orientation_error = RNG.normal(size=(2, 3))
    msg = MotionCommand(step_index=617, control_level=MotionCommand.LEVEL_CCS)
    msg.header.stamp, msg.header.frame_id = STAMP, FRAME_BASE
    msg.delta_pose = array_to_vector(delta)
    msg.reference_increment = array_to_vector(increment)
    msg.platform_pose = array_to_vector(platform)
    e, o = msg.position_contour_error, msg.orientation_contour_error
    e.x, e.y, e.z = position_error.tolist()
    o.x, o.y, o.z = orientation_error.tolist()
    raw = motion_command_bytes(
        STAMP,
        617,
        MotionCommand.LEVEL_CCS,
        delta.tolist(),
        increment.tolist(),
        platform.tolist(),
        position_error.tolist(),
        orientation_error.tolist(),
    )
    assert raw == serialize_message(msg)


def test_a_pose_and_a_state_are_the_messages_built_field_by_field():
    pose = RNG.normal(size=6)
    assert pose_bytes(pose, STAMP) == serialize_message(pose_stamped(pose, STAMP))
    reference, actual, platform = RNG.normal(size=(3, 6))
    scalars = tuple(RNG.uniform(0, 1, 7).tolist())
    msg = ControllerState(step_index=9, mode=ControllerState.MODE_RUNNING, control_level=2)
    msg.header.stamp, msg.header.frame_id = STAMP, FRAME_BASE
    msg.reference_pose = array_to_vector(reference)
    msg.actual_pose = array_to_vector(actual)
    msg.platform_pose = array_to_vector(platform)
    (
        msg.position_contour_error_mm,
        msg.orientation_contour_error_rad,
        msg.position_path_distance_mm,
        msg.iae_position_mm,
        msg.iae_orientation_rad,
        msg.er_max_position_mm,
        msg.er_max_orientation_rad,
    ) = scalars
    msg.fk_iterations = 4
    raw = controller_state_bytes(
        STAMP,
        9,
        ControllerState.MODE_RUNNING,
        2,
        reference.tolist(),
        actual.tolist(),
        platform.tolist(),
        scalars,
        4,
    )
    assert raw == serialize_message(msg)


def test_an_axis_command_and_a_stop_are_the_messages_built_field_by_field():
    legs, base = RNG.normal(size=6), RNG.normal(size=2)
    for stop, source in ((False, AxisCommand.ALLOCATION_SERVICE), (True, 1)):
        msg = AxisCommand(step_index=33, allocation_source=source, stop=stop)
        msg.header.stamp, msg.header.frame_id = STAMP, FRAME_BASE
        msg.leg_command, msg.base_command = legs.tolist(), base.tolist()
        msg.mu_x, msg.mu_y = 0.25, 1.0
        raw = axis_command_bytes(STAMP, 33, legs.tolist(), base.tolist(), 0.25, 1.0, source, stop)
        assert raw == serialize_message(msg)
        assert deserialize_message(raw, AxisCommand).stop is stop
