"""Long test paths of the tool, ROS-free: the bench's circle, a multi-axis tour, and any closed
path repeated for as long as a soak runs.

Both start at the home datum (x = y = 0, z = 265 mm, level: the mid-stroke height of the
centred, level platform, machine.yaml ``hybrid_mt_part_program``) and keep every leg inside its
stroke with margin (tested with ``trajectories.check_feasibility``).

* :func:`bench_circle`: the bench's closed 10 s circle, repeated; ``bench_circle._circle_csv``
  writes its CSV from this function (one formula).
* :func:`multi_axis_tour`: every axis moving, tilted, with two exact stops and straight
  stretches along x, y and z (the still and straight-axis configurations of the stability
  certificate, met on a long path; docs/stability.md).
* :func:`repeat_closed_path`: a path that ends where it starts (a part program's plan, say)
  run back to back (the soak's ``--program``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hybrid_mt_control.trajectories import (
    AXIS_NAMES,
    Trajectory,
    TrajectoryError,
    parametric_trajectory,
)

__all__ = [
    "CLOSURE_TOLERANCE",
    "HOME_Z_MM",
    "TOUR_DURATION_S",
    "bench_circle",
    "multi_axis_tour",
    "repeat_closed_path",
    "tour_schedule",
]

#: z of the home datum, mm (machine.yaml hybrid_mt_part_program datum_z_mm).
HOME_Z_MM = 265.0
#: The tour's nominal length: its schedule (:func:`tour_schedule`) is given for it, s.
TOUR_DURATION_S = 150.0
_DEG = math.pi / 180.0

# The bench circle: one lap every 10 s.
_CIRCLE_PERIOD_S = 10.0
_CIRCLE_RADIUS_MM = 8.0
_CIRCLE_Z_WAVE_MM = 2.0
_CIRCLE_TILT_RAD = 2.0 * _DEG
#: A path repeats only if its last pose is its first within these, per axis: 1 um on x, y, z
#: (mm), 1 urad on the angles (rad). A larger gap would be a jump at every seam.
CLOSURE_TOLERANCE = (1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6)


def bench_circle(duration_s: float, period_s: float = 0.02) -> Trajectory:
    """The bench's circle repeated for ``duration_s`` (samples 0, T, ..., round(duration / T) T),
    with exact (analytic) rates and accelerations; w = 2 pi / 10 s:

        x = 8 (cos wt - 1), y = 8 sin wt, z = 265 + 2 sin wt mm,
        alpha = 2 sin wt deg, beta = 2 (cos wt - 1) deg, gamma = 0.

    It starts at the home datum, moving (x-y speed 5.03 mm/s from the first sample).
    """
    n = int(round(duration_s / period_s))
    if n < 1:
        raise ValueError(f"duration_s {duration_s} is shorter than one period {period_s}")
    t = np.arange(n + 1) * period_s
    w = 2.0 * math.pi / _CIRCLE_PERIOD_S
    c, s = np.cos(w * t), np.sin(w * t)
    zero = np.zeros_like(t)
    r, h, a = _CIRCLE_RADIUS_MM, _CIRCLE_Z_WAVE_MM, _CIRCLE_TILT_RAD
    # f = amplitude * (cos - 1) or amplitude * sin; rates and accelerations by hand.
    pose = np.column_stack([r * (c - 1), r * s, HOME_Z_MM + h * s, a * s, a * (c - 1), zero])
    rate = w * np.column_stack([-r * s, r * c, h * c, a * c, -a * s, zero])
    accel = -(w**2) * np.column_stack([r * c, r * s, h * s, a * s, a * c, zero])
    return Trajectory(
        name="bench_circle",
        period_s=period_s,
        time_s=t,
        pose=pose,
        rate=rate,
        accel=accel,
        description=(
            "bench circle: x = 8 (cos wt - 1), y = 8 sin wt, z = 265 + 2 sin wt mm, "
            "alpha = 2 sin wt, beta = 2 (cos wt - 1) deg, w = 2 pi / 10 s"
        ),
        active_axes=AXIS_NAMES[:5],
    )


# The tour's Lissajous figure L(tau): (amplitude, period s) per axis, sin(2 pi tau / period),
# about the home datum; periods pairwise incommensurate over the tour.
_TOUR_WAVES = (
    (12.0, 13.0),  # x mm
    (14.0, 17.0),  # y mm
    (3.0, 7.3),  # z mm
    (3.0 * _DEG, 11.0),  # alpha
    (3.0 * _DEG, 19.0),  # beta
    (5.0 * _DEG, 23.0),  # gamma
)
#: The tour at its nominal length (s): windows in which the figure runs (speed ramped up and
#: down over the first and last ``_RAMP_S`` s), and straight rest-to-rest moves (start, end,
#: axis, distance mm) while it is frozen. Between them the tool stands still: the start, two
#: exact stops (42-46 s and 97-101 s) and the pauses between the straight moves.
_FIGURE_WINDOWS = ((2.0, 42.0), (63.0, 97.0), (118.0, 150.0))
_RAMP_S = 2.0
_STRAIGHT_MOVES = (
    (46.0, 51.0, 0, 8.0),  # along x
    (52.0, 57.0, 1, -8.0),  # along y
    (58.0, 63.0, 2, 4.0),  # along z
    (101.0, 106.0, 0, -8.0),  # and back, one axis at a time
    (107.0, 112.0, 1, 8.0),
    (113.0, 118.0, 2, -4.0),
)


def tour_schedule(duration_s: float = TOUR_DURATION_S) -> dict[str, list[tuple[float, float]]]:
    """The tour's phases at ``duration_s`` (the nominal schedule scaled by duration / 150 s):
    ``figure`` (the Lissajous figure runs), ``stop`` (exact stops, standing still between two
    stretches of the figure), ``x``, ``y``, ``z`` (straight moves along that axis alone), each
    a list of (start, end) in s."""
    k = duration_s / TOUR_DURATION_S
    phases: dict[str, list[tuple[float, float]]] = {"figure": [], "stop": [], "x": [], "y": []}
    phases["z"] = []
    for a, b in _FIGURE_WINDOWS:
        phases["figure"].append((k * a, k * b))
    for (_a, end), (start, *_rest) in zip(_FIGURE_WINDOWS, _STRAIGHT_MOVES[::3]):
        phases["stop"].append((k * end, k * start))
    for a, b, axis, _d in _STRAIGHT_MOVES:
        phases["xyz"[axis]].append((k * a, k * b))
    return phases


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero first and second derivatives at both ends (the minimum-jerk profile)."""
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def _smoothstep_integral(x: np.ndarray) -> np.ndarray:
    """The integral of :func:`_smoothstep` from 0 to x (0.5 at x = 1)."""
    return x**4 * (2.5 + x * (-3.0 + x))


def _figure_time(t: np.ndarray, k: float) -> np.ndarray:
    """tau(t): the figure's own time, advancing at rate 1 inside its windows (scaled by k) with
    smooth ramps, frozen outside them."""
    tau = np.zeros_like(t)
    ramp = k * _RAMP_S
    for a, b in _FIGURE_WINDOWS:
        a, b = k * a, k * b
        up = np.clip((t - a) / ramp, 0.0, 1.0)
        down = np.clip((b - t) / ramp, 0.0, 1.0)
        tau += ramp * _smoothstep_integral(up)
        tau += np.clip(t - (a + ramp), 0.0, b - a - 2.0 * ramp)
        tau += ramp * (0.5 - _smoothstep_integral(down))
    return tau


def _tour_pose(t: np.ndarray, k: float) -> np.ndarray:
    tau = _figure_time(np.asarray(t, dtype=float), k)
    pose = np.column_stack(
        [amplitude * np.sin(2.0 * math.pi * tau / period) for amplitude, period in _TOUR_WAVES]
    )
    pose[:, 2] += HOME_Z_MM
    for a, b, axis, distance in _STRAIGHT_MOVES:
        pose[:, axis] += distance * _smoothstep(np.clip((t - k * a) / (k * (b - a)), 0.0, 1.0))
    return pose


def multi_axis_tour(duration_s: float = TOUR_DURATION_S, period_s: float = 0.02) -> Trajectory:
    """A tour with every axis moving (:func:`tour_schedule` gives its phases).

    The figure: a Lissajous figure about the home datum, x 12 mm (period 13 s), y 14 mm (17 s),
    z 3 mm (7.3 s), alpha 3 deg (11 s), beta 3 deg (19 s), gamma 5 deg (23 s), run at its own
    time tau, which ramps smoothly (minimum-jerk speed profile, 2 s) in and out of three
    windows (2-42, 63-97, 118-150 s at 150 s). Between them: an exact stop (4 s), then
    straight rest-to-rest moves along x (+8 mm), y (-8 mm) and z (+4 mm) one after the other
    (5 s each, still for 1 s between them), the second time back along x, y and z. It starts and
    ends at rest. Another ``duration_s`` scales the whole schedule (not the figure's speed).

    Legs 271.3..298.8 mm at 150 s (mu = 1: the base takes x-y): inside the 258..308 mm stroke by
    9 mm or more; at any length within 268.6..301.9 mm (every combination of z 262..272 mm and
    the tilts' extremes). Rates and accelerations by central differences
    (:func:`parametric_trajectory`); where the tool stands still or moves along one axis, the
    other rates are exactly zero.
    """
    if not duration_s > 0.0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    k = duration_s / TOUR_DURATION_S
    trajectory = parametric_trajectory(
        "multi_axis_tour", lambda t: _tour_pose(t, k), duration_s, period_s
    )
    return dataclasses.replace(
        trajectory,
        description=f"multi-axis tour over {duration_s:g} s: Lissajous x-y-z and tilts, two "
        "exact stops, straight moves along x, y, z",
    )


def repeat_closed_path(trajectory: Trajectory, duration_s: float) -> Trajectory:
    """``trajectory`` run back to back the fewest whole times that last at least ``duration_s``
    (so it ends as the path ends: at rest, for a part program), sampled at its period from t = 0.
    A ``duration_s`` within one run of the path gives the path itself.

    Only a closed path repeats: its last pose must be its first within ``CLOSURE_TOLERANCE``
    (1 um, 1 urad), else :class:`TrajectoryError` names the path, the axis, the gap and the
    limit. Each run after the first leaves out its first sample (the previous run's last): a
    repeated sample would stop the tool for one period at every seam; without it the pose and
    its increments go on across a seam as from the path's end into its start. Rates and
    accelerations are numpy.gradient of the repeated samples, as ``trajectory_from_csv``
    computes them from the CSV of it that the soak writes.
    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise TrajectoryError(f"duration_s must be finite and > 0, got {duration_s}")
    gap = trajectory.pose[-1] - trajectory.pose[0]
    excess = np.abs(gap) / np.array(CLOSURE_TOLERANCE)
    axis = int(np.argmax(excess))
    if excess[axis] > 1.0:
        unit = "mm" if axis < 3 else "rad"
        raise TrajectoryError(
            f"{trajectory.name!r} does not end where it starts: {AXIS_NAMES[axis]} ends "
            f"{gap[axis]:+.6g} {unit} from its start, limit {CLOSURE_TOLERANCE[axis]:g} {unit}, "
            "so it cannot be repeated"
        )
    steps = trajectory.n_samples - 1
    runs = math.ceil(duration_s / (steps * trajectory.period_s) - 1e-9)
    if runs <= 1:
        return trajectory
    pose = np.vstack([trajectory.pose, np.tile(trajectory.pose[1:], (runs - 1, 1))])
    rate = np.gradient(pose, trajectory.period_s, axis=0, edge_order=2)
    return dataclasses.replace(
        trajectory,
        time_s=np.arange(pose.shape[0]) * trajectory.period_s,
        pose=pose,
        rate=rate,
        accel=np.gradient(rate, trajectory.period_s, axis=0, edge_order=2),
        description=f"{trajectory.description}, repeated {runs}x",
    )
