"""Feed planning of part programs (feed_planning): every planned sample within the programmed
feed and the velocity, acceleration and jerk limits of all eight drives; exact stop at every
block; the reference on the programmed geometry; workspace refusals naming the line (#18)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid_mt_control.feed_planning import (
    AxisLimits,
    axis_positions,
    corner_points,
    distance_to_program,
    limit_violations,
    plan_program,
    plan_program_file,
)
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.part_program import ProgramError, parse_program
from hybrid_mt_control.trajectory_loading import load_checked_trajectory, load_trajectory

ROOT = Path(__file__).resolve().parents[3]
EXAMPLES = sorted((ROOT / "examples" / "programs").glob("*.ngc"))
MACHINE = load_machine()
LIMITS = AxisLimits.from_machine(MACHINE)
T = MACHINE.control_period_s


def plan(text: str, limits: AxisLimits = LIMITS):
    program = parse_program(text, "part.ngc", MACHINE.program_datum_mm)
    return plan_program(
        program,
        T,
        limits,
        MACHINE.geometry,
        MACHINE.base_travel_mm,
        rapid_feed_mm_s=MACHINE.rapid_feed_mm_min / 60.0,
    )


def drive_peaks(pose: np.ndarray) -> list[np.ndarray]:
    """Largest |first, second, third difference| / T^k of each of the eight drives."""
    q = axis_positions(pose, MACHINE.geometry)
    return [np.abs(np.diff(q, n=k, axis=0)).max(axis=0) / T**k for k in (1, 2, 3)]


def test_the_examples_exist():
    assert {p.stem for p in EXAMPLES} >= {"pocket", "helix", "five_axis"}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_programs_stay_within_every_drive_limit_and_the_feed_at_every_sample(path):
    planned = plan_program_file(path, T, MACHINE)
    pose = planned.trajectory.pose
    assert limit_violations(pose, T, MACHINE.geometry, LIMITS, planned.feed_mm_s) == []
    velocity, acceleration, jerk = drive_peaks(pose)
    assert np.all(velocity <= LIMITS.velocity * (1 + 1e-6))
    assert np.all(acceleration <= LIMITS.acceleration * (1 + 1e-6))
    assert np.all(jerk <= LIMITS.jerk * (1 + 1e-6))
    # Starts and ends at rest with zero acceleration: the first and last period move each drive
    # by no more than the jerk limit allows from rest (J T^3 / 6).
    q = axis_positions(pose, MACHINE.geometry)
    from_rest = LIMITS.jerk * T**3 / 6 * (1 + 1e-6) + 1e-12
    assert np.all(np.abs(q[1] - q[0]) <= from_rest) and np.all(np.abs(q[-1] - q[-2]) <= from_rest)
    # Passes every block end (exact stop) within 10 um.
    for move in planned.program.moves:
        gaps = np.linalg.norm(pose[:, :5] - move.end, axis=1)
        assert gaps.min() <= 0.01, (move.line, gaps.min())
    # The reference lies on the programmed geometry.
    assert distance_to_program(pose[:, :3], planned.program).max() <= 0.005


def test_a_long_line_runs_at_the_programmed_feed_and_never_above_it():
    planned = plan("G21 G90\nG1 X40 F120\nM2\n")
    speed = np.linalg.norm(np.diff(planned.trajectory.pose[:, :3], axis=0), axis=1) / T
    assert speed.max() <= 2.0 * (1 + 1e-6)  # F120 mm/min = 2 mm/s
    assert speed.max() >= 0.999 * 2.0


def test_a_fast_tilt_is_held_to_the_legs_limits():
    """A tilt alone at 6000 deg/min asks far more of the legs than they may do (about 200 mm/s):
    a leg limit binds (one of velocity, acceleration, jerk reached within 10 %), none is
    exceeded, and the base does not move."""
    planned = plan("G21 G90\nG1 A4 F6000\nM30\n")
    peaks = drive_peaks(planned.trajectory.pose)
    shares = [
        peak[:6] / limit[:6]
        for peak, limit in zip(peaks, (LIMITS.velocity, LIMITS.acceleration, LIMITS.jerk))
    ]
    assert max(share.max() for share in shares) <= 1 + 1e-6
    assert max(share.max() for share in shares) >= 0.9
    assert peaks[0][6:].max() <= 1e-9


def test_a_tighter_machine_gives_a_slower_plan():
    text = "G21 G90\nG1 X20 Y10 F3000\nG2 X30 Y0 R10\nM30\n"
    slow = AxisLimits(LIMITS.velocity / 2, LIMITS.acceleration / 2, LIMITS.jerk / 2)
    fast_plan, slow_plan = plan(text), plan(text, slow)
    assert slow_plan.trajectory.n_samples > fast_plan.trajectory.n_samples
    assert limit_violations(slow_plan.trajectory.pose, T, MACHINE.geometry, slow) == []


def test_a_dwell_stands_still_for_its_time():
    without = plan("G21 G90\nG1 X5 F300\nG1 X0\nM30\n")
    with_dwell = plan("G21 G90\nG1 X5 F300\nG4 P0.5\nG1 X0\nM30\n")
    extra = (with_dwell.trajectory.n_samples - without.trajectory.n_samples) * T
    assert abs(extra - 0.5) <= T
    lines = with_dwell.line
    assert (lines == 3).sum() >= round(0.5 / T) - 1  # the samples of the dwell belong to line 3


def test_inch_and_metric_programs_plan_the_same_path():
    metric = plan("G21 G90\nG1 X25.4 Y12.7 F254\nM30\n").trajectory.pose
    inch = plan("G20 G90\nG1 X1 Y0.5 F10\nM30\n").trajectory.pose
    assert metric.shape == inch.shape
    np.testing.assert_allclose(metric, inch, atol=1e-9)


@pytest.mark.parametrize(
    "text, line, reason",
    [
        ("G21 G90\nG1 X10 F300\nG1 X150\nM30\n", 3, "base_x"),
        ("G21 G90\nG1 X10 F300\nG1 Z60\nM30\n", 3, "stroke max"),
        ("G21 G90\nG1 Z-40 F300\nM30\n", 2, "stroke min"),
        ("G21 G90\nG1 X1 F300\nG1 A40\nM30\n", 3, "out of the workspace"),
    ],
)
def test_a_program_leaving_the_workspace_is_refused_with_its_line(text, line, reason):
    with pytest.raises(ProgramError) as info:
        plan(text)
    assert info.value.line == line
    assert reason in str(info.value)
    assert str(info.value).startswith(f"part.ngc:{line}:")


def test_a_refused_program_is_refused_by_the_generators_loader_too(tmp_path):
    path = tmp_path / "far.ngc"
    path.write_text("G21 G90\nG1 X10 F300\nG1 X150\nM30\n")
    with pytest.raises(ProgramError, match=r"far.ngc:3: .*base_x"):
        load_checked_trajectory(path, T, machine=MACHINE)


def test_load_trajectory_plans_a_program_at_the_control_period():
    path = next(p for p in EXAMPLES if p.stem == "helix")
    trajectory = load_trajectory(path, T)
    assert trajectory.name == "helix" and trajectory.period_s == T
    assert np.allclose(trajectory.pose[0, :3], MACHINE.program_datum_mm)


def test_distance_to_program_is_the_distance_to_the_geometry_and_at_corners_to_the_corner():
    program = parse_program("G21 G90\nG1 X10 F300\nG1 Y10\nM30\n", "l.ngc", (0.0, 0.0, 0.0))
    points = np.array([[5.0, 0.3, 0.0], [5.0, -0.2, 0.0], [10.4, -0.3, 0.0], [9.0, 5.0, 0.0]])
    expected = [0.3, 0.2, 0.5, 1.0]
    np.testing.assert_allclose(distance_to_program(points, program), expected, atol=0.0025)
    np.testing.assert_allclose(corner_points(program), [[10.0, 0.0, 0.0]])


def test_tangent_blocks_are_not_corners():
    program = parse_program(
        "G21 G90\nG1 X10 F300\nG3 X15 Y5 I0 J5\nG1 Y10\nM30\n", "t.ngc", (0.0, 0.0, 0.0)
    )
    assert corner_points(program).shape == (0, 3)


_STEP = st.floats(-6.0, 6.0, allow_nan=False)


@st.composite
def programs(draw):
    """Random G1/G2/G3 programs (R arcs of both senses) inside the base's and legs' reach."""
    lines = ["G21 G90 G17", f"F{draw(st.floats(60.0, 1200.0)):.1f}"]
    x = y = 0.0
    for _ in range(draw(st.integers(1, 6))):
        nx = float(np.clip(x + draw(_STEP), -30.0, 30.0))
        ny = float(np.clip(y + draw(_STEP), -30.0, 30.0))
        z = draw(st.floats(-3.0, 3.0))
        chord = math.hypot(nx - x, ny - y)
        if draw(st.booleans()) and chord > 0.01:
            radius = chord / 2 + draw(st.floats(0.01, 5.0))
            lines.append(f"G{draw(st.sampled_from([2, 3]))} X{nx:.4f} Y{ny:.4f} R{radius:.4f}")
        else:
            a = draw(st.floats(-3.0, 3.0))
            lines.append(f"G1 X{nx:.4f} Y{ny:.4f} Z{z:.4f} A{a:.3f}")
        x, y = nx, ny
    lines.append("M30")
    return "\n".join(lines) + "\n"


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(programs())
def test_random_programs_stay_within_every_drive_limit_and_the_feed(text):
    try:
        planned = plan(text)
    except ProgramError as error:
        assert "no motion" in str(error)  # every block went nowhere
        return
    pose = planned.trajectory.pose
    assert limit_violations(pose, T, MACHINE.geometry, LIMITS, planned.feed_mm_s) == []
    assert distance_to_program(pose[:, :3], planned.program).max() <= 0.005
    assert np.all(planned.durations_s >= 0.0)
