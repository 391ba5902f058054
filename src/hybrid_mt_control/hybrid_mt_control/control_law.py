"""The CCPM control law (Chin & Chen 2007, Eq. 18-23 and Table 1) and the motion split
(Eq. 24-26), ROS-free. One implementation, called by the ccpm_controller and ik_splitter
nodes and by the batch closed-loop simulator of the offline tuner.

Per control period n (T = 0.02 s), for the six task coordinates q in (x, y, z, alpha, beta,
gamma), with P_f the reference and P_a the actual tool pose (forward kinematics of the leg
scales plus the base scales, Eq. 13):

    E(n)    = E(n-1) + [P_f(n) - P_a(n)]                          accumulated feeding error (Eq. 20-21)
    eps(n)  = contour-error estimate of P_a(n) at P_f(n)           (hybrid_mt_control.contour)
    Dp(n+1) = Kc * E(n) + Ke * eps(n) + Kv * [P_f(n+1) - P_f(n)]   (Eq. 22-23 + pre-compensation)

element by element (each coordinate has its own three gains). The last term is our reading of
the speed pre-compensation gain Kv, which the paper names but does not print: a velocity
feed-forward of the reference increment over the coming period (docs/control-law.md). The
levels of Table 1 are selected by zeroing gains: US has Kc only, CCS adds Ke, CCPM adds Kv.
Dp is in card command units per control period (the input units of Eq. 15-17).

The split (Eq. 24-26): the base takes (mu_x Dx, mu_y Dy); the platform takes
Dp_PS = ((1 - mu_x) Dx, (1 - mu_y) Dy, Dz, Dalpha, Dbeta, Dgamma). Eq. 26 applies inverse
kinematics to a command; since the command is a rate-like card command, not a pose, we read it
as the differential inverse kinematics at the actual platform pose: the leg commands are
J(P_a,PS) Dp_PS with J = dL/dpose (kinematics.leg_jacobian).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hybrid_mt_control.contour import contour_error_estimate
from hybrid_mt_control.kinematics import (
    PlatformGeometry,
    forward_kinematics,
    leg_jacobian,
    tool_pose,
)

__all__ = [
    "GAIN_AXES",
    "LEVELS",
    "LEVEL_CCPM",
    "LEVEL_CCS",
    "LEVEL_US",
    "ControlLawState",
    "ControllerOutput",
    "Gains",
    "ReferenceSample",
    "ccpm_command",
    "controller_step",
    "initial_control_state",
    "split_motion",
]

LEVEL_US, LEVEL_CCS, LEVEL_CCPM = 0, 1, 2
LEVELS = {"US": LEVEL_US, "CCS": LEVEL_CCS, "CCPM": LEVEL_CCPM}
LEVEL_NAMES = {v: k for k, v in LEVELS.items()}
GAIN_AXES = ("x", "y", "z", "alpha", "beta", "gamma")


@dataclass(frozen=True)
class Gains:
    """The 18 gains of Table 1, each [..., 6] ordered x, y, z, alpha, beta, gamma.

    kc: conventional tracking gains (card units per mm or rad of accumulated error);
    ke: cross-coupling gains (per mm or rad of contour error);
    kv: speed pre-compensation gains (per mm or rad of reference increment per period).
    A leading batch axis holds a GA population of gain sets.
    """

    kc: np.ndarray
    ke: np.ndarray
    kv: np.ndarray

    def __post_init__(self) -> None:
        shapes = set()
        for name in ("kc", "ke", "kv"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape[-1:] != (6,):
                raise ValueError(f"gains {name} must have shape [..., 6], got {arr.shape}")
            if not np.isfinite(arr).all():
                raise ValueError(f"gains {name} must be finite, got {arr.tolist()}")
            object.__setattr__(self, name, arr)
            shapes.add(arr.shape)
        if len(shapes) != 1:
            raise ValueError(f"kc, ke, kv must have the same shape, got {sorted(shapes)}")

    @classmethod
    def zeros(cls, batch_shape: tuple[int, ...] = ()) -> "Gains":
        z = np.zeros(batch_shape + (6,))
        return cls(z, z.copy(), z.copy())

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.kc.shape[:-1]

    def at_level(self, level: int) -> "Gains":
        """These gains with those that ``level`` does not use set to zero (Table 1)."""
        if level not in LEVEL_NAMES:
            raise ValueError(f"unknown control level {level}; expected one of {sorted(LEVEL_NAMES)}")
        ke = self.ke if level >= LEVEL_CCS else np.zeros_like(self.ke)
        kv = self.kv if level >= LEVEL_CCPM else np.zeros_like(self.kv)
        return Gains(self.kc, ke, kv)

    def level(self) -> int:
        """The Table 1 level these gains form (all members must agree)."""
        if np.any(self.kv != 0.0):
            return LEVEL_CCPM
        if np.any(self.ke != 0.0):
            return LEVEL_CCS
        return LEVEL_US

    def member(self, index) -> "Gains":
        return Gains(self.kc[index], self.ke[index], self.kv[index])

    def as_dict(self) -> dict[str, float]:
        """{"kc_x": ..., ..., "kv_gamma": ...} of a single gain set."""
        if self.batch_shape:
            raise ValueError("as_dict needs a single gain set")
        return {f"{name}_{axis}": float(getattr(self, name)[i])
                for name in ("kc", "ke", "kv") for i, axis in enumerate(GAIN_AXES)}

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> "Gains":
        arrays = {name: np.array([float(values.get(f"{name}_{axis}", 0.0)) for axis in GAIN_AXES])
                  for name in ("kc", "ke", "kv")}
        return cls(**arrays)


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


def ccpm_command(gains: Gains, accumulated_error, contour_error, increment) -> np.ndarray:
    """Dp(n+1) = Kc E(n) + Ke eps(n) + Kv [P_f(n+1) - P_f(n)], element by element, [..., 6]."""
    return gains.kc * accumulated_error + gains.ke * contour_error + gains.kv * increment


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
    """
    fk = forward_kinematics(leg_lengths_mm, geometry, initial_pose=state.platform_pose,
                            max_iterations=fk_max_iterations)
    platform = fk.pose
    actual = tool_pose(base_xy_mm, platform)
    ref = np.asarray(reference.pose, dtype=float)
    eps_p = contour_error_estimate(ref[:3], actual[..., :3], reference.position_tangent,
                                   reference.position_normal, reference.position_curvature,
                                   curvature_term)
    eps_o = contour_error_estimate(ref[3:], actual[..., 3:], reference.orientation_tangent,
                                   reference.orientation_normal, reference.orientation_curvature,
                                   curvature_term)
    accumulated = state.accumulated_error + (ref - actual)
    contour = np.concatenate([eps_p, eps_o], axis=-1)
    command = ccpm_command(gains, accumulated, contour, reference.increment)
    warm = np.where(fk.converged[..., None], platform, state.platform_pose)
    new_state = ControlLawState(accumulated, warm)
    return new_state, ControllerOutput(command, actual, platform, eps_p, eps_o, fk.converged,
                                       fk.iterations)


def split_motion(command, mu, platform_pose, geometry: PlatformGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Split Dp between base and platform (Eq. 24-25) and map the platform part to the legs (Eq. 26).

    command [..., 6] (card units), mu [..., 2] = (mu_x, mu_y) in [0, 1], platform_pose [..., 6]
    (mm, rad). Returns (leg commands [..., 6], base commands [..., 2]), card units.
    """
    command = np.asarray(command, dtype=float)
    mu = np.asarray(mu, dtype=float)
    base = mu * command[..., :2]
    platform_part = command.copy()
    platform_part[..., :2] = command[..., :2] - base
    jac = leg_jacobian(platform_pose, geometry)
    legs = np.einsum("...ij,...j->...i", jac, platform_part)
    return legs, base
