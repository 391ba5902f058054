"""Input validation at every boundary of the graph, ROS-free.

Each validator takes plain values (what a node pulls out of a message) and returns an empty
string when the input is acceptable, or one sentence naming the field, the value and the limit
(what the node logs and puts in /diagnostics). Validators never raise, whatever they are fed:
that is property-tested with hypothesis (src/hybrid_mt_control/test/test_validation.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

AXES = ("x", "y", "z", "alpha", "beta", "gamma")
JOINTS = ("leg_1", "leg_2", "leg_3", "leg_4", "leg_5", "leg_6", "base_x", "base_y")


@dataclass(frozen=True)
class Limits:
    """The envelope every input must stay in (mm, rad, s; card units for commands).

    Defaults: the paper's machine (legs 258..308 mm) with margins for a measurement just past a
    stroke end, a base travel of +/-100 mm, and rates far above any paper trajectory (the
    spirals move at up to about 10 mm/s and 0.2 rad/s).
    """

    position_xy_mm: float = 150.0
    z_min_mm: float = 200.0
    z_max_mm: float = 320.0
    angle_rad: float = 0.5
    speed_mm_s: float = 500.0
    angular_speed_rad_s: float = 5.0
    accel_mm_s2: float = 1e4
    angular_accel_rad_s2: float = 100.0
    increment_mm: float = 10.0
    increment_rad: float = 0.1
    leg_min_mm: float = 250.0
    leg_max_mm: float = 316.0
    base_travel_mm: float = 110.0
    max_command: float = 1e4
    max_steps: int = 10_000_000


DEFAULT_LIMITS = Limits()


def _number(value) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return number


def _vector(field: str, values, size: int, names=None) -> tuple[list[float], str]:
    """(the values as floats, '') or ([], why not); ``names`` name the items (default: the task
    axes for 6, the joints for 8, else the index)."""
    try:
        items = list(values)
    except TypeError:
        return [], f"{field} is not a sequence"
    if len(items) != size:
        return [], f"{field} has {len(items)} values, expected {size}"
    numbers = []
    for i, v in enumerate(items):
        x = _number(v)
        if x is None or not math.isfinite(x):
            if names is None:
                names = AXES if size == 6 else (JOINTS if size == 8 else range(size))
            name = names[i]
            return [], f"{field}.{name} is not a finite number ({v!r})".replace("np.float64(", "(")
        numbers.append(x)
    return numbers, ""


def _bound(field: str, value: float, low: float, high: float, unit: str) -> str:
    if value < low or value > high:
        u = f" {unit}" if unit else ""
        return f"{field} = {value:.6g}{u} is outside [{low:g}, {high:g}]{u}"
    return ""


def validate_task_pose(field: str, pose, limits: Limits = DEFAULT_LIMITS) -> str:
    """A tool or platform pose (mm, rad) inside the machine's envelope."""
    values, why = _vector(field, pose, 6)
    if why:
        return why
    x, y, z, *angles = values
    for name, v in (("x", x), ("y", y)):
        why = _bound(f"{field}.{name}", v, -limits.position_xy_mm, limits.position_xy_mm, "mm")
        if why:
            return why
    why = _bound(f"{field}.z", z, limits.z_min_mm, limits.z_max_mm, "mm")
    if why:
        return why
    for name, v in zip(AXES[3:], angles):
        why = _bound(f"{field}.{name}", v, -limits.angle_rad, limits.angle_rad, "rad")
        if why:
            return why
    return ""


def _rates(field: str, values, lin: float, ang: float, unit_lin: str, unit_ang: str) -> str:
    numbers, why = _vector(field, values, 6)
    if why:
        return why
    for name, v in zip(AXES, numbers):
        limit, unit = (lin, unit_lin) if name in ("x", "y", "z") else (ang, unit_ang)
        why = _bound(f"{field}.{name}", v, -limit, limit, unit)
        if why:
            return why
    return ""


def validate_reference(
    step_index,
    total_steps,
    pose,
    velocity,
    acceleration,
    next_increment,
    limits: Limits = DEFAULT_LIMITS,
) -> str:
    """A TaskSpaceReference sample."""
    step, total = _number(step_index), _number(total_steps)
    if step is None or total is None or not (0 <= step < total <= limits.max_steps):
        return f"step_index {step_index!r} must be in [0, total_steps = {total_steps!r})"
    return (
        validate_task_pose("pose", pose, limits)
        or _rates(
            "velocity", velocity, limits.speed_mm_s, limits.angular_speed_rad_s, "mm/s", "rad/s"
        )
        or _rates(
            "acceleration",
            acceleration,
            limits.accel_mm_s2,
            limits.angular_accel_rad_s2,
            "mm/s^2",
            "rad/s^2",
        )
        or _rates(
            "next_increment",
            next_increment,
            limits.increment_mm,
            limits.increment_rad,
            "mm",
            "rad",
        )
    )


def validate_joint_state(names, positions_m, limits: Limits = DEFAULT_LIMITS) -> str:
    """The card driver's JointState: the eight joints in order, positions (m) in their ranges."""
    try:
        name_list = [str(n) for n in names]
    except TypeError:
        return "joint_states.name is not a sequence"
    if name_list != list(JOINTS):
        return f"joint_states.name must be {list(JOINTS)}, got {name_list[:10]}"
    values, why = _vector("joint_states.position", positions_m, 8)
    if why:
        return why
    for name, v in zip(JOINTS, values):
        mm = v * 1e3
        if name.startswith("leg"):
            why = _bound(
                f"joint_states.position.{name}", mm, limits.leg_min_mm, limits.leg_max_mm, "mm"
            )
        else:
            why = _bound(
                f"joint_states.position.{name}",
                mm,
                -limits.base_travel_mm,
                limits.base_travel_mm,
                "mm",
            )
        if why:
            return why
    return ""


def validate_motion_command(
    delta_pose, reference_increment, platform_pose, limits: Limits = DEFAULT_LIMITS
) -> str:
    """A MotionCommand before it is split: finite, bounded command; plausible increment and
    pose."""
    values, why = _vector("delta_pose", delta_pose, 6)
    if why:
        return why
    for name, v in zip(AXES, values):
        why = _bound(
            f"delta_pose.{name}", v, -limits.max_command, limits.max_command, "card units"
        )
        if why:
            return why
    return _rates(
        "reference_increment",
        reference_increment,
        limits.increment_mm,
        limits.increment_rad,
        "mm",
        "rad",
    ) or validate_task_pose("platform_pose", platform_pose, limits)


def validate_axis_command(leg_command, base_command, max_command: float) -> str:
    """An AxisCommand at the card: 6 + 2 finite commands within +/- max_command."""
    legs, why = _vector("leg_command", leg_command, 6, JOINTS[:6])
    if why:
        return why
    base, why = _vector("base_command", base_command, 2, JOINTS[6:])
    if why:
        return why
    for name, v in zip(JOINTS, legs + base):
        why = _bound(f"axis command {name}", v, -max_command, max_command, "card units")
        if why:
            return why
    return ""


def frame_refusal(topic: str, frame_id, expected: str) -> str:
    """A stamped input's ``header.frame_id`` against the frame its interface defines."""
    if frame_id == expected:
        return ""
    return f"{topic} header.frame_id: expected {expected!r}, got {str(frame_id)[:64]!r}"


def validate_allocation_request(delta_pose, platform_pose, limits: Limits = DEFAULT_LIMITS) -> str:
    """An AllocateMotion request: a plausible step at a pose inside the envelope."""
    return _rates(
        "delta_pose", delta_pose, limits.increment_mm, limits.increment_rad, "mm", "rad"
    ) or validate_task_pose("platform_pose", platform_pose, limits)


def validate_gains(name: str, values: Sequence, max_gain: float) -> str:
    """One gain family (kc, ke, kv, kp): six finite values in [0, max_gain]."""
    numbers, why = _vector(name, values, 6)
    if why:
        return why
    for axis, v in zip(AXES, numbers):
        why = _bound(f"{name}.{axis}", v, 0.0, max_gain, "")
        if why:
            return why
    return ""
