"""The loop's per-period messages, serialized in place (cdr_layout): the controller's motion
command, platform pose and state, and the splitter's axis command. Each ``*_bytes`` function
returns what the message built field by field serializes to (test_cdr_layout,
test_loop_messages); the constant fields (frame id, level, mode, an empty hold reason) select
the template."""

from __future__ import annotations

from functools import lru_cache

from geometry_msgs.msg import PoseStamped

from hybrid_mt_control.cdr_layout import CdrLayout
from hybrid_mt_control.graph_interface import FRAME_BASE
from hybrid_mt_control.kinematics import orientation_quaternion
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand


@lru_cache(maxsize=None)
def _motion_command(control_level: int) -> CdrLayout:
    msg = MotionCommand(control_level=control_level)
    msg.header.frame_id = FRAME_BASE
    return CdrLayout(
        msg,
        (
            "header.stamp",
            "step_index",
            "delta_pose",
            "reference_increment",
            "platform_pose",
            "position_contour_error",
            "orientation_contour_error",
        ),
    )


def motion_command_bytes(
    stamp, step: int, level: int, delta, increment, platform, position_error, orientation_error
) -> bytes:
    """hybrid_mt_msgs/MotionCommand (frame base); vectors as sequences of floats."""
    return _motion_command(level).pack(
        (
            stamp.sec,
            stamp.nanosec,
            step,
            *delta,
            *increment,
            *platform,
            *position_error,
            *orientation_error,
        )
    )


@lru_cache(maxsize=None)
def _pose() -> CdrLayout:
    msg = PoseStamped()
    msg.header.frame_id = FRAME_BASE
    return CdrLayout(msg, ("header.stamp", "pose"))


def _pose_fields(pose) -> tuple[float, ...]:
    """A platform pose [6] (mm, rad) as position in m and Eq. 2's rotation as a quaternion."""
    x, y, z = (float(v) * 1e-3 for v in pose[:3])
    return (x, y, z, *orientation_quaternion(*(float(v) for v in pose[3:])))


def pose_stamped(pose, stamp) -> PoseStamped:
    """geometry_msgs/PoseStamped of a platform pose, frame base (a planned path's poses)."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME_BASE
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = _pose_fields(pose)
    return msg


def pose_bytes(pose, stamp) -> bytes:
    """:func:`pose_stamped`, serialized in place."""
    return _pose().pack((stamp.sec, stamp.nanosec, *_pose_fields(pose)))


@lru_cache(maxsize=None)
def _controller_state(mode: int, control_level: int) -> CdrLayout:
    msg = ControllerState(mode=mode, control_level=control_level)
    msg.header.frame_id = FRAME_BASE
    return CdrLayout(
        msg,
        (
            "header.stamp",
            "step_index",
            "reference_pose",
            "actual_pose",
            "platform_pose",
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


def controller_state_bytes(
    stamp, step: int, mode: int, level: int, reference, actual, platform, scalars, fk_iterations
) -> bytes:
    """hybrid_mt_msgs/ControllerState without a hold reason; ``scalars``: the seven float64
    fields from position_contour_error_mm to er_max_orientation_rad, in message order."""
    return _controller_state(mode, level).pack(
        (stamp.sec, stamp.nanosec, step, *reference, *actual, *platform, *scalars, fk_iterations)
    )


@lru_cache(maxsize=None)
def _axis_command() -> CdrLayout:
    msg = AxisCommand()
    msg.header.frame_id = FRAME_BASE
    return CdrLayout(
        msg,
        (
            "header.stamp",
            "step_index",
            "leg_command",
            "base_command",
            "mu_x",
            "mu_y",
            "allocation_source",
            "stop",
        ),
    )


def axis_command_bytes(stamp, step: int, legs, base, mu_x, mu_y, source: int, stop: bool):
    """hybrid_mt_msgs/AxisCommand, frame base (the splitter takes only such motion commands, and
    an axis command carries its motion command's header)."""
    return _axis_command().pack(
        (stamp.sec, stamp.nanosec, step, *legs, *base, mu_x, mu_y, source, stop)
    )
