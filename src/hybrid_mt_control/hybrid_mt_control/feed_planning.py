"""Feed planning of a part program: its moves become a reference trajectory sampled at the control
period, within the programmed feed and the velocity, acceleration and jerk limits of all eight
drives (six legs through the inverse kinematics, base x and y), ROS-free.

Corner policy: exact stop. Every block starts and ends at rest with zero acceleration (G61, the
only path mode the parser accepts), so a corner is passed exactly and the contour error at it is
the controller's alone. Each block is a path u in [0, 1] (``Move.point``); ruckig (a maintained
jerk-limited motion library) times u within constant limits on du/dt, d2u/dt2, d3u/dt3 that are
derived, for that block, from the drives' limits and the largest derivatives of the eight axis
positions along the block (chain rule, curvature terms included). The sampled result is then
checked on all eight axes at every sample by finite differences (``limit_violations``); a block
that breaks a limit is planned again with tighter limits. Details and measured figures:
docs/part-programs.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid_mt_control.kinematics import (
    LEG_NAMES,
    PlatformGeometry,
    condition_number,
    inverse_kinematics,
)
from hybrid_mt_control.part_program import Move, Program, ProgramError, load_program
from hybrid_mt_control.trajectories import Trajectory

__all__ = [
    "AXIS_NAMES",
    "AxisLimits",
    "PlannedProgram",
    "axis_positions",
    "corner_points",
    "distance_to_program",
    "limit_violations",
    "plan_program",
    "plan_program_file",
    "programmed_path",
]

AXIS_NAMES = (*LEG_NAMES, "base_x", "base_y")
#: Fine samples per mm of x-y-z path and per rad of tilt, for a block's axis derivatives.
_SAMPLES_PER_MM = 4.0
_SAMPLES_PER_RAD = 400.0
#: Fine grid sizes: a move takes the smallest that gives it the density above, so moves of one
#: size are differentiated together.
_GRID_SIZES = (24, 64, 256, 1024, 2048)
#: The derivative bounds of a block are its fine samples' largest values times this: the grid
#: can miss a peak between samples.
_DERIVATIVE_MARGIN = 1.05
#: Shares of the acceleration and jerk limits left to the path's curvature terms.
_ACCEL_SHARE_CURVATURE = 0.5
_JERK_SHARE_CURVATURE = 0.3
_JERK_SHARE_CROSS = 0.35
#: Tightening of a block's limits each time its samples break one, and how often.
_REPLAN_FACTOR = 0.7
_REPLANS = 6
#: Finite differences may exceed a limit by this relative amount (rounding).
_CHECK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class AxisLimits:
    """Velocity (mm/s), acceleration (mm/s^2) and jerk (mm/s^3) limits of the eight drives."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def from_machine(cls, machine) -> AxisLimits:
        """From a MachineConfig's hybrid_mt_part_program section (machine.yaml)."""
        leg = (
            machine.leg_max_velocity_mm_s,
            machine.leg_max_acceleration_mm_s2,
            machine.leg_max_jerk_mm_s3,
        )
        base = (
            machine.base_max_velocity_mm_s,
            machine.base_max_acceleration_mm_s2,
            machine.base_max_jerk_mm_s3,
        )
        v, a, j = (np.array([leg[k]] * 6 + [base[k]] * 2, dtype=float) for k in range(3))
        return cls(v, a, j)


@dataclass(frozen=True)
class PlannedProgram:
    """A planned part program: the trajectory and, per sample, the source line and the feed."""

    program: Program
    trajectory: Trajectory
    line: np.ndarray  # [N] source line of the block each sample belongs to
    feed_mm_s: np.ndarray  # [N] the block's feed, mm/s: programmed, rapid for G0, inf for dwells
    durations_s: np.ndarray  # [moves] planned time of each move


def axis_positions(pose: np.ndarray, geometry: PlatformGeometry) -> np.ndarray:
    """[N, 8] positions of the drives (legs mm, base x y mm) for tool poses [N, 6], with the
    base carrying all x-y motion (mu = 1, the platform centred): the split the plan is made for
    and the one every limit holds for."""
    pose = np.asarray(pose, dtype=float)
    platform = pose.copy()
    platform[:, 0:2] = 0.0
    return np.hstack([inverse_kinematics(platform, geometry), pose[:, 0:2]])


def _fine_grid(move: Move) -> int:
    n = _SAMPLES_PER_MM * move.length_mm + _SAMPLES_PER_RAD * move.angle_rad
    return next((k for k in _GRID_SIZES if k >= n), _GRID_SIZES[-1])


def _poses(move: Move, u: np.ndarray) -> np.ndarray:
    five = move.point(u)
    return np.hstack([five, np.zeros((five.shape[0], 1))])


def _check_workspace(
    moves,
    owner: np.ndarray,
    pose: np.ndarray,
    q: np.ndarray,
    geometry: PlatformGeometry,
    travel_mm: float,
    source: str,
) -> None:
    """Refuse the first block (its line) with a fine sample (``owner``: its move) outside the
    stroke, the base travel or the well-conditioned workspace."""
    legs, base = q[:, :6], q[:, 6:]
    high, low = legs > geometry.stroke_max_mm, legs < geometry.stroke_min_mm
    far = np.abs(base) > travel_mm
    cond = condition_number(pose, geometry)
    singular = ~(cond <= geometry.max_condition_number)
    bad = high.any(axis=1) | low.any(axis=1) | far.any(axis=1) | singular
    if not bad.any():
        return
    k = int(np.argmax(bad))
    where = f"at x {pose[k, 0]:.3f} y {pose[k, 1]:.3f} z {pose[k, 2]:.3f} mm"
    if far[k].any():
        i = int(np.argmax(far[k]))
        travel = f"beyond the travel +/-{travel_mm:g} mm"
        why = f"out of the workspace {where}: base_{'xy'[i]} {base[k, i]:.3f} mm {travel}"
    elif high[k].any() or low[k].any():
        i = int(np.argmax(high[k] | low[k]))
        side = (
            f"exceeds stroke max {geometry.stroke_max_mm:g} mm"
            if high[k, i]
            else f"is below stroke min {geometry.stroke_min_mm:g} mm"
        )
        why = f"out of the workspace {where}: {LEG_NAMES[i]} length {legs[k, i]:.3f} mm {side}"
    else:
        why = (
            f"near a singular pose {where}: Jacobian condition number {cond[k]:.4g} exceeds "
            f"{geometry.max_condition_number:g}"
        )
    raise ProgramError(source, moves[int(owner[k])].line, "", why)


def _path_limits(q: np.ndarray, spans: np.ndarray, feeds: np.ndarray, limits: AxisLimits):
    """Constant limits (v, a, j) [n] on du/dt, d2u/dt2, d3u/dt3 for n moves whose drive
    positions on a common fine grid are ``q`` [n, K, 8]: every drive inside ``limits`` and the
    speed along the span (x-y-z mm, or rad of a tilt-only move) within ``feeds`` (0: none).

    With q1, q2, q3 the first three derivatives of a drive's position in u, its velocity is
    q1 u', its acceleration q1 u'' + q2 u'^2 and its jerk q1 u(3) + 3 q2 u' u'' + q3 u'^3; the
    bounds take the largest |q1|, |q2|, |q3| over each move and share each limit between the
    terms. Moves that move no drive get inf."""
    u = np.linspace(0.0, 1.0, q.shape[1])
    d1 = np.gradient(q, u, axis=1, edge_order=2)
    d2 = np.gradient(d1, u, axis=1, edge_order=2)
    d3 = np.gradient(d2, u, axis=1, edge_order=2)
    q1, q2, q3 = (np.abs(d).max(axis=1) * _DERIVATIVE_MARGIN for d in (d1, d2, d3))
    v_lim, a_lim, j_lim = limits.velocity, limits.acceleration, limits.jerk
    tiny = 1e-12
    moving, curving, twisting = q1 > tiny, q2 > tiny, q3 > tiny

    def least(mask, values):
        return np.where(mask, values, np.inf).min(axis=1)

    with np.errstate(divide="ignore", invalid="ignore"):
        feed_bound = np.where((feeds > 0.0) & (spans > 0.0), feeds / spans, np.inf)
        v = np.minimum.reduce(
            [
                least(moving, v_lim / q1),
                least(curving, np.sqrt(_ACCEL_SHARE_CURVATURE * a_lim / q2)),
                least(twisting, np.cbrt(_JERK_SHARE_CURVATURE * j_lim / q3)),
                feed_bound,
            ]
        )
        vv = v[:, None]
        a = np.minimum(
            least(moving, (a_lim - q2 * vv**2) / q1),
            least(curving, _JERK_SHARE_CROSS * j_lim / (3.0 * q2 * vv)),
        )
        j = least(moving, (j_lim - 3.0 * q2 * vv * a[:, None] - q3 * vv**3) / q1)
    still = ~moving.any(axis=1)
    return np.where(still, np.inf, v), np.where(still, np.inf, a), np.where(still, np.inf, j)


def _profile(v: float, a: float, j: float):
    """ruckig's jerk-limited, time-optimal u: 0 -> 1 from rest to rest."""
    from ruckig import InputParameter, Result, Ruckig
    from ruckig import Trajectory as RuckigTrajectory

    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    profile = RuckigTrajectory(1)
    result = otg.calculate(inp, profile)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig could not time the block ({result})")
    return profile


def _sample(profiles, durations: np.ndarray, period_s: float):
    """(segment index [N], u [N]) at t = nT over the moves placed end to end."""
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    total = float(starts[-1])
    n = int(math.ceil(total / period_s - 1e-9)) + 1
    t = np.minimum(np.arange(n) * period_s, total)
    segment = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(durations) - 1)
    u = np.empty(n)
    for k in range(n):
        i = segment[k]
        profile = profiles[i]
        if profile is None:  # a dwell
            u[k] = 0.0
            continue
        local = min(max(t[k] - starts[i], 0.0), durations[i])
        u[k] = profile.at_time(local)[0][0]
    return segment, np.clip(u, 0.0, 1.0)


def _sampled_poses(moves, segment: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Poses [N, 6] of the samples (``segment`` is non-decreasing: one run per move)."""
    pose = np.zeros((u.shape[0], 6))
    edges = np.searchsorted(segment, np.arange(len(moves) + 1))
    for i in range(len(moves)):
        lo, hi = edges[i], edges[i + 1]
        if hi > lo:
            pose[lo:hi] = _poses(moves[i], u[lo:hi])
    return pose


def limit_violations(
    pose: np.ndarray,
    period_s: float,
    geometry: PlatformGeometry,
    limits: AxisLimits,
    feed_mm_s: np.ndarray | None = None,
) -> list[tuple[int, str, str, float, float]]:
    """Every (sample, axis, quantity, value, limit) where the sampled poses break a drive's
    velocity, acceleration or jerk (first, second and third differences at ``period_s``), or the
    x-y-z speed the feed of the sample's block (``feed_mm_s`` [N], inf where none)."""
    q = axis_positions(pose, geometry)
    found = []
    for order, (name, limit) in enumerate(
        (
            ("velocity", limits.velocity),
            ("acceleration", limits.acceleration),
            ("jerk", limits.jerk),
        ),
        start=1,
    ):
        if q.shape[0] <= order:
            break
        d = np.abs(np.diff(q, n=order, axis=0)) / period_s**order
        bad = d > limit * (1.0 + _CHECK_TOLERANCE) + 1e-9
        for k, i in zip(*np.nonzero(bad)):
            found.append((int(k), AXIS_NAMES[i], name, float(d[k, i]), float(limit[i])))
    if feed_mm_s is not None and pose.shape[0] > 1:
        speed = np.linalg.norm(np.diff(pose[:, :3], axis=0), axis=1) / period_s
        # A difference spans two samples: the looser of their two feeds applies.
        feed = np.maximum(feed_mm_s[:-1], feed_mm_s[1:])
        for k in np.nonzero(speed > feed * (1.0 + _CHECK_TOLERANCE) + 1e-9)[0]:
            found.append((int(k), "xyz", "feed", float(speed[k]), float(feed[k])))
    return found


def plan_program(
    program: Program,
    period_s: float,
    limits: AxisLimits,
    geometry: PlatformGeometry | None = None,
    base_travel_mm: float = 100.0,
    name: str | None = None,
    rapid_feed_mm_s: float = math.inf,
) -> PlannedProgram:
    """The program's reference trajectory at ``period_s`` (see the module docstring). Raises
    ProgramError naming the block's line for a block outside the workspace, or one that cannot
    be planned within the limits."""
    geometry = geometry or PlatformGeometry()
    moves = program.moves
    if not moves:
        raise ProgramError(program.source, 0, "", "no motion")
    sizes = np.array([_fine_grid(m) for m in moves])
    fine = np.vstack([_poses(m, np.linspace(0.0, 1.0, k)) for m, k in zip(moves, sizes)])
    owner = np.repeat(np.arange(len(moves)), sizes)
    q_fine = axis_positions(fine, geometry)
    _check_workspace(moves, owner, fine, q_fine, geometry, base_travel_mm, program.source)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    feeds = np.array(
        [
            m.feed_mm_s
            if m.kind in ("line", "arc")
            else rapid_feed_mm_s
            if m.kind == "rapid" and m.length_mm > 1e-9
            else 0.0
            for m in moves
        ]
    )
    spans = np.array([m.length_mm if m.length_mm > 1e-9 else m.angle_rad for m in moves])
    path_limits = np.full((len(moves), 3), np.inf)
    for k in np.unique(sizes):
        of_size = np.nonzero(sizes == k)[0]
        rows = (starts[of_size][:, None] + np.arange(k)).ravel()
        v, a, j = _path_limits(
            q_fine[rows].reshape(len(of_size), k, 8), spans[of_size], feeds[of_size], limits
        )
        path_limits[of_size] = np.column_stack([v, a, j])
    path_limits[[m.kind == "dwell" for m in moves]] = np.inf
    scale = np.ones(len(moves))
    feed = np.where(feeds > 0.0, feeds, math.inf)  # the check's feed of each move
    for _ in range(_REPLANS + 1):
        profiles: list = []
        durations = np.zeros(len(moves))
        for i, move in enumerate(moves):
            if not math.isfinite(path_limits[i][0]):
                profiles.append(None)
                durations[i] = move.dwell_s
                continue
            v, a, j = (x * scale[i] for x in path_limits[i])
            profile = _profile(v, a, j)
            profiles.append(profile)
            durations[i] = profile.duration
        segment, u = _sample(profiles, durations, period_s)
        pose = _sampled_poses(moves, segment, u)
        violations = limit_violations(pose, period_s, geometry, limits, feed[segment])
        if not violations:
            break
        # A difference of order up to 3 at sample k spans samples k..k+3.
        late = len(segment) - 1
        for i in {int(segment[min(k + d, late)]) for k, *_ in violations for d in range(4)}:
            scale[i] *= _REPLAN_FACTOR
    else:
        k, axis, quantity, value, limit = violations[0]
        raise ProgramError(
            program.source,
            moves[segment[k]].line,
            "",
            f"cannot be planned within the limits: {axis} {quantity} {value:.4g} > {limit:.4g}",
        )
    rate = np.gradient(pose, period_s, axis=0, edge_order=2)
    accel = np.gradient(rate, period_s, axis=0, edge_order=2)
    trajectory = Trajectory(
        name=name or program.source,
        period_s=period_s,
        time_s=np.arange(pose.shape[0]) * period_s,
        pose=pose,
        rate=rate,
        accel=accel,
        description=f"part program {program.source}, {len(moves)} moves, exact stop",
        active_axes=tuple(
            a
            for a, s in zip(("x", "y", "z", "alpha", "beta", "gamma"), np.ptp(pose, axis=0))
            if s > 1e-9
        ),
    )
    lines = np.array([moves[i].line for i in segment])
    return PlannedProgram(program, trajectory, lines, feed[segment], durations)


def plan_within_machine(
    program: Program, period_s: float, machine=None, name: str | None = None
) -> PlannedProgram:
    """``plan_program`` within ``machine``'s limits, workspace and rapid feed (a MachineConfig;
    default machine.yaml)."""
    from hybrid_mt_control.machine import load_machine

    machine = machine or load_machine()
    return plan_program(
        program,
        period_s,
        AxisLimits.from_machine(machine),
        machine.geometry,
        machine.base_travel_mm,
        name=name,
        rapid_feed_mm_s=machine.rapid_feed_mm_min / 60.0,
    )


def plan_program_file(path, period_s: float, machine=None) -> PlannedProgram:
    """:func:`plan_within_machine` of the program file at ``path``, placed at ``machine``'s
    datum."""
    from hybrid_mt_control.machine import load_machine

    machine = machine or load_machine()
    program = load_program(path, machine.program_datum_mm)
    return plan_within_machine(program, period_s, machine, name=Path(path).stem)


def programmed_path(program: Program, spacing_mm: float = 0.005) -> np.ndarray:
    """Points [M, 3] (x, y, z mm) along the program's geometry, at most ``spacing_mm`` apart,
    every block end included (the corners of an exact-stop path)."""
    pieces = []
    for move in program.moves:
        if move.kind == "dwell":
            continue
        n = max(2, int(math.ceil(move.length_mm / spacing_mm)) + 1)
        pieces.append(move.point(np.linspace(0.0, 1.0, n))[:, :3])
    return np.vstack(pieces) if pieces else np.zeros((0, 3))


def distance_to_program(points: np.ndarray, program: Program, spacing_mm: float = 0.005):
    """The true contour error: each point's [N, 3] nearest distance (mm) to the programmed
    geometry (not to the sampled reference), through a k-d tree of ``programmed_path``. It
    overstates the exact distance by at most ``spacing_mm`` / 2."""
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(programmed_path(program, spacing_mm)).query(np.asarray(points)[:, :3])
    return distance


def corner_points(program: Program, min_turn_deg: float = 10.0) -> np.ndarray:
    """Points [C, 3] where the programmed x-y-z path turns by more than ``min_turn_deg``
    between one block's end tangent and the next one's start tangent (a corner the exact stop
    passes at rest)."""
    moves = [m for m in program.moves if m.kind != "dwell" and m.length_mm > 1e-9]
    corners = []
    eps = 1e-6
    for before, after in zip(moves, moves[1:]):
        t_out = before.point(np.array([1.0]))[0, :3] - before.point(np.array([1.0 - eps]))[0, :3]
        t_in = after.point(np.array([eps]))[0, :3] - after.point(np.array([0.0]))[0, :3]
        norms = np.linalg.norm(t_out) * np.linalg.norm(t_in)
        if norms <= 0.0:
            continue
        cos = float(np.clip(np.dot(t_out, t_in) / norms, -1.0, 1.0))
        if math.degrees(math.acos(cos)) > min_turn_deg:
            corners.append(after.start[:3])
    return np.array(corners).reshape(-1, 3)
