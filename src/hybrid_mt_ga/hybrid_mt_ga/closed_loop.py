"""Closed-loop simulation of the hybrid machine under CCPM control, for a whole population of
gain sets at once (leading population axis) or for one. ROS-free.

Each control period n (instant n T):
    optical scales (1 um) -> forward kinematics + base scales -> tool pose (Eq. 13)
    -> contour errors and the CCPM law (hybrid_mt_control.control_law.control_period)
    -> motion allocation mu (fixed (1, 1) unless an allocator is given; Eq. 24-25)
    -> split and differential inverse kinematics to 8 axis commands (split_period, Eq. 26)
    -> the splitter's limits (splitter_policy.axis_command_refusal: refused -> a stop)
    -> PCI-8134 card (latches on its 50 ms cycle) -> axis plants (Eq. 15-17) for one period.
The nodes of the ROS graph call the same compiled functions in the same order (through
controller_step, split_motion and DiscretePlantBank.step); this module only adds the loop, the
bookkeeping and the divergence guard, compiled too. Members are independent: with a fixed
allocation each runs its whole trajectory in one compiled loop, the population spread over the
cores; with an allocator (a Python callable) the loop returns to Python once per sample.

The machine is the graph's (MachineModel defaults to config/machine.yaml) and so are its limits:
a period whose axis commands the splitter's limits refuse is a stop, as in the ik_splitter node
(hybrid_mt_control.splitter_policy; counted in ``stop_commands``), the card driver's soft limits
zero an axis that would leave its stroke or travel (hybrid_mt_sim.driver_policy, as pci8134_sim;
``soft_limit_stops``), and a member stops where the
controller would HOLD (following error beyond max_following_error_mm / _rad, forward kinematics
failed). A member also stops when its state becomes non-finite or a leg leaves the stroke or the
base its travel. From then on it is frozen (no further commands, no further samples) and its
indices are +inf, the worst possible cost for the GA. No exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple, Optional

import numba
import numpy as np

from hybrid_mt_control.allocation_split import (
    ALLOCATION_INPUTS,
    command_displacement,
    displacement_per_command,
    xy_leg_scale,
)
from hybrid_mt_control.control_law import Gains, control_period, split_period
from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics, pose_kinematics
from hybrid_mt_control.machine import MachineConfig, load_machine
from hybrid_mt_control.splitter_policy import axis_command_refusal, band_limited_mu
from hybrid_mt_control.supervisor import following_error
from hybrid_mt_control.trajectories import Trajectory
from hybrid_mt_sim.card import CardTiming, card_latch
from hybrid_mt_sim.driver_policy import soft_limit_held_steps, soft_limit_outward
from hybrid_mt_sim.plants import AXIS_NAMES, DiscretePlantBank, plant_step
from hybrid_mt_sim.scales import OpticalScales, quantised_reading_mm

__all__ = ["Allocator", "MachineModel", "SimulationResult", "fixed_allocator", "simulate"]

#: allocator(step_index, increment [6] or [P, 6] (mm, rad), platform_pose [P, 6]) -> mu [P, 2]:
#: the increment is the reference's or each member's command's (MachineModel.allocation_input).
Allocator = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


class fixed_allocator:  # noqa: N801 - used like the factory functions of the other allocators
    """Constant allocation; (1, 1) is the paper's "without allocation" (Sec. 4.4). The simulator
    recognises it and runs the whole trajectory in one compiled call."""

    def __init__(self, mu_x: float = 1.0, mu_y: float = 1.0) -> None:
        self.mu = np.array([mu_x, mu_y], dtype=float)

    def __call__(
        self, step_index: int, increment: np.ndarray, platform_pose: np.ndarray
    ) -> np.ndarray:
        return np.broadcast_to(self.mu, platform_pose.shape[:-1] + (2,))


def _machine() -> MachineConfig:
    return load_machine()


@dataclass(frozen=True)
class MachineModel:
    """The simulated machine: platform geometry, card timing, axis plants, scales, guards.

    Every default comes from config/machine.yaml (:func:`hybrid_mt_control.machine.load_machine`),
    the description the nodes of the graph take theirs from; :meth:`from_config` builds one from
    another machine file."""

    geometry: PlatformGeometry = field(default_factory=lambda: _machine().geometry)
    card_timing: CardTiming = field(
        default_factory=lambda: CardTiming(
            control_period_s=_machine().control_period_s, card_cycle_s=_machine().card_cycle_s
        )
    )
    plant_bank: Optional[DiscretePlantBank] = None
    scale_resolution_mm: float = field(default_factory=lambda: _machine().scale_resolution_mm)
    base_travel_mm: float = field(default_factory=lambda: _machine().base_travel_mm)
    #: A run whose tool error |P_f - P_a| exceeds these stops there: the controller's
    #: following-error HOLD (mm, rad).
    runaway_position_mm: float = field(default_factory=lambda: _machine().max_following_error_mm)
    runaway_orientation_rad: float = field(
        default_factory=lambda: _machine().max_following_error_rad
    )
    #: The card driver's soft limits act this far inside the stroke ends and the base travel.
    soft_limit_margin_mm: float = field(default_factory=lambda: _machine().soft_limit_margin_mm)
    #: The splitter's per-period limits (card units): a period beyond them is a stop.
    max_leg_command: float = field(default_factory=lambda: _machine().max_leg_command)
    max_base_command: float = field(default_factory=lambda: _machine().max_base_command)
    curvature_term: bool = field(default_factory=lambda: _machine().curvature_term)
    #: Wall time from a control instant until its command reaches the card (a whole number of
    #: simulation steps, less than a control period); 0: within the sim driver's command window.
    #: One step is a command that misses the window in realtime (commands_late).
    command_delay_s: float = 0.0
    #: The splitter's allocation settings (machine.yaml ik_splitter; allocation_split).
    allocation_input: str = field(default_factory=lambda: _machine().allocation_input)
    split: str = field(default_factory=lambda: _machine().split)
    #: The platform's x-y workspace band (splitter_policy.band_limited_mu); inf: none.
    platform_xy_band_mm: float = field(default_factory=lambda: _machine().platform_xy_band_mm)

    def __post_init__(self) -> None:
        if self.plant_bank is None:
            object.__setattr__(
                self, "plant_bank", DiscretePlantBank.from_paper(self.card_timing.step_s)
            )
        if self.allocation_input not in ALLOCATION_INPUTS:
            raise ValueError(
                f"allocation_input must be one of {list(ALLOCATION_INPUTS)}, got "
                f"{self.allocation_input!r}"
            )
        xy_leg_scale(self.split)  # refuses an unknown split, naming it
        if not self.platform_xy_band_mm > 0.0:
            raise ValueError(
                f"platform_xy_band_mm must be > 0 (inf: no band), got {self.platform_xy_band_mm!r}"
            )
        steps = self.command_delay_s / self.card_timing.step_s
        if not (
            math.isfinite(steps)
            and abs(steps - round(steps)) < 1e-9
            and 0 <= round(steps) < self.card_timing.steps_per_control_period
        ):
            raise ValueError(
                f"command_delay_s {self.command_delay_s} s must be a whole number of simulation "
                f"steps ({self.card_timing.step_s} s) below the control period "
                f"({self.card_timing.control_period_s} s)"
            )

    @property
    def command_delay_steps(self) -> int:
        return int(round(self.command_delay_s / self.card_timing.step_s))

    @property
    def period_s(self) -> float:
        return self.card_timing.control_period_s

    @classmethod
    def from_config(cls, config: MachineConfig, **overrides) -> MachineModel:
        """The machine of a machine file (``MachineConfig.load(path)``)."""
        values: dict[str, Any] = dict(
            geometry=config.geometry,
            card_timing=CardTiming(
                control_period_s=config.control_period_s, card_cycle_s=config.card_cycle_s
            ),
            scale_resolution_mm=config.scale_resolution_mm,
            base_travel_mm=config.base_travel_mm,
            curvature_term=config.curvature_term,
            runaway_position_mm=config.max_following_error_mm,
            runaway_orientation_rad=config.max_following_error_rad,
            max_leg_command=config.max_leg_command,
            max_base_command=config.max_base_command,
            soft_limit_margin_mm=config.soft_limit_margin_mm,
            allocation_input=config.allocation_input,
            split=config.split,
            platform_xy_band_mm=config.platform_xy_band_mm,
        )
        values.update(overrides)
        return cls(**values)


class SimulationResult(NamedTuple):
    """Histories [P, N, ...] (NaN after a member diverged) and indices [P].

    iae/er_max of position in mm, of orientation in rad (+inf for diverged members);
    diverged_at: first sample at which the member diverged, -1 if it did not; reason: text;
    stop_commands: periods whose axis commands the splitter's limits turned into a stop;
    soft_limit_stops: periods in which the card driver's soft limits zeroed an axis.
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
    stop_commands: np.ndarray
    soft_limit_stops: np.ndarray


def start_configuration(trajectory: Trajectory, geometry: PlatformGeometry):
    """(platform pose [6], base xy [2], leg lengths [6]) at the first sample: the platform centred
    in x-y under the tool, the base carrying the start's x-y (mu = 1 convention)."""
    platform = trajectory.pose[0].copy()
    base_xy = platform[:2].copy()
    platform[:2] = 0.0
    return platform, base_xy, inverse_kinematics(platform, geometry)


#: Why a member stopped (index = reason code of the compiled loop; 0: it did not).
DIVERGENCE_REASONS = (
    "",
    "non-finite scale reading",
    "leg left the stroke",
    "base beyond travel",
    "forward kinematics did not converge",
    "following error beyond the controller's limit (HOLD)",
    "non-finite command",
)


@numba.njit(cache=True)
def _sense_and_control(m, n, machine, reference, gains, state, scratch):
    """Scales -> FK -> contour errors -> law for member m at instant n; 0 or a reason code."""
    (
        base_joints,
        platform_joints,
        stroke_min,
        stroke_max,
        base0,
        base_travel,
        runaway_p,
        runaway_o,
        offsets,
        resolution,
        curvature_term,
        fk_max_iterations,
    ) = machine[:12]
    ref_pose, increment, tp, np_, curvature_p, to, no, curvature_o = reference
    displacement, accumulated, warm = state[0], state[4], state[5]
    readings, command, tool, platform, eps_p, eps_o, fk_iterations = scratch[:7]
    for a in range(8):
        readings[m, a] = quantised_reading_mm(displacement[m, a] + offsets[a], resolution)
        if not np.isfinite(readings[m, a]):
            return 1
    for i in range(6):
        if readings[m, i] < stroke_min or readings[m, i] > stroke_max:
            return 2
    for j in range(2):
        if abs(readings[m, 6 + j] - base0[j]) > base_travel:
            return 3
    converged, fk_iterations[m] = control_period(
        gains[0][m],
        gains[1][m],
        gains[2][m],
        gains[3][m],
        accumulated[m],
        warm[m],
        ref_pose[n],
        increment[n],
        tp[n],
        np_[n],
        curvature_p[n],
        to[n],
        no[n],
        curvature_o[n],
        readings[m, :6],
        readings[m, 6:],
        base_joints,
        platform_joints,
        curvature_term,
        fk_max_iterations,
        command[m],
        tool[m],
        platform[m],
        eps_p[m],
        eps_o[m],
    )
    if not converged:
        return 4
    # The controller's following-error HOLD, the same compiled test (supervisor).
    if following_error(ref_pose[n], tool[m], runaway_p, runaway_o)[0] != 0:
        return 5
    return 0


@numba.njit(cache=True)
def _actuate(m, n, mu, machine, state, scratch, history, stops):
    """Split, the splitter's limits, and card/plants for member m over control period n; 0 or a
    reason code."""
    base_joints, platform_joints, stroke_min, stroke_max = (
        machine[0],
        machine[1],
        machine[2],
        machine[3],
    )
    ad, bd, cd, dd, card_boundary, steps_per_period, max_leg, max_base = machine[12:20]
    offsets, soft_low, soft_high = machine[8], machine[20], machine[21]
    steps_per_card, card_phase, delay_steps = machine[22], machine[23], machine[24]
    displacement, plant_state, latched, pending = state[:4]
    readings, command, tool, platform, eps_p, eps_o, fk_iterations, axis_command = scratch
    per_command, band = machine[26], machine[27]
    full_share = np.empty(2)
    for j in range(2):
        full_share[j] = command[m, j] * per_command[j]
    applied = np.empty(2)
    outside = band_limited_mu(mu, full_share, platform[m, :2], band, applied) < 0
    split_period(
        command[m],
        applied,
        platform[m],
        base_joints,
        platform_joints,
        machine[25],
        axis_command[m, :6],
        axis_command[m, 6:],
    )
    for a in range(8):
        if not np.isfinite(axis_command[m, a]):
            return 6
    lengths = np.empty(6)
    pose_kinematics(platform[m], base_joints, platform_joints, lengths, np.empty((0, 6)))
    code, _axis = axis_command_refusal(
        axis_command[m, :6],
        axis_command[m, 6:],
        lengths,
        max_leg,
        max_base,
        stroke_min,
        stroke_max,
    )
    if outside or code != 0:  # as the ik_splitter node: that period's axis command is a stop
        stops[m, 0] += 1
        for a in range(8):
            axis_command[m, a] = 0.0
    h_tool, h_platform, h_base, h_eps_p, h_eps_o, h_command, h_mu, h_fk = history
    for j in range(6):
        h_tool[m, n, j] = tool[m, j]
        h_platform[m, n, j] = platform[m, j]
    for j in range(3):
        h_eps_p[m, n, j] = eps_p[m, j]
        h_eps_o[m, n, j] = eps_o[m, j]
    for j in range(2):
        h_base[m, n, j] = readings[m, 6 + j]
        h_mu[m, n, j] = applied[j]
    for a in range(8):
        h_command[m, n, a] = axis_command[m, a]
    h_fk[m, n] = fk_iterations[m]
    # The card driver's own soft limits (driver_policy), on the command as the driver gets it.
    held = soft_limit_held_steps(
        n * steps_per_period, steps_per_period, steps_per_card, card_phase
    )
    outward = np.zeros(8, dtype=np.bool_)
    if (
        soft_limit_outward(
            ad,
            bd,
            cd,
            dd,
            plant_state[m],
            displacement[m],
            offsets,
            soft_low,
            soft_high,
            axis_command[m],
            held,
            outward,
        )
        > 0
    ):
        stops[m, 1] += 1
        for a in range(8):
            if outward[a]:
                axis_command[m, a] = 0.0  # recorded as sent; the driver zeroes it
    start, arrival = n * steps_per_period, n * steps_per_period + delay_steps
    for k in range(start, arrival):  # a late command: the card still has the one before
        card_latch(card_boundary[k], latched[m], pending[m])
        plant_step(ad, bd, cd, dd, plant_state[m], latched[m], displacement[m])
    for a in range(8):
        pending[m, a] = axis_command[m, a]  # the card keeps the newest command (card.card_submit)
    for k in range(arrival, start + steps_per_period):
        card_latch(card_boundary[k], latched[m], pending[m])
        plant_step(ad, bd, cd, dd, plant_state[m], latched[m], displacement[m])
    return 0


@numba.njit(cache=True, parallel=True)
def _run_fixed(
    n_stop, mu, machine, reference, gains, state, scratch, history, diverged_at, reason, stops
):
    """Every member over samples 0..n_stop-1 with a constant allocation mu [P, 2]; members are
    independent, so they run on all cores (each writes only its own rows)."""
    for m in numba.prange(mu.shape[0]):
        for n in range(n_stop):
            why = _sense_and_control(m, n, machine, reference, gains, state, scratch)
            if why == 0:
                why = _actuate(m, n, mu[m], machine, state, scratch, history, stops)
            if why != 0:
                diverged_at[m], reason[m] = n, why
                break


@numba.njit(cache=True)
def _sense_all(n, machine, reference, gains, state, scratch, platform0, diverged_at, reason):
    platform = scratch[3]
    for m in range(platform.shape[0]):
        if diverged_at[m] < 0:
            why = _sense_and_control(m, n, machine, reference, gains, state, scratch)
            if why != 0:
                diverged_at[m], reason[m] = n, why
        if diverged_at[m] >= 0:  # a frozen member shows the allocator its start pose
            for j in range(6):
                platform[m, j] = platform0[j]


@numba.njit(cache=True)
def _actuate_all(n, mu, machine, state, scratch, history, diverged_at, reason, stops):
    for m in range(mu.shape[0]):
        if diverged_at[m] < 0:
            why = _actuate(m, n, mu[m], machine, state, scratch, history, stops)
            if why != 0:
                diverged_at[m], reason[m] = n, why


def _reference_arrays(trajectory: Trajectory) -> tuple[np.ndarray, ...]:
    tp, np_, curvature_p = trajectory.position_frame()
    to, no, curvature_o = trajectory.orientation_frame()
    return tuple(
        np.ascontiguousarray(a, dtype=float)
        for a in (
            trajectory.pose,
            trajectory.increments,
            tp,
            np_,
            curvature_p,
            to,
            no,
            curvature_o,
        )
    )


def simulate(
    trajectory: Trajectory,
    gains: Gains,
    machine: MachineModel | None = None,
    allocator: Allocator | None = None,
) -> SimulationResult:
    """Run the closed loop over every sample of ``trajectory`` for each gain set of ``gains``.

    ``gains`` has batch shape [P] (a population) or () (one gain set, returned as P = 1).
    With a :func:`fixed_allocator` (the default) the whole run is one compiled call; any other
    allocator is called once per sample with the platform poses of all members.
    """
    machine = machine or MachineModel()
    allocator = allocator or fixed_allocator()
    if abs(trajectory.period_s - machine.period_s) > 1e-12:
        raise ValueError(
            f"trajectory period {trajectory.period_s} s differs from the control period "
            f"{machine.period_s} s"
        )
    if gains.batch_shape == ():
        gains = gains.member(None)  # a population of one
    if len(gains.batch_shape) != 1:
        raise ValueError(f"gains must have batch shape [P] or (), got {gains.batch_shape}")
    pop = gains.batch_shape[0]
    geometry, bank, timing = machine.geometry, machine.plant_bank, machine.card_timing
    assert bank is not None  # set by MachineModel.__post_init__
    n_samples, n_axes = trajectory.n_samples, len(AXIS_NAMES)
    if bank.n_axes != n_axes:
        raise ValueError(f"the plant bank has {bank.n_axes} axes, the machine {n_axes}")
    if abs(bank.dt_s - timing.step_s) > 1e-12 * timing.step_s:
        raise ValueError(
            f"plant step {bank.dt_s} s differs from the card's simulation step "
            f"{timing.sim_step_s} s"
        )

    platform0, base0, legs0 = start_configuration(trajectory, geometry)
    scales = OpticalScales.for_machine(legs0, base0, machine.scale_resolution_mm)
    spc = timing.steps_per_control_period
    card_boundary = np.array(
        [timing.is_card_boundary(k) for k in range(n_samples * spc)], dtype=np.bool_
    )
    offsets = np.array(scales.zero_offsets_mm, dtype=float)
    margin, travel = float(machine.soft_limit_margin_mm), float(machine.base_travel_mm)
    soft_low = np.concatenate([np.full(6, geometry.stroke_min_mm), offsets[6:] - travel]) + margin
    soft_high = np.concatenate([np.full(6, geometry.stroke_max_mm), offsets[6:] + travel]) - margin
    constants = (
        geometry.base_joints,
        geometry.platform_joints,
        float(geometry.stroke_min_mm),
        float(geometry.stroke_max_mm),
        np.ascontiguousarray(base0, dtype=float),
        float(machine.base_travel_mm),
        float(machine.runaway_position_mm),
        float(machine.runaway_orientation_rad),
        offsets,
        float(scales.resolution_mm),
        bool(machine.curvature_term),
        50,
        bank.ad,
        bank.bd,
        bank.cd,
        bank.dd,
        card_boundary,
        int(spc),
        float(machine.max_leg_command),
        float(machine.max_base_command),
        soft_low,
        soft_high,
        int(timing.steps_per_card_cycle),
        int(timing.card_phase_steps),
        machine.command_delay_steps,
        xy_leg_scale(machine.split),
        displacement_per_command(machine.split, machine.period_s),
        float(machine.platform_xy_band_mm),
    )
    reference = _reference_arrays(trajectory)
    gain_arrays = tuple(
        np.ascontiguousarray(getattr(gains, k), dtype=float) for k in ("kc", "ke", "kv", "kp")
    )
    state = (
        np.zeros((pop, n_axes)),
        bank.initial_state(pop),
        np.zeros((pop, n_axes)),
        np.zeros((pop, n_axes)),
        np.zeros((pop, 6)),
        np.tile(platform0, (pop, 1)),
    )
    scratch = (
        np.zeros((pop, n_axes)),
        np.zeros((pop, 6)),
        np.zeros((pop, 6)),
        np.zeros((pop, 6)),
        np.zeros((pop, 3)),
        np.zeros((pop, 3)),
        np.zeros(pop, dtype=np.int64),
        np.zeros((pop, n_axes)),
    )
    nan = np.nan
    history = (
        np.full((pop, n_samples, 6), nan),
        np.full((pop, n_samples, 6), nan),
        np.full((pop, n_samples, 2), nan),
        np.full((pop, n_samples, 3), nan),
        np.full((pop, n_samples, 3), nan),
        np.full((pop, n_samples, n_axes), nan),
        np.full((pop, n_samples, 2), nan),
        np.zeros((pop, n_samples), dtype=np.int64),
    )
    diverged_at = np.full(pop, -1, dtype=np.int64)
    reason = np.zeros(pop, dtype=np.int64)
    stops = np.zeros((pop, 2), dtype=np.int64)  # splitter stops, driver soft-limit stops

    if isinstance(allocator, fixed_allocator):
        mu = np.array(
            np.broadcast_to(allocator.mu, (pop, 2)), order="C"
        )  # a writable copy: one signature
        _run_fixed(
            n_samples,
            mu,
            constants,
            reference,
            gain_arrays,
            state,
            scratch,
            history,
            diverged_at,
            reason,
            stops,
        )
    else:
        platform_now = scratch[3]
        for n in range(n_samples):
            _sense_all(
                n,
                constants,
                reference,
                gain_arrays,
                state,
                scratch,
                platform0,
                diverged_at,
                reason,
            )
            if (diverged_at >= 0).all():
                break
            if machine.allocation_input == "command":  # Sec. 4.3 step 5: this period's Dp
                step = command_displacement(scratch[1], machine.split, machine.period_s)
                step[diverged_at >= 0] = 0.0  # a frozen member asks for nothing
            else:
                step = reference[1][n]
            mu = np.array(allocator(n, step, platform_now.copy()), dtype=float, order="C")
            if mu.shape != (pop, 2):
                raise ValueError(
                    f"the allocator returned mu of shape {mu.shape}, expected {(pop, 2)}"
                )
            _actuate_all(n, mu, constants, state, scratch, history, diverged_at, reason, stops)

    (
        tool_hist,
        platform_hist,
        base_hist,
        eps_p_hist,
        eps_o_hist,
        cmd_hist,
        mu_hist,
        fk_iter_hist,
    ) = history
    eps_p = np.linalg.norm(eps_p_hist, axis=-1)
    eps_o = np.linalg.norm(eps_o_hist, axis=-1)
    ok = diverged_at < 0
    inf = np.inf
    with np.errstate(invalid="ignore"):
        iae_p = np.where(ok, np.mean(np.where(ok[:, None], eps_p, 0.0), axis=1), inf)
        iae_o = np.where(ok, np.mean(np.where(ok[:, None], eps_o, 0.0), axis=1), inf)
        max_p = np.where(ok, np.max(np.where(ok[:, None], eps_p, 0.0), axis=1), inf)
        max_o = np.where(ok, np.max(np.where(ok[:, None], eps_o, 0.0), axis=1), inf)
    reasons = tuple(DIVERGENCE_REASONS[int(r)] for r in reason)
    return SimulationResult(
        trajectory.time_s,
        tool_hist,
        platform_hist,
        base_hist,
        eps_p_hist,
        eps_o_hist,
        cmd_hist,
        mu_hist,
        fk_iter_hist,
        iae_p,
        iae_o,
        max_p,
        max_o,
        diverged_at,
        reasons,
        stops[:, 0].copy(),
        stops[:, 1].copy(),
    )
