"""Property-based fuzzing of every input validator: never raises, and accepts exactly the inputs
inside the documented limits (checked against an independent oracle)."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_control.validation import DEFAULT_LIMITS as L
from hybrid_mt_control.validation import (
    JOINTS,
    validate_allocation_request,
    validate_axis_command,
    validate_gains,
    validate_joint_state,
    validate_motion_command,
    validate_reference,
    validate_task_pose,
)

FUZZ = settings(max_examples=1000, deadline=None, database=None, derandomize=True)

any_value = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.text(max_size=3),
    st.none(),
    st.booleans(),
)
any_vector = st.one_of(
    st.lists(any_value, max_size=10),
    any_value,
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=8, max_size=8),
)


def finite(*values):
    return all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        for v in values
    )


def pose_ok(p):
    return (
        len(p) == 6
        and finite(*p)
        and abs(p[0]) <= L.position_xy_mm
        and abs(p[1]) <= L.position_xy_mm
        and L.z_min_mm <= p[2] <= L.z_max_mm
        and all(abs(a) <= L.angle_rad for a in p[3:])
    )


def rates_ok(v, lin, ang):
    return (
        len(v) == 6
        and finite(*v)
        and all(abs(x) <= lin for x in v[:3])
        and all(abs(x) <= ang for x in v[3:])
    )


near_pose = st.tuples(
    st.floats(-200, 200),
    st.floats(-200, 200),
    st.floats(150, 350),
    st.floats(-0.7, 0.7),
    st.floats(-0.7, 0.7),
    st.floats(-0.7, 0.7),
).map(list)
near_rates = st.lists(st.floats(-1e4, 1e4), min_size=6, max_size=6)


@FUZZ
@given(
    step=any_value,
    total=any_value,
    pose=any_vector,
    vel=any_vector,
    acc=any_vector,
    inc=any_vector,
)
def test_reference_validator_never_raises_on_garbage(step, total, pose, vel, acc, inc):
    assert isinstance(validate_reference(step, total, pose, vel, acc, inc), str)


@FUZZ
@given(
    pose=near_pose,
    vel=near_rates,
    inc=st.lists(st.floats(-20, 20), min_size=6, max_size=6),
    step=st.integers(-2, 600),
    total=st.integers(0, 600),
)
def test_reference_validator_accepts_exactly_the_envelope(pose, vel, inc, step, total):
    why = validate_reference(step, total, pose, vel, [0.0] * 6, inc)
    ok = (
        0 <= step < total
        and pose_ok(pose)
        and rates_ok(vel, L.speed_mm_s, L.angular_speed_rad_s)
        and rates_ok(inc, L.increment_mm, L.increment_rad)
    )
    assert (why == "") == ok, why
    if not ok:
        assert any(f in why for f in ("step_index", "pose", "velocity", "next_increment"))


@FUZZ
@given(
    names=st.one_of(st.just(list(JOINTS)), st.lists(st.text(max_size=6), max_size=9), any_value),
    positions=st.one_of(st.lists(st.floats(0.2, 0.35), min_size=8, max_size=8), any_vector),
)
def test_joint_state_validator(names, positions):
    why = validate_joint_state(names, positions)
    assert isinstance(why, str)
    try:
        good_names = [str(n) for n in names] == list(JOINTS)
    except TypeError:
        good_names = False
    if not good_names:
        assert why and "name" in why


@FUZZ
@given(
    legs=st.lists(st.floats(0.24, 0.33), min_size=6, max_size=6),
    base=st.lists(st.floats(-0.13, 0.13), min_size=2, max_size=2),
)
def test_joint_state_validator_accepts_exactly_the_ranges(legs, base):
    why = validate_joint_state(list(JOINTS), legs + base)
    ok = all(L.leg_min_mm <= v * 1e3 <= L.leg_max_mm for v in legs) and all(
        abs(v * 1e3) <= L.base_travel_mm for v in base
    )
    assert (why == "") == ok, why


@FUZZ
@given(
    delta=st.one_of(st.lists(st.floats(-2e4, 2e4), min_size=6, max_size=6), any_vector),
    inc=st.one_of(st.lists(st.floats(-1, 1), min_size=6, max_size=6), any_vector),
    pose=st.one_of(near_pose, any_vector),
)
def test_motion_command_validator(delta, inc, pose):
    why = validate_motion_command(delta, inc, pose)
    assert isinstance(why, str)
    if (
        isinstance(delta, list)
        and len(delta) == 6
        and finite(*delta)
        and any(abs(d) > L.max_command for d in delta)
    ):
        assert why.startswith("delta_pose")


@FUZZ
@given(
    legs=st.one_of(st.lists(st.floats(-2e4, 2e4), min_size=6, max_size=6), any_vector),
    base=st.one_of(st.lists(st.floats(-2e4, 2e4), min_size=2, max_size=2), any_vector),
    limit=st.floats(1.0, 1e4),
)
def test_axis_command_validator(legs, base, limit):
    why = validate_axis_command(legs, base, limit)
    assert isinstance(why, str)
    if (
        isinstance(legs, list)
        and isinstance(base, list)
        and len(legs) == 6
        and len(base) == 2
        and finite(*legs, *base)
    ):
        assert (why == "") == all(abs(v) <= limit for v in legs + base), why


@FUZZ
@given(
    delta=st.one_of(st.lists(st.floats(-20, 20), min_size=6, max_size=6), any_vector),
    pose=st.one_of(near_pose, any_vector),
)
def test_allocation_request_validator(delta, pose):
    why = validate_allocation_request(delta, pose)
    assert isinstance(why, str)
    if (
        isinstance(delta, list)
        and isinstance(pose, list)
        and len(delta) == 6
        and len(pose) == 6
        and finite(*delta)
        and finite(*pose)
    ):
        ok = rates_ok(delta, L.increment_mm, L.increment_rad) and pose_ok(pose)
        assert (why == "") == ok, why


@FUZZ
@given(
    values=st.one_of(st.lists(st.floats(-10, 1e6), min_size=6, max_size=6), any_vector),
    max_gain=st.floats(1.0, 1e5),
)
def test_gain_validator(values, max_gain):
    why = validate_gains("kv", values, max_gain)
    assert isinstance(why, str)
    if isinstance(values, list) and len(values) == 6 and finite(*values):
        assert (why == "") == all(0.0 <= v <= max_gain for v in values), why
        if why:
            assert why.startswith("kv.") and f"[0, {max_gain:g}]" in why


def test_messages_name_field_value_and_limit():
    why = validate_task_pose("pose", [0, 0, 400.0, 0, 0, 0])
    assert why == "pose.z = 400 mm is outside [200, 320] mm"
    assert (
        validate_reference(0, 1, [0, 0, 280, 0, 0, float("nan")], [0] * 6, [0] * 6, [0] * 6)
        == "pose.gamma is not a finite number (nan)"
    )
    assert (
        validate_axis_command([0] * 6, [0, 2e4], 1e4)
        == "axis command base_y = 20000 card units is outside [-10000, 10000] card units"
    )
    assert (
        validate_joint_state(list(JOINTS), [0.28] * 7)
        == "joint_states.position has 7 values, expected 8"
    )
