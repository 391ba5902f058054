"""Closed-loop simulation of the hybrid machine under CCPM control, for a whole population of
gain sets at once (leading population axis) or for one. ROS-free.

Each control period n (instant n T):
    optical scales (1 um) -> forward kinematics + base scales -> tool pose (Eq. 13)
    -> contour errors and the CCPM law (hybrid_mt_control.control_law.controller_step)
    -> motion allocation mu (fixed (1, 1) unless an allocator is given; Eq. 24-25)
    -> split and differential inverse kinematics to 8 axis commands (split_motion, Eq. 26)
    -> PCI-8134 card (latches on its 50 ms cycle) -> axis plants (Eq. 15-17) for one period.
The nodes of the ROS graph call the same functions in the same order; this module only adds the
loop, the bookkeeping and the divergence guard.

A member diverges when its state becomes non-finite, its forward kinematics fails, a leg leaves
the stroke or the base its travel, or its tracking error exceeds the runaway bounds. From then
on it is frozen (no further commands, no further samples) and its indices are +inf, the worst
possible cost for the GA; the run ends early when every member has diverged. No exception.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Optional

import numpy as np

from hybrid_mt_control.control_law import (
    ControlLawState,
    Gains,
    ReferenceSample,
    controller_step,
    initial_control_state,
    split_motion,
)
from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics
from hybrid_mt_control.trajectories import Trajectory
from hybrid_mt_sim.card import CardTiming, advance_one_control_period, initial_card_state
from hybrid_mt_sim.plants import AXIS_NAMES, DiscretePlantBank
from hybrid_mt_sim.scales import SCALE_RESOLUTION_MM, OpticalScales

__all__ = ["Allocator", "MachineModel", "SimulationResult", "fixed_allocator", "simulate"]

#: allocator(step_index, reference_increment [6] (mm, rad), platform_pose [P, 6]) -> mu [P, 2]
Allocator = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


def fixed_allocator(mu_x: float = 1.0, mu_y: float = 1.0) -> Allocator:
    """Constant allocation; (1, 1) is the paper's "without allocation" (Sec. 4.4)."""
    mu = np.array([mu_x, mu_y], dtype=float)

    def allocate(step_index: int, increment: np.ndarray, platform_pose: np.ndarray) -> np.ndarray:
        return np.broadcast_to(mu, platform_pose.shape[:-1] + (2,))

    return allocate


@dataclass(frozen=True)
class MachineModel:
    """The simulated machine: platform geometry, card timing, axis plants, scales, guards."""

    geometry: PlatformGeometry = field(default_factory=PlatformGeometry)
    card_timing: CardTiming = field(default_factory=CardTiming)
    plant_bank: Optional[DiscretePlantBank] = None
    scale_resolution_mm: float = SCALE_RESOLUTION_MM
    base_travel_mm: float = 100.0
    #: A run whose tool error exceeds these counts as diverged (mm, rad).
    runaway_position_mm: float = 50.0
    runaway_orientation_rad: float = 0.5
    curvature_term: bool = False

    def __post_init__(self) -> None:
        if self.plant_bank is None:
            object.__setattr__(self, "plant_bank", DiscretePlantBank.from_paper(self.card_timing.sim_step_s))

    @property
    def period_s(self) -> float:
        return self.card_timing.control_period_s


class SimulationResult(NamedTuple):
    """Histories [P, N, ...] (NaN after a member diverged) and indices [P].

    iae/er_max of position in mm, of orientation in rad (+inf for diverged members);
    diverged_at: first sample at which the member diverged, -1 if it did not; reason: text.
    """

    time_s: np.ndarray
    tool_pose: np.ndarray
    platform_pose: np.ndarray
    base_xy: np.ndarray
    position_contour_error: np.ndarray
    orientation_contour_error: np.ndarray
    axis_command: np.ndarray
    mu: np.ndarray
    fk_iterations: np.ndarray
    iae_position: np.ndarray
    iae_orientation: np.ndarray
    er_max_position: np.ndarray
    er_max_orientation: np.ndarray
    diverged_at: np.ndarray
    reason: tuple


def reference_samples(trajectory: Trajectory) -> list[ReferenceSample]:
    """The law's view of every sample of ``trajectory`` (pose, increment, Frenet frames)."""
    tp, np_, kp = trajectory.position_frame()
    to, no, ko = trajectory.orientation_frame()
    inc = trajectory.increments
    return [ReferenceSample(trajectory.pose[n], inc[n], tp[n], np_[n], float(kp[n]),
                            to[n], no[n], float(ko[n])) for n in range(trajectory.n_samples)]


def start_configuration(trajectory: Trajectory, geometry: PlatformGeometry):
    """(platform pose [6], base xy [2], leg lengths [6]) at the first sample: the platform centred
    in x-y under the tool, the base carrying the start's x-y (mu = 1 convention)."""
    platform = trajectory.pose[0].copy()
    base_xy = platform[:2].copy()
    platform[:2] = 0.0
    return platform, base_xy, inverse_kinematics(platform, geometry)


def simulate(
    trajectory: Trajectory,
    gains: Gains,
    machine: MachineModel | None = None,
    allocator: Allocator | None = None,
) -> SimulationResult:
    """Run the closed loop over every sample of ``trajectory`` for each gain set of ``gains``.

    ``gains`` has batch shape [P] (a population) or () (one gain set, returned as P = 1).
    """
    machine = machine or MachineModel()
    allocator = allocator or fixed_allocator()
    if abs(trajectory.period_s - machine.period_s) > 1e-12:
        raise ValueError(f"trajectory period {trajectory.period_s} s differs from the control period "
                         f"{machine.period_s} s")
    if gains.batch_shape == ():
        gains = Gains(gains.kc[None], gains.ke[None], gains.kv[None])
    if len(gains.batch_shape) != 1:
        raise ValueError(f"gains must have batch shape [P] or (), got {gains.batch_shape}")
    pop = gains.batch_shape[0]
    geometry, bank, timing = machine.geometry, machine.plant_bank, machine.card_timing
    n_samples, n_axes = trajectory.n_samples, len(AXIS_NAMES)

    platform0, base0, legs0 = start_configuration(trajectory, geometry)
    scales = OpticalScales.for_machine(legs0, base0, machine.scale_resolution_mm)
    plant_state = bank.initial_state(pop)
    card_state = initial_card_state(pop, n_axes)
    displacement = np.zeros((pop, n_axes))
    state = initial_control_state(platform0, (pop,))

    nan = np.nan
    tool_hist = np.full((pop, n_samples, 6), nan)
    platform_hist = np.full((pop, n_samples, 6), nan)
    base_hist = np.full((pop, n_samples, 2), nan)
    eps_p_hist = np.full((pop, n_samples, 3), nan)
    eps_o_hist = np.full((pop, n_samples, 3), nan)
    cmd_hist = np.full((pop, n_samples, n_axes), nan)
    mu_hist = np.full((pop, n_samples, 2), nan)
    fk_iter_hist = np.zeros((pop, n_samples), dtype=np.int64)
    alive = np.ones(pop, dtype=bool)
    diverged_at = np.full(pop, -1, dtype=np.int64)
    reasons = [""] * pop

    def kill(mask: np.ndarray, n: int, why: str) -> None:
        for k in np.flatnonzero(mask & alive):
            diverged_at[k] = n
            reasons[k] = why
        alive[mask] = False

    refs = reference_samples(trajectory)
    for n in range(n_samples):
        readings = scales.read_mm(displacement)
        legs, base_xy = readings[:, :6], readings[:, 6:]
        kill(~np.isfinite(readings).all(axis=1), n, "non-finite scale reading")
        out_of_stroke = ((legs < geometry.stroke_min_mm) | (legs > geometry.stroke_max_mm)).any(axis=1)
        kill(out_of_stroke, n, "leg left the stroke")
        kill((np.abs(base_xy - base0) > machine.base_travel_mm).any(axis=1), n, "base beyond travel")
        if not alive.any():
            break
        # Frozen members are fed their start readings so every batch member stays well posed.
        legs = np.where(alive[:, None], legs, legs0)
        base_xy = np.where(alive[:, None], base_xy, base0)
        new_state, out = controller_step(gains, state, refs[n], legs, base_xy, geometry,
                                         machine.curvature_term)
        kill(~out.fk_converged, n, "forward kinematics did not converge")
        error = refs[n].pose - out.tool_pose
        runaway = ((np.linalg.norm(error[:, :3], axis=1) > machine.runaway_position_mm)
                   | (np.linalg.norm(error[:, 3:], axis=1) > machine.runaway_orientation_rad))
        kill(runaway, n, "tracking error beyond the runaway bound")
        mu = np.asarray(allocator(n, refs[n].increment, out.platform_pose), dtype=float)
        leg_cmd, base_cmd = split_motion(out.command, mu, out.platform_pose, geometry)
        command = np.concatenate([leg_cmd, base_cmd], axis=1)
        kill(~np.isfinite(command).all(axis=1), n, "non-finite command")
        if not alive.any():
            break
        live = alive
        tool_hist[live, n] = out.tool_pose[live]
        platform_hist[live, n] = out.platform_pose[live]
        base_hist[live, n] = base_xy[live]
        eps_p_hist[live, n] = out.position_contour_error[live]
        eps_o_hist[live, n] = out.orientation_contour_error[live]
        cmd_hist[live, n] = command[live]
        mu_hist[live, n] = mu[live]
        fk_iter_hist[live, n] = out.fk_iterations[live]
        state = ControlLawState(np.where(live[:, None], new_state.accumulated_error, 0.0),
                                np.where(live[:, None], new_state.platform_pose, platform0))
        command = np.where(live[:, None], command, 0.0)
        plant_state, card_state, displacement = advance_one_control_period(
            bank, timing, plant_state, card_state, command, n)

    eps_p = np.linalg.norm(eps_p_hist, axis=-1)
    eps_o = np.linalg.norm(eps_o_hist, axis=-1)
    ok = diverged_at < 0
    inf = np.inf
    with np.errstate(invalid="ignore"):
        iae_p = np.where(ok, np.mean(np.where(ok[:, None], eps_p, 0.0), axis=1), inf)
        iae_o = np.where(ok, np.mean(np.where(ok[:, None], eps_o, 0.0), axis=1), inf)
        max_p = np.where(ok, np.max(np.where(ok[:, None], eps_p, 0.0), axis=1), inf)
        max_o = np.where(ok, np.max(np.where(ok[:, None], eps_o, 0.0), axis=1), inf)
    return SimulationResult(trajectory.time_s, tool_hist, platform_hist, base_hist, eps_p_hist,
                            eps_o_hist, cmd_hist, mu_hist, fk_iter_hist, iae_p, iae_o, max_p, max_o,
                            diverged_at, tuple(reasons))
