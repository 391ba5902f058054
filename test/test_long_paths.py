"""The long test paths (hybrid_mt_control.long_paths): feasible, as long as asked, the bench's
circle CSV written from bench_circle, and the tour's stops and straight moves where its schedule
says. No ROS needed."""

import math

import numpy as np
import pytest

from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_control.long_paths import (
    HOME_Z_MM,
    bench_circle,
    multi_axis_tour,
    repeat_closed_path,
    tour_schedule,
)
from hybrid_mt_control.trajectories import AXIS_NAMES, check_feasibility, trajectory_from_csv

GEOMETRY = PlatformGeometry()
#: Legs stay this far inside the stroke (mm): room for the controller's errors and the card
#: driver's 0.5 mm soft limits.
STROKE_MARGIN_MM = 5.0
T = 0.02


def _inside_the_stroke_with_margin(legs):
    assert legs.min() >= GEOMETRY.stroke_min_mm + STROKE_MARGIN_MM, legs.min()
    assert legs.max() <= GEOMETRY.stroke_max_mm - STROKE_MARGIN_MM, legs.max()


@pytest.mark.parametrize("duration_s", [10.0, 125.0, 7.31])
def test_the_circle_is_as_long_as_asked_and_feasible(duration_s):
    circle = bench_circle(duration_s)
    n = int(round(duration_s / T))
    assert circle.name == "bench_circle" and circle.n_samples == n + 1
    np.testing.assert_allclose(circle.time_s, np.arange(n + 1) * T)
    _inside_the_stroke_with_margin(check_feasibility(circle))


def test_the_circle_is_the_bench_formula_with_exact_derivatives():
    circle = bench_circle(20.0)
    t = circle.time_s
    w, deg = 2 * np.pi / 10.0, np.pi / 180
    expected = np.column_stack(
        [
            8 * (np.cos(w * t) - 1),
            8 * np.sin(w * t),
            265 + 2 * np.sin(w * t),
            2 * deg * np.sin(w * t),
            2 * deg * (np.cos(w * t) - 1),
            0 * t,
        ]
    )
    np.testing.assert_allclose(circle.pose, expected, rtol=0, atol=1e-12)
    # rate and acceleration against central differences of the samples: their errors are
    # (w h)^2 / 6 |f'| <= 1.4e-4 mm/s and (w h)^2 / 12 |f''| <= 0.5e-4 mm/s^2
    np.testing.assert_allclose(
        circle.rate[1:-1], (circle.pose[2:] - circle.pose[:-2]) / (2 * T), rtol=0, atol=2e-4
    )
    second = (circle.pose[2:] - 2 * circle.pose[1:-1] + circle.pose[:-2]) / T**2
    np.testing.assert_allclose(circle.accel[1:-1], second, rtol=0, atol=1e-4)
    np.testing.assert_array_equal(circle.pose[0], [0, 0, HOME_Z_MM, 0, 0, 0])
    # closed: one lap later it is back
    np.testing.assert_allclose(circle.pose[500], circle.pose[0], atol=1e-9)


def test_the_bench_csv_is_bench_circle_to_its_precision(tmp_path):
    bench = pytest.importorskip("hybrid_mt_bringup.bench_circle")
    path = bench._circle_csv(tmp_path / "circle.csv", 30.0)
    read = trajectory_from_csv(path)
    circle = bench_circle(30.0)
    assert read.n_samples == circle.n_samples
    np.testing.assert_allclose(read.time_s, circle.time_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(read.pose, circle.pose, rtol=0, atol=1e-9)  # written "%.9f"


@pytest.mark.parametrize("duration_s", [150.0, 30.0, 300.0])
def test_the_tour_is_as_long_as_asked_feasible_and_moves_every_axis(duration_s):
    tour = multi_axis_tour(duration_s)
    assert tour.n_samples == int(round(duration_s / T)) + 1
    assert tour.active_axes == AXIS_NAMES
    _inside_the_stroke_with_margin(check_feasibility(tour))
    # starts at home and ends at rest (the last sample ends the final ramp: its central
    # difference reaches 1e-4 s into it, ~1e-11 mm/s)
    np.testing.assert_allclose(tour.pose[0], [0, 0, HOME_Z_MM, 0, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(tour.rate[0], 0.0)
    np.testing.assert_allclose(tour.rate[-1], 0.0, atol=1e-9)


def test_the_tour_has_its_amplitudes():
    tour = multi_axis_tour()
    span = np.ptp(tour.pose, axis=0)
    assert span[0] >= 20.0 and span[1] >= 25.0  # x-y figure (12, 14 mm) and straight moves
    assert span[2] >= 8.0  # z wave 3 mm and the 4 mm move
    deg = math.pi / 180
    assert np.abs(tour.pose[:, 3:5]).max() <= 3 * deg + 1e-12
    assert np.abs(tour.pose[:, 3:5]).max() >= 2.5 * deg
    assert 4.5 * deg <= np.abs(tour.pose[:, 5]).max() <= 5 * deg + 1e-12


def _samples(window):
    a, b = window
    return slice(int(round(a / T)) + 1, int(round(b / T)))


@pytest.mark.parametrize("duration_s", [150.0, 30.0])
def test_the_tour_stops_and_moves_along_one_axis_where_its_schedule_says(duration_s):
    tour = multi_axis_tour(duration_s)
    phases = tour_schedule(duration_s)
    assert len(phases["stop"]) == 2
    tangent, _n, _k = tour.position_frame()
    turning, _n, _k = tour.orientation_frame()
    for window in phases["stop"]:
        assert window[1] - window[0] >= 4.0 * duration_s / 150.0
        part = _samples(window)
        np.testing.assert_array_equal(tour.rate[part], 0.0)  # exactly still
        np.testing.assert_array_equal(tangent[part], 0.0)
        assert np.ptp(tour.pose[part], axis=0).max() == 0.0
    for axis in range(3):
        windows = phases["xyz"[axis]]
        assert windows
        for window in windows:
            part = _samples(window)
            others = [a for a in range(6) if a != axis]
            np.testing.assert_array_equal(tour.rate[part][:, others], 0.0)
            assert np.all(np.abs(tangent[part][:, axis]) == 1.0)  # straight along the axis
            np.testing.assert_array_equal(turning[part], 0.0)
    for window in phases["figure"]:
        middle = _samples(((window[0] + window[1]) / 2 - 0.5, (window[0] + window[1]) / 2 + 0.5))
        assert np.all(np.abs(tour.rate[middle]) > 0.0)


@pytest.mark.parametrize("delay_s", [0.0, 0.01])
def test_the_machine_runs_the_tour_without_meeting_a_limit(delay_s):
    """The simulator (hybrid_mt_ga) with a certified gain set, on time and one step late: no
    hold, no splitter stop, no soft limit, and the tool within 2 mm / 0.03 rad of the path."""
    closed_loop = pytest.importorskip("hybrid_mt_ga.closed_loop")
    from hybrid_mt_control.gains import Gains

    gains = Gains(
        np.full(6, 0.05),
        np.full(6, 1.0),
        np.array([273.0, 294, 192, 192, 192, 192]),
        np.full(6, 5.0),
    )
    tour = multi_axis_tour()
    result = closed_loop.simulate(tour, gains, closed_loop.MachineModel(command_delay_s=delay_s))
    assert result.diverged_at[0] < 0, result.reason
    assert result.stop_commands[0] == 0 and result.soft_limit_stops[0] == 0
    error = result.tool_pose[0] - tour.pose
    assert np.linalg.norm(error[:, :3], axis=1).max() < 2.0
    assert np.linalg.norm(error[:, 3:], axis=1).max() < 0.03


@pytest.mark.parametrize("program", ["pocket", "helix", "five_axis"])
def test_a_closed_part_program_repeats_whole_without_a_seam(program, tmp_path):
    from hybrid_mt_control.trajectories import write_trajectory_csv
    from hybrid_mt_control.trajectory_loading import load_trajectory

    plan = load_trajectory(f"examples/programs/{program}.ngc", T)
    one_run_s = plan.time_s[-1]
    repeated = repeat_closed_path(plan, 2.5 * one_run_s)
    steps = plan.n_samples - 1
    # Three whole runs (the fewest that last 2.5 runs), each sample once: no stop at a seam.
    assert repeated.n_samples == 3 * steps + 1
    np.testing.assert_allclose(repeated.time_s, np.arange(3 * steps + 1) * T, atol=1e-9)
    for run in range(3):
        np.testing.assert_allclose(  # a seam's sample is the end of a run: its start to 1e-9
            repeated.pose[run * steps : (run + 1) * steps + 1], plan.pose, atol=1e-9, rtol=0
        )
    increments = np.abs(np.diff(repeated.pose, axis=0)).max(axis=0)
    assert np.all(increments <= np.abs(np.diff(plan.pose, axis=0)).max(axis=0) + 1e-12)
    assert repeat_closed_path(plan, one_run_s) is plan
    # The CSV the soak writes reads back as the same path.
    back = trajectory_from_csv(write_trajectory_csv(repeated, tmp_path / "loop.csv"))
    np.testing.assert_allclose(back.pose, repeated.pose, atol=1e-9)
    np.testing.assert_allclose(back.rate, repeated.rate, atol=1e-5)


def test_an_open_path_is_refused_naming_the_axis_gap_and_limit():
    from hybrid_mt_control.trajectories import TrajectoryError

    circle = bench_circle(10.0)  # one whole lap: closed
    assert repeat_closed_path(circle, 60.0).n_samples == 6 * (circle.n_samples - 1) + 1
    with pytest.raises(
        TrajectoryError,
        match=r"'bench_circle' does not end where it starts: beta ends -0\.0388\d* rad from its "
        r"start, limit 1e-06 rad, so it cannot be repeated",
    ):
        repeat_closed_path(bench_circle(7.31), 60.0)  # 7.31 s of a 10 s lap
    with pytest.raises(TrajectoryError, match="duration_s must be finite"):
        repeat_closed_path(circle, math.nan)
