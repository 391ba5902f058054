"""Reference trajectories of the tool (Chin & Chen 2007, Sec. 4.4), ROS-free.

A trajectory is sampled at the control period T (Eq. 18-19: P_f(n) = P_f(n-1) + T V). Each
sample carries the tool pose (x, y, z mm; alpha, beta, gamma rad), its rate (mm/s, rad/s) and
its second derivative (mm/s^2, rad/s^2); from those follow, separately for the position part and
the orientation part, the unit tangent, the principal normal and the curvature used by the
contour-error estimate (``hybrid_mt_control.contour``).

The z datum
-----------
Trajectories two and three are printed with z = 130 and z = t + 130 mm. No centroid height
near 130 mm is reachable with 258..308 mm legs (the level, centred platform needs z of about
238..291 mm with the default joint layout, see docs/kinematics.md). The paper's z is therefore
read as relative to a datum: z_tool = z_printed + ``Z_DATUM_MM[name]``.

* two, three: +127.5 mm, which centres trajectory three's legs in the stroke (measured with the
  base taking all x-y motion: 266.1..303.1 mm for three, 262.7..290.2 mm for two).
* one: printed z = 3t + 260 mm is reachable, but its legs end at 307.0 mm, 1 mm from the stroke
  end: the smallest overshoot or a share of the x-y motion on the platform would hit it. The
  datum -10 mm gives 269.5..297.6 mm (and within 266.1..301.0 mm with the platform held
  10 mm off centre in x or in y, ``check_feasibility(platform_xy_mm=...)``).

Every sample keeps all legs inside the stroke (``check_feasibility``, tested).

Sources of custom trajectories: ``parametric_trajectory`` (a function of t, derivatives by
central differences) and ``trajectory_from_csv`` (columns t_s, x_mm, y_mm, z_mm, alpha_rad,
beta_rad, gamma_rad at the control period). What a user names is loaded by
``trajectory_loading``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hybrid_mt_control.kinematics import (
    LEG_NAMES,
    PlatformGeometry,
    condition_number,
    inverse_kinematics,
)

__all__ = [
    "AXIS_NAMES",
    "CSV_COLUMNS",
    "PAPER_TRAJECTORIES",
    "Z_DATUM_MM",
    "Trajectory",
    "TrajectoryError",
    "UnknownTrajectoryError",
    "check_feasibility",
    "frenet_frame",
    "paper_trajectory",
    "parametric_trajectory",
    "start_pose_refusal",
    "trajectory_from_csv",
    "write_trajectory_csv",
]

AXIS_NAMES = ("x", "y", "z", "alpha", "beta", "gamma")
CSV_COLUMNS = ("t_s", "x_mm", "y_mm", "z_mm", "alpha_rad", "beta_rad", "gamma_rad")
PAPER_TRAJECTORIES = ("one", "two", "three")
#: Offset added to the printed z of each paper trajectory (see module docstring), mm.
Z_DATUM_MM = {"one": -10.0, "two": 127.5, "three": 127.5}
#: Below this speed (mm/s or rad/s) a path part counts as standing still: no tangent.
_STILL_RATE = 1e-12
#: A path part also counts as standing still where |v| < _REST_FRACTION |a| T: at such a sample
#: (a start from rest, a turnaround) v is mostly derivative error, and the frame could turn by
#: more than 1 / _REST_FRACTION rad within one period T.
_REST_FRACTION = 0.1


class TrajectoryError(ValueError):
    """A trajectory that cannot be run: malformed, or a sample outside the machine's limits."""


class UnknownTrajectoryError(TrajectoryError):
    """A trajectory spec that is neither a paper trajectory nor an existing file."""


@dataclass(frozen=True)
class Trajectory:
    """A sampled tool trajectory; arrays have a leading sample axis of length N.

    pose [N, 6]: x, y, z mm; alpha, beta, gamma rad (tool = platform + base x, y, Eq. 13).
    rate [N, 6]: mm/s and rad/s.  accel [N, 6]: mm/s^2 and rad/s^2.
    period_s: the control period T between samples.
    """

    name: str
    period_s: float
    time_s: np.ndarray
    pose: np.ndarray
    rate: np.ndarray
    accel: np.ndarray
    description: str = ""
    active_axes: tuple[str, ...] = field(default=AXIS_NAMES)

    def __post_init__(self) -> None:
        # Private float copies: freezing them must not lock the caller's arrays, and the caller
        # must not be able to change a frozen trajectory through an array it still holds.
        for name in ("time_s", "pose", "rate", "accel"):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=float))
        if self.time_s.ndim != 1:
            raise TrajectoryError(f"time_s must have shape [N], got {self.time_s.shape}")
        n = self.time_s.shape[0]
        if not np.isfinite(self.time_s).all():
            k = int(np.argwhere(~np.isfinite(self.time_s))[0, 0])
            raise TrajectoryError(f"time_s of sample {k} is not finite")
        for name in ("pose", "rate", "accel"):
            arr = getattr(self, name)
            if arr.shape != (n, 6):
                raise TrajectoryError(f"{name} must have shape [{n}, 6], got {arr.shape}")
            if not np.isfinite(arr).all():
                k = int(np.argwhere(~np.isfinite(arr))[0, 0])
                raise TrajectoryError(f"{name} of sample {k} is not finite")
        if n < 2:
            raise TrajectoryError(f"a trajectory needs at least 2 samples, got {n}")
        if not (np.isfinite(self.period_s) and self.period_s > 0.0):
            raise TrajectoryError(f"period_s must be finite and > 0, got {self.period_s}")
        for arr in (self.time_s, self.pose, self.rate, self.accel):
            arr.setflags(write=False)

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def increments(self) -> np.ndarray:
        """[N, 6] planned increment over the coming period, P_f(n+1) - P_f(n); zero at the end."""
        inc = np.zeros_like(self.pose)
        inc[:-1] = np.diff(self.pose, axis=0)
        return inc

    def position_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(unit tangent [N, 3], unit normal [N, 3], curvature [N] in 1/mm) of the x-y-z path."""
        return frenet_frame(self.rate[:, :3], self.accel[:, :3], period_s=self.period_s)

    def orientation_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(unit tangent, unit normal, curvature in 1/rad) of the alpha-beta-gamma path."""
        return frenet_frame(self.rate[:, 3:], self.accel[:, 3:], period_s=self.period_s)


def frenet_frame(
    rate, accel, period_s: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangent t = v/|v|, normal n (unit part of a orthogonal to v), curvature |v x a| / |v|^3.

    ``rate`` and ``accel`` are [..., 3] (one path part: position or orientation); returns
    (tangent [..., 3], normal [..., 3], curvature [...]).

    Where the path stands still the tangent, normal and curvature are zero: every error is then
    a contour error (``contour.contour_error_estimate``). Standing still means |v| ~ 0 and, when
    the sampling ``period_s`` T is given, also |v| < 0.1 |a| T: at a start from rest the rate of
    a parametric or CSV trajectory is derivative error (~1e-8 mm/s), not zero, and
    |v x a| / |v|^3 would turn it into a curvature of ~1e8 1/mm or more.
    """
    rate = np.asarray(rate, dtype=float)
    accel = np.asarray(accel, dtype=float)
    speed = np.linalg.norm(rate, axis=-1)
    moving = speed > _STILL_RATE
    if period_s is not None:
        moving &= speed >= _REST_FRACTION * np.linalg.norm(accel, axis=-1) * float(period_s)
    safe = np.where(moving, speed, 1.0)
    tangent = np.where(moving[..., None], rate / safe[..., None], 0.0)
    a_normal = accel - np.sum(accel * tangent, axis=-1, keepdims=True) * tangent
    a_norm = np.linalg.norm(a_normal, axis=-1)
    bends = moving & (a_norm > 1e-12 * np.maximum(1.0, np.linalg.norm(accel, axis=-1)))
    normal = np.where(bends[..., None], a_normal / np.where(bends, a_norm, 1.0)[..., None], 0.0)
    curvature = np.where(bends, a_norm / safe**2, 0.0)
    return tangent, normal, curvature


def _time_axis(duration_s: float, period_s: float) -> np.ndarray:
    n = int(round(duration_s / period_s))
    if abs(n * period_s - duration_s) > 1e-9 * max(1.0, duration_s):
        raise TrajectoryError(
            f"duration_s {duration_s} is not a whole number of periods {period_s}"
        )
    return np.arange(n + 1) * period_s


def paper_trajectory(
    name: str,
    period_s: float = 0.02,
    duration_s: float = 10.0,
    z_datum_mm: float | None = None,
) -> Trajectory:
    """One of the paper's trajectories (Sec. 4.4), sampled at ``period_s`` for t in [0, duration].

    one:   x = t cos t, y = t sin t, z = 3t + 260 mm, no rotation.
    two:   x = y = 0, z = 130 + datum mm, alpha = 7 cos t deg, beta = 7 sin t deg.
    three: x = t cos t, y = t sin t, z = t + 130 + datum mm, alpha = t cos t deg,
           beta = t sin t deg.
    z is the printed z plus ``z_datum_mm`` (default ``Z_DATUM_MM[name]``). Position and angle
    derivatives are exact (analytic).
    """
    if name not in PAPER_TRAJECTORIES:
        raise TrajectoryError(
            f"unknown paper trajectory {name!r}; expected one of {PAPER_TRAJECTORIES}"
        )
    z_datum_mm = Z_DATUM_MM[name] if z_datum_mm is None else float(z_datum_mm)
    t = _time_axis(duration_s, period_s)
    c, s = np.cos(t), np.sin(t)
    zero = np.zeros_like(t)
    deg = np.pi / 180.0
    # Spiral r = t: position, rate and acceleration of (t cos t, t sin t).
    spiral = (t * c, t * s)
    spiral_rate = (c - t * s, s + t * c)
    spiral_accel = (-2 * s - t * c, 2 * c - t * s)
    if name == "one":
        pose = [*spiral, 3 * t + 260.0 + z_datum_mm, zero, zero, zero]
        rate = [*spiral_rate, zero + 3.0, zero, zero, zero]
        accel = [*spiral_accel, zero, zero, zero, zero]
        description = f"x = t cos t, y = t sin t, z = 3t + 260 + ({z_datum_mm:g}) mm; no rotation"
        active: tuple[str, ...] = ("x", "y", "z")
    elif name == "two":
        pose = [zero, zero, zero + 130.0 + z_datum_mm, 7 * deg * c, 7 * deg * s, zero]
        rate = [zero, zero, zero, -7 * deg * s, 7 * deg * c, zero]
        accel = [zero, zero, zero, -7 * deg * c, -7 * deg * s, zero]
        description = (
            f"x = y = 0, z = 130 + {z_datum_mm:g} mm; alpha = 7 cos t, beta = 7 sin t deg"
        )
        active = ("alpha", "beta")
    else:  # three
        pose = [*spiral, t + 130.0 + z_datum_mm, deg * spiral[0], deg * spiral[1], zero]
        rate = [*spiral_rate, zero + 1.0, deg * spiral_rate[0], deg * spiral_rate[1], zero]
        accel = [*spiral_accel, zero, deg * spiral_accel[0], deg * spiral_accel[1], zero]
        description = (
            f"x = t cos t, y = t sin t, z = t + 130 + {z_datum_mm:g} mm; "
            "alpha = t cos t, beta = t sin t deg"
        )
        active = ("x", "y", "z", "alpha", "beta")
    return Trajectory(
        name=name,
        period_s=period_s,
        time_s=t,
        pose=np.stack(pose, axis=-1),
        rate=np.stack(rate, axis=-1),
        accel=np.stack(accel, axis=-1),
        description=description,
        active_axes=active,
    )


def parametric_trajectory(
    name: str,
    pose_of_time: Callable[[np.ndarray], np.ndarray],
    duration_s: float,
    period_s: float = 0.02,
    step_s: float = 1e-4,
) -> Trajectory:
    """A trajectory from a function t [N] -> pose [N, 6] (mm, rad), vectorised over t.

    Rates and accelerations come from central differences of the function with step ``step_s``,
    not from the samples. The function is also evaluated at t - step_s and t + step_s, i.e.
    slightly outside [0, duration]. Errors: rate ~ step^2 |f'''| / 6 (+ round-off eps |f| / step);
    acceleration ~ step^2 |f''''| / 12 plus round-off ~ 4 eps |f| / step^2, which dominates with
    the default step (about 1e-5 mm/s^2 at |z| ~ 260 mm).
    """
    t = _time_axis(duration_s, period_s)
    pose = np.asarray(pose_of_time(t), dtype=float)
    if pose.shape != (t.size, 6):
        raise TrajectoryError(f"pose_of_time must return shape [{t.size}, 6], got {pose.shape}")
    ahead = np.asarray(pose_of_time(t + step_s), dtype=float)
    behind = np.asarray(pose_of_time(t - step_s), dtype=float)
    rate = (ahead - behind) / (2 * step_s)
    accel = (ahead - 2 * pose + behind) / step_s**2
    return Trajectory(
        name=name,
        period_s=period_s,
        time_s=t,
        pose=pose,
        rate=rate,
        accel=accel,
        description="parametric",
        active_axes=_moving_axes(pose),
    )


def trajectory_from_csv(path: str | Path, name: str | None = None) -> Trajectory:
    """A trajectory from a CSV of samples with header
    ``t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad``.

    Samples must be uniformly spaced in time (the period is their spacing). Rates and
    accelerations are second-order finite differences of the samples (numpy.gradient).
    """
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        if tuple(header) != CSV_COLUMNS:
            raise TrajectoryError(
                f"{path}: header must be {','.join(CSV_COLUMNS)}, got {','.join(header)}"
            )
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(CSV_COLUMNS):
                raise TrajectoryError(
                    f"{path}:{line_no}: expected {len(CSV_COLUMNS)} values, got {len(row)}"
                )
            try:
                rows.append([float(v) for v in row])
            except ValueError as exc:
                raise TrajectoryError(f"{path}:{line_no}: {exc}") from None
    data = np.array(rows, dtype=float).reshape(-1, 7)
    if data.shape[0] < 3:
        raise TrajectoryError(f"{path}: need at least 3 samples, got {data.shape[0]}")
    t, pose = data[:, 0], data[:, 1:]
    dt = np.diff(t)
    period = float(np.mean(dt))
    if not (period > 0 and np.allclose(dt, period, rtol=1e-6, atol=1e-9)):
        raise TrajectoryError(
            f"{path}: samples must be uniformly spaced in t_s (spacing {dt.min()}..{dt.max()} s)"
        )
    rate = np.gradient(pose, period, axis=0, edge_order=2)
    accel = np.gradient(rate, period, axis=0, edge_order=2)
    return Trajectory(
        name=name or path.stem,
        period_s=period,
        time_s=t - t[0],
        pose=pose,
        rate=rate,
        accel=accel,
        description=f"samples of {path.name}",
        active_axes=_moving_axes(pose),
    )


def write_trajectory_csv(trajectory: Trajectory, path: str | Path) -> Path:
    """``trajectory``'s samples as a CSV that :func:`trajectory_from_csv` reads back (9 decimals:
    1e-9 mm, far below the scales' 1 um); the folder is made if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = np.column_stack([trajectory.time_s, trajectory.pose])
    np.savetxt(path, rows, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.9f")
    return path


def _moving_axes(pose: np.ndarray) -> tuple[str, ...]:
    span = np.ptp(pose, axis=0)
    return tuple(a for a, s in zip(AXIS_NAMES, span) if s > 1e-9)


def check_feasibility(
    trajectory: Trajectory,
    geometry: PlatformGeometry | None = None,
    base_travel_mm: float = 100.0,
    platform_xy_mm: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Check every sample with the XY base taking all x-y motion (mu = 1, the paper's default).

    The platform then sits at x, y = ``platform_xy_mm`` and follows z and the angles; the base
    follows x, y minus that offset. Returns the leg lengths [N, 6] (mm). Raises
    ``TrajectoryError`` naming the first bad sample, its time, the axis and the limit: a leg
    outside the stroke, a base axis beyond +/- ``base_travel_mm``, or a Jacobian condition number
    above ``geometry.max_condition_number``.
    """
    geometry = geometry or PlatformGeometry()
    platform = trajectory.pose.copy()
    platform[:, 0:2] = platform_xy_mm
    base_xy = trajectory.pose[:, 0:2] - np.asarray(platform_xy_mm)
    legs = inverse_kinematics(platform, geometry)
    cond = condition_number(platform, geometry)
    low = legs < geometry.stroke_min_mm
    high = legs > geometry.stroke_max_mm
    travel = np.abs(base_xy) > base_travel_mm
    singular = ~(cond <= geometry.max_condition_number)
    bad = low.any(axis=1) | high.any(axis=1) | travel.any(axis=1) | singular
    if not bad.any():
        return legs
    k = int(np.argmax(bad))
    where = f"trajectory {trajectory.name!r} sample {k} (t = {trajectory.time_s[k]:.3f} s)"
    if high[k].any() or low[k].any():
        leg = int(np.argmax(high[k] | low[k]))
        if high[k, leg]:
            limit = f"exceeds stroke max {geometry.stroke_max_mm:.1f} mm"
        else:
            limit = f"is below stroke min {geometry.stroke_min_mm:.1f} mm"
        raise TrajectoryError(f"{where}: {LEG_NAMES[leg]} length {legs[k, leg]:.3f} mm {limit}")
    if travel[k].any():
        axis = int(np.argmax(travel[k]))
        raise TrajectoryError(
            f"{where}: base_{'xy'[axis]} position {base_xy[k, axis]:.3f} mm "
            f"exceeds travel limit +/-{base_travel_mm:.1f} mm"
        )
    raise TrajectoryError(
        f"{where}: platform pose is (near) singular, Jacobian condition number "
        f"{cond[k]:.4g} exceeds limit {geometry.max_condition_number:.4g}"
    )


def start_pose_refusal(platform_pose, geometry: PlatformGeometry | None = None) -> str:
    """'' if the platform can stand at ``platform_pose`` (x, y, z mm, alpha, beta, gamma rad):
    six finite values, every leg inside the stroke, the Jacobian's condition number within the
    geometry's limit; else one sentence naming the leg or the limit. Never raises."""
    geometry = geometry or PlatformGeometry()
    try:
        pose = np.asarray(platform_pose, dtype=float).reshape(1, 6)
    except (TypeError, ValueError):
        return f"pose {platform_pose!r} is not 6 numbers"
    if not np.isfinite(pose).all():
        return f"pose {pose[0].tolist()} is not finite"
    legs = inverse_kinematics(pose, geometry)[0]
    for name, length in zip(LEG_NAMES, legs):
        if not geometry.stroke_min_mm <= length <= geometry.stroke_max_mm:
            return (
                f"{name} length {length:.3f} mm is outside the stroke "
                f"[{geometry.stroke_min_mm:g}, {geometry.stroke_max_mm:g}] mm"
            )
    cond = float(condition_number(pose, geometry)[0])
    if not cond <= geometry.max_condition_number:
        return (
            f"the pose is (near) singular: Jacobian condition number {cond:.4g} exceeds "
            f"{geometry.max_condition_number:.4g}"
        )
    return ""
