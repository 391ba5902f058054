"""The CCPM control law (Chin & Chen 2007, Eq. 18-23 and Table 1) and the motion split
(Eq. 24-26), ROS-free. One implementation, called by the ccpm_controller and ik_splitter
nodes and by the batch closed-loop simulator of the offline tuner.

Per control period n (T = 0.02 s), for the six task coordinates q in (x, y, z, alpha, beta,
gamma), with P_f the reference and P_a the actual tool pose (forward kinematics of the leg
scales plus the base scales, Eq. 13):

    e(n)    = P_f(n) - P_a(n)                                      tracking (feeding) error
    E(n)    = E(n-1) + e(n)                                        accumulated feeding error (Eq.
    20-21)
    eps(n)  = contour-error estimate of P_a(n) at P_f(n)           (hybrid_mt_control.contour)
    Dp(n+1) = Kc * E(n) + Kp * e(n) + Ke * eps(n) + Kv * [P_f(n+1) - P_f(n)]
                                                        (Eq. 22-23 + Kp + pre-compensation)

element by element (each coordinate has its own four gains). The last term is our reading of
the speed pre-compensation gain Kv, which the paper names but does not print: a velocity
feed-forward of the reference increment over the coming period (docs/control-law.md). Kp, the
proportional term on the tracking error, is a departure from the paper (law profile
``tracking_p``): with Kp = 0 the command is the paper's law, bit for bit. The levels of Table 1
are selected by zeroing gains: US has Kc (and Kp) only, CCS adds Ke, CCPM adds Kv. Dp is in
card command units per control period (the input units of Eq. 15-17).

The split (Eq. 24-26): the base takes (mu_x Dx, mu_y Dy); the platform takes
Dp_PS = ((1 - mu_x) Dx, (1 - mu_y) Dy, Dz, Dalpha, Dbeta, Dgamma). Eq. 26 applies inverse
kinematics to a command; since the command is a rate-like card command, not a pose, we read it
as the differential inverse kinematics at the actual platform pose: the leg commands are
J(P_a,PS) Dp_PS with J = dL/dpose (kinematics.leg_jacobian).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from hybrid_mt_control.allocation_split import xy_leg_scale
from hybrid_mt_control.contour import contour_error_3
from hybrid_mt_control.gains import (
    GAIN_AXES,
    GAIN_FAMILIES,
    LEVEL_CCPM,
    LEVEL_CCS,
    LEVEL_NAMES,
    LEVEL_US,
    LEVELS,
    Gains,
)
from hybrid_mt_control.kinematics import (
    PlatformGeometry,
    flat_batch,
    forward_kinematics,
    inverse_kinematics,
    pose_forward_kinematics,
    pose_kinematics,
)
from hybrid_mt_control.splitter_policy import axis_command_refusal, band_limited_mu

__all__ = [
    "GAIN_AXES",
    "GAIN_FAMILIES",
    "LEVELS",
    "LEVEL_CCPM",
    "LEVEL_CCS",
    "LEVEL_NAMES",
    "LEVEL_US",
    "ControlLawState",
    "ControllerOutput",
    "Gains",
    "ReferenceSample",
    "ccpm_command",
    "ccpm_law",
    "compile_kernels",
    "control_period",
    "controller_step",
    "initial_control_state",
    "split_motion",
    "split_period",
]


class ReferenceSample(NamedTuple):
    """What the law needs of the reference at sample n (arrays broadcast against the batch).

    pose [6] (mm, rad); increment [6] = P_f(n+1) - P_f(n) (mm, rad); position tangent, normal
    [3] and curvature (1/mm); orientation tangent, normal [3] and curvature (1/rad).
    """

    pose: np.ndarray
    increment: np.ndarray
    position_tangent: np.ndarray
    position_normal: np.ndarray
    position_curvature: float
    orientation_tangent: np.ndarray
    orientation_normal: np.ndarray
    orientation_curvature: float


class ControlLawState(NamedTuple):
    """Memory of the law between periods, [..., 6] each.

    accumulated_error: E(n) of Eq. 20-21 (mm, rad); platform_pose: the last forward-kinematics
    solution, the warm start of the next one (mm, rad).
    """

    accumulated_error: np.ndarray
    platform_pose: np.ndarray


class ControllerOutput(NamedTuple):
    """Result of one controller period, [...] batch shape first.

    command [..., 6]: Dp(n+1); tool_pose, platform_pose [..., 6]; position_contour_error [..., 3]
    (mm); orientation_contour_error [..., 3] (rad); fk_converged [...]; fk_iterations [...].
    """

    command: np.ndarray
    tool_pose: np.ndarray
    platform_pose: np.ndarray
    position_contour_error: np.ndarray
    orientation_contour_error: np.ndarray
    fk_converged: np.ndarray
    fk_iterations: np.ndarray


def initial_control_state(platform_pose, batch_shape: tuple[int, ...] = ()) -> ControlLawState:
    """Zero accumulated error, FK warm start at ``platform_pose`` [6] (mm, rad)."""
    pose = np.broadcast_to(np.asarray(platform_pose, dtype=float), batch_shape + (6,)).copy()
    return ControlLawState(np.zeros(batch_shape + (6,)), pose)


@numba.vectorize(
    ["float64(float64, float64, float64, float64, float64, float64, float64, float64)"],
    cache=True,
)
def ccpm_law(kc, ke, kv, kp, accumulated_error, tracking_error, contour_error, increment):
    """Dp(n+1) = Kc E(n) + Kp e(n) + Ke eps(n) + Kv [P_f(n+1) - P_f(n)] for one coordinate (a
    ufunc; compiled code calls it on scalars, numpy on arrays: one implementation).

    The paper's three terms are summed first, as before Kp, and Kp e(n) is added only when Kp is
    not zero: with Kp = 0 the command is the paper's law bit for bit, even a zero's sign (adding
    +0.0 to -0.0 gives +0.0) and whatever e(n) holds."""
    command = kc * accumulated_error + ke * contour_error + kv * increment
    if kp != 0.0:
        command = command + kp * tracking_error
    return command


def ccpm_command(
    gains: Gains, accumulated_error, tracking_error, contour_error, increment
) -> np.ndarray:
    """Dp(n+1) = Kc E(n) + Kp e(n) + Ke eps(n) + Kv [P_f(n+1) - P_f(n)], element by element,
    [..., 6]; ``tracking_error`` is e(n) = P_f(n) - P_a(n)."""
    return ccpm_law(
        gains.kc,
        gains.ke,
        gains.kv,
        gains.kp,
        np.asarray(accumulated_error, dtype=float),
        np.asarray(tracking_error, dtype=float),
        np.asarray(contour_error, dtype=float),
        np.asarray(increment, dtype=float),
    )


@numba.njit(cache=True)
def control_period(
    kc,
    ke,
    kv,
    kp,
    accumulated,
    warm_pose,
    ref_pose,
    increment,
    position_tangent,
    position_normal,
    position_curvature,
    orientation_tangent,
    orientation_normal,
    orientation_curvature,
    leg_lengths_mm,
    base_xy_mm,
    base_joints,
    platform_joints,
    curvature_term,
    fk_max_iterations,
    command,
    tool,
    platform,
    eps_p,
    eps_o,
):
    """One controller period of one machine, compiled: the one implementation of the law, called
    by :func:`controller_step` (the ccpm_controller node) and by the closed-loop simulator.

    Updates ``accumulated`` (E, Eq. 20-21) and ``warm_pose`` (the FK warm start, kept when FK
    fails) in place and writes ``command`` [6] (Dp(n+1)), ``tool`` and ``platform`` [6],
    ``eps_p`` and ``eps_o`` [3]. Returns (fk converged, fk iterations).
    """
    converged, iterations, _residual = pose_forward_kinematics(
        leg_lengths_mm, warm_pose, base_joints, platform_joints, 1e-9, fk_max_iterations, platform
    )
    for j in range(6):
        tool[j] = platform[j]
    tool[0] = platform[0] + base_xy_mm[0]  # Eq. 13
    tool[1] = platform[1] + base_xy_mm[1]
    contour_error_3(
        ref_pose[:3],
        tool[:3],
        position_tangent,
        position_normal,
        position_curvature,
        curvature_term,
        eps_p,
    )
    contour_error_3(
        ref_pose[3:],
        tool[3:],
        orientation_tangent,
        orientation_normal,
        orientation_curvature,
        curvature_term,
        eps_o,
    )
    for j in range(6):
        error = ref_pose[j] - tool[j]  # e(n), the tracking error
        accumulated[j] = accumulated[j] + error
        contour = eps_p[j] if j < 3 else eps_o[j - 3]
        command[j] = ccpm_law(
            kc[j], ke[j], kv[j], kp[j], accumulated[j], error, contour, increment[j]
        )
    if converged:
        for j in range(6):
            warm_pose[j] = platform[j]
    return converged, iterations


@numba.njit(cache=True)
def _control_batch(
    kc,
    ke,
    kv,
    kp,
    accumulated,
    warm_pose,
    ref_pose,
    increment,
    tp,
    np_,
    curvature_p,
    to,
    no,
    curvature_o,
    legs,
    base_xy,
    base_joints,
    platform_joints,
    curvature_term,
    fk_max_iterations,
    command,
    tool,
    platform,
    eps_p,
    eps_o,
    converged,
    iterations,
):
    for k in range(legs.shape[0]):
        converged[k], iterations[k] = control_period(
            kc[k],
            ke[k],
            kv[k],
            kp[k],
            accumulated[k],
            warm_pose[k],
            ref_pose[k],
            increment[k],
            tp[k],
            np_[k],
            curvature_p[k],
            to[k],
            no[k],
            curvature_o[k],
            legs[k],
            base_xy[k],
            base_joints,
            platform_joints,
            curvature_term,
            fk_max_iterations,
            command[k],
            tool[k],
            platform[k],
            eps_p[k],
            eps_o[k],
        )


def controller_step(
    gains: Gains,
    state: ControlLawState,
    reference: ReferenceSample,
    leg_lengths_mm,
    base_xy_mm,
    geometry: PlatformGeometry,
    curvature_term: bool = False,
    fk_max_iterations: int = 50,
) -> tuple[ControlLawState, ControllerOutput]:
    """One period of the controller: FK of the scale readings, contour errors, the CCPM law.

    ``leg_lengths_mm`` [..., 6] and ``base_xy_mm`` [..., 2] are the optical-scale readings at
    instant n. Members whose forward kinematics does not converge keep their previous platform
    pose in the state (the caller must treat them as faulted: their command is not valid).
    The inputs are not modified.
    """
    legs = np.asarray(leg_lengths_mm, dtype=float)
    base_xy = np.asarray(base_xy_mm, dtype=float)
    if legs.shape[-1:] != (6,) or base_xy.shape[-1:] != (2,):
        raise ValueError(
            f"leg_lengths_mm must be [..., 6] and base_xy_mm [..., 2], got {legs.shape} "
            f"and {base_xy.shape}"
        )
    batch = np.broadcast_shapes(
        legs.shape[:-1],
        base_xy.shape[:-1],
        gains.batch_shape,
        np.shape(state.accumulated_error)[:-1],
        np.shape(state.platform_pose)[:-1],
    )
    six, three, one = (6,), (3,), ()
    accumulated = flat_batch(state.accumulated_error, batch, six)
    warm = flat_batch(state.platform_pose, batch, six)
    members = accumulated.shape[0]
    command, tool, platform = (np.empty((members, 6)) for _ in range(3))
    eps_p, eps_o = np.empty((members, 3)), np.empty((members, 3))
    converged = np.zeros(members, dtype=np.bool_)
    iterations = np.zeros(members, dtype=np.int64)
    _control_batch(
        flat_batch(gains.kc, batch, six),
        flat_batch(gains.ke, batch, six),
        flat_batch(gains.kv, batch, six),
        flat_batch(gains.kp, batch, six),
        accumulated,
        warm,
        flat_batch(reference.pose, batch, six),
        flat_batch(reference.increment, batch, six),
        flat_batch(reference.position_tangent, batch, three),
        flat_batch(reference.position_normal, batch, three),
        flat_batch(reference.position_curvature, batch, one),
        flat_batch(reference.orientation_tangent, batch, three),
        flat_batch(reference.orientation_normal, batch, three),
        flat_batch(reference.orientation_curvature, batch, one),
        flat_batch(legs, batch, six),
        flat_batch(base_xy, batch, (2,)),
        geometry.base_joints,
        geometry.platform_joints,
        bool(curvature_term),
        int(fk_max_iterations),
        command,
        tool,
        platform,
        eps_p,
        eps_o,
        converged,
        iterations,
    )

    def shaped(arr: np.ndarray) -> np.ndarray:
        return arr.reshape(batch + arr.shape[1:])

    new_state = ControlLawState(shaped(accumulated), shaped(warm))
    return new_state, ControllerOutput(
        shaped(command),
        shaped(tool),
        shaped(platform),
        shaped(eps_p),
        shaped(eps_o),
        shaped(converged),
        shaped(iterations),
    )


@numba.njit(cache=True)
def split_period(
    command, mu, platform_pose, base_joints, platform_joints, xy_scale, leg_command, base_command
):
    """Eq. 24-26 for one machine, compiled: base (mu_x Dx, mu_y Dy) into ``base_command`` [2],
    legs J(P_a,PS) Dp_PS into ``leg_command`` [6] (card units), the platform's x-y share scaled
    per leg by ``xy_scale`` [6, 2] (``allocation_split.xy_leg_scale``). The one implementation,
    called by :func:`split_motion` (the ik_splitter node) and by the closed-loop simulator."""
    part = np.empty(6)
    for j in range(6):
        part[j] = command[j]
    for j in range(2):
        base_command[j] = mu[j] * command[j]
        part[j] = command[j] - base_command[j]
    lengths = np.empty(6)
    jac = np.empty((6, 6))
    pose_kinematics(platform_pose, base_joints, platform_joints, lengths, jac)
    for i in range(6):
        acc = jac[i, 0] * part[0] * xy_scale[i, 0] + jac[i, 1] * part[1] * xy_scale[i, 1]
        for j in range(2, 6):
            acc += jac[i, j] * part[j]
        leg_command[i] = acc


@numba.njit(cache=True)
def _split_batch(
    command, mu, platform_pose, base_joints, platform_joints, xy_scale, leg_command, base_command
):
    for k in range(command.shape[0]):
        split_period(
            command[k],
            mu[k],
            platform_pose[k],
            base_joints,
            platform_joints,
            xy_scale,
            leg_command[k],
            base_command[k],
        )


def split_motion(
    command, mu, platform_pose, geometry: PlatformGeometry, split: str = "literal"
) -> tuple[np.ndarray, np.ndarray]:
    """Split Dp between base and platform (Eq. 24-25) and map the platform part to the legs (Eq.
    26).

    command [..., 6] (card units), mu [..., 2] = (mu_x, mu_y) in [0, 1], platform_pose [..., 6]
    (mm, rad), split one of ``allocation_split.SPLITS``. Returns (leg commands [..., 6], base
    commands [..., 2]), card units.
    """
    xy_scale = xy_leg_scale(split)
    command = np.asarray(command, dtype=float)
    mu = np.asarray(mu, dtype=float)
    platform_pose = np.asarray(platform_pose, dtype=float)
    if command.shape[-1:] != (6,) or mu.shape[-1:] != (2,) or platform_pose.shape[-1:] != (6,):
        raise ValueError(
            f"command [..., 6], mu [..., 2] and platform_pose [..., 6] expected, got "
            f"{command.shape}, {mu.shape}, {platform_pose.shape}"
        )
    batch = np.broadcast_shapes(command.shape[:-1], mu.shape[:-1], platform_pose.shape[:-1])
    flat_command = flat_batch(command, batch, (6,))
    legs = np.empty_like(flat_command)
    base = np.empty((flat_command.shape[0], 2))
    _split_batch(
        flat_command,
        flat_batch(mu, batch, (2,)),
        flat_batch(platform_pose, batch, (6,)),
        geometry.base_joints,
        geometry.platform_joints,
        xy_scale,
        legs,
        base,
    )
    return legs.reshape(batch + (6,)), base.reshape(batch + (2,))


def compile_kernels(geometry: PlatformGeometry) -> None:
    """Run the compiled laws once on the home pose, so that a node pays numba's compilation (or
    its cache load) before its first control period, not inside it."""
    home = geometry.home_pose()
    legs = inverse_kinematics(home, geometry)
    forward_kinematics(legs, geometry, initial_pose=home)
    zero3 = np.zeros(3)
    reference = ReferenceSample(home, np.zeros(6), zero3, zero3, 0.0, zero3, zero3, 0.0)
    _state, out = controller_step(
        Gains.zeros(), initial_control_state(home), reference, legs, np.zeros(2), geometry
    )
    legs_cmd, base_cmd = split_motion(out.command, np.ones(2), out.platform_pose, geometry)
    axis_command_refusal(
        legs_cmd, base_cmd, legs, 1.0, 1.0, geometry.stroke_min_mm, geometry.stroke_max_mm
    )
    band_limited_mu(np.ones(2), np.zeros(2), np.zeros(2), 1.0, np.empty(2))
