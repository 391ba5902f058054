"""Timing model of the PCI-8134 motion card between the controller and the axis plants.

What the paper gives (Chin & Chen 2007, Sec. 4.1): trajectories are sampled, and new commands
computed, every control period (20 ms); the PCI-8134 "sends impulse commands to the driving
motors every 50 ms".  What the paper does not say is what happens to commands that arrive
between two card cycles.  This module implements the following reading:

    At each card-cycle boundary (every ``card_cycle_s``, the first at ``card_phase_s``) the card
    latches the most recent command it has received and outputs it, held constant, for the whole
    cycle.  Commands that arrive between boundaries overwrite the pending one (last write wins);
    none are queued, summed or interpolated.  A command that arrives exactly at a boundary
    instant is latched at that boundary.

With the default 20 ms / 50 ms timing, commands ``c0..c5`` submitted at 0, 20, ..., 100 ms are
applied as ``c0`` over 0-50 ms, ``c2`` over 50-100 ms, ``c5`` over 100-150 ms; ``c1``, ``c3``,
``c4`` are never applied.  A latched command is less than one control period old at its boundary
(a newer one would have replaced it), and it then stays on the drives for a whole card cycle, so
the command acting on the drives is always less than ``control_period_s + card_cycle_s`` old
(at most 60 ms for 20/50 ms with aligned clocks); a command may also wait up to almost a card
cycle before it acts, or be superseded and never act.  With ``card_cycle_s == control_period_s``
(and zero phase) every command is applied immediately for exactly one control period: no added
latency.

Events at an instant that is both a control instant and a card boundary happen in this order:

1. the optical scales are read (plant output at that instant, see ``plants.DiscretePlantBank``),
2. the controller's new command is submitted to the card (:func:`card_submit`),
3. the card latches at the boundary (:func:`card_tick`),
4. the plant is advanced by one simulation step with the latched command held (ZOH).

Time bookkeeping is integer: the simulation advances in steps of ``sim_step_s`` (default: the
greatest common divisor of the two periods, 10 ms for 20/50 ms) and every instant is a step
index.  Both periods (and the phase) must be whole multiples of the step; durations are converted
once to integer nanoseconds, so no floating-point time accumulates.

All state is held in small immutable containers of arrays over ``[population, axis]``; functions
return new states and never modify their inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from .plants import DiscretePlantBank

__all__ = [
    "CardTiming",
    "CardState",
    "initial_card_state",
    "card_submit",
    "card_tick",
    "card_latch",
    "held_command_schedule",
    "advance_one_control_period",
    "simulate_axes",
    "CardDrivenAxes",
]

_NS_PER_S = 1_000_000_000


def _seconds_to_ns(value_s: float, field_name: str, allow_zero: bool = False) -> int:
    """Convert a duration in seconds to whole nanoseconds, rejecting anything else."""
    try:
        value = float(value_s)
    except (TypeError, ValueError):
        raise ValueError(f"{field_name} must be a number of seconds, got {value_s!r}") from None
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(
            f"{field_name} must be a {kind} finite number of seconds, got {value_s!r}"
        )
    ns_float = value * _NS_PER_S
    ns = round(ns_float)
    if abs(ns_float - ns) > 1e-3:
        raise ValueError(f"{field_name}={value_s!r} s is not a whole number of nanoseconds")
    return int(ns)


@dataclass(frozen=True)
class CardTiming:
    """Control period, card pulse cycle and simulation step, all in seconds.

    ``sim_step_s=None`` selects the greatest common divisor of ``control_period_s`` and
    ``card_cycle_s``.  ``card_phase_s`` is the time of the first card boundary after ``t = 0``
    (``0 <= card_phase_s < card_cycle_s``; default 0: card and controller clocks aligned).
    ``ValueError`` names the offending field if a period is not an integer multiple of the step.

    Derived integer fields: ``steps_per_control_period``, ``steps_per_card_cycle``,
    ``card_phase_steps``.
    """

    control_period_s: float = 0.020
    card_cycle_s: float = 0.050
    sim_step_s: float | None = None
    card_phase_s: float = 0.0
    steps_per_control_period: int = field(init=False)
    steps_per_card_cycle: int = field(init=False)
    card_phase_steps: int = field(init=False)

    @property
    def step_s(self) -> float:
        """``sim_step_s`` as resolved at construction (a float, never None)."""
        assert self.sim_step_s is not None
        return self.sim_step_s

    def __post_init__(self) -> None:
        control_ns = _seconds_to_ns(self.control_period_s, "control_period_s")
        card_ns = _seconds_to_ns(self.card_cycle_s, "card_cycle_s")
        phase_ns = _seconds_to_ns(self.card_phase_s, "card_phase_s", allow_zero=True)
        if self.sim_step_s is None:
            step_ns = math.gcd(control_ns, card_ns)
            object.__setattr__(self, "sim_step_s", step_ns / _NS_PER_S)
        else:
            step_ns = _seconds_to_ns(self.sim_step_s, "sim_step_s")
        for name, value_ns in (
            ("control_period_s", control_ns),
            ("card_cycle_s", card_ns),
            ("card_phase_s", phase_ns),
        ):
            if value_ns % step_ns:
                raise ValueError(
                    f"{name}={getattr(self, name)!r} s is not an integer multiple of "
                    f"sim_step_s={self.sim_step_s!r} s"
                )
        if phase_ns >= card_ns:
            raise ValueError(
                f"card_phase_s={self.card_phase_s!r} s must be smaller than "
                f"card_cycle_s={self.card_cycle_s!r} s"
            )
        object.__setattr__(self, "steps_per_control_period", control_ns // step_ns)
        object.__setattr__(self, "steps_per_card_cycle", card_ns // step_ns)
        object.__setattr__(self, "card_phase_steps", phase_ns // step_ns)

    def is_card_boundary(self, sim_step_index: int) -> bool:
        """True if the card latches a new command at the start of simulation step
        ``sim_step_index``."""
        k = sim_step_index - self.card_phase_steps
        return k >= 0 and k % self.steps_per_card_cycle == 0

    def control_start_step(self, control_index: int) -> int:
        """Simulation-step index of control instant ``control_index`` (time ``control_index *
        T``)."""
        return control_index * self.steps_per_control_period


@dataclass(frozen=True)
class CardState:
    """Card output registers, arrays of shape ``[population, axis]``.

    ``latched``: the command currently output to the drives (held until the next boundary).
    ``pending``: the most recent command received from the controller (latched at the next
    boundary).
    """

    latched: np.ndarray
    pending: np.ndarray


def initial_card_state(population: int, n_axes: int) -> CardState:
    """Card at power-up: zero command latched and pending."""
    zeros = np.zeros((int(population), int(n_axes)))
    return CardState(latched=zeros, pending=zeros.copy())


def card_submit(state: CardState, command: np.ndarray) -> CardState:
    """The controller writes ``command [population, axis]``; it replaces the pending one (last
    write wins)."""
    command = np.array(command, dtype=float)  # copy: the caller may reuse its buffer
    if command.shape != state.pending.shape:
        raise ValueError(
            f"command must have shape {state.pending.shape} [population, axis], got "
            f"{command.shape}"
        )
    return CardState(latched=state.latched, pending=command)


@numba.njit(cache=True)
def card_latch(at_boundary, latched, pending):
    """The card's latch, in place on one machine's ``[axis]`` arrays: at a card boundary the
    pending command (the newest written) becomes the applied one, held to the next boundary.
    The one implementation: :func:`card_tick` (the sim driver) and the compiled closed loop."""
    if at_boundary:
        for a in range(latched.shape[0]):
            latched[a] = pending[a]


def card_tick(
    state: CardState, timing: CardTiming, sim_step_index: int
) -> tuple[CardState, np.ndarray]:
    """Start simulation step ``sim_step_index``: latch at a card boundary, return the applied
    command.

    Returns ``(new_state, applied_command [population, axis])``; the applied command is held
    constant over the whole simulation step.
    """
    if timing.is_card_boundary(sim_step_index):
        latched = np.array(state.latched, dtype=float)  # a new state: the input is not modified
        pending = np.ascontiguousarray(state.pending, dtype=float)
        for row in range(latched.shape[0]):
            card_latch(True, latched[row], pending[row])
        state = CardState(latched=latched, pending=state.pending)
    return state, state.latched


def held_command_schedule(
    timing: CardTiming, commands: np.ndarray, initial_latched: np.ndarray | None = None
) -> np.ndarray:
    """Command applied over every simulation step, for commands given at every control instant.

    ``commands [P, n_control, A]``: ``commands[:, n]`` arrives at control instant ``n``.
    Returns ``[P, n_control * steps_per_control_period, A]``: entry ``k`` is the command held over
    simulation step ``k``, i.e. the latest command received at or before the last card boundary
    at or before step ``k`` (``initial_latched``, default zero, before the first boundary).
    Vectorised closed form of repeated :func:`card_submit` / :func:`card_tick`.
    """
    commands = np.asarray(commands, dtype=float)
    if commands.ndim != 3:
        raise ValueError(
            f"commands must have shape [population, n_control, axis], got {commands.shape}"
        )
    population, n_control, n_axes = commands.shape
    spc, spk, phase = (
        timing.steps_per_control_period,
        timing.steps_per_card_cycle,
        timing.card_phase_steps,
    )
    k = np.arange(n_control * spc)
    before_first = k < phase
    last_boundary = phase + ((k - phase) // spk) * spk  # last boundary step at or before k
    control_index = np.where(before_first, 0, last_boundary // spc)  # latest arrival <= boundary
    schedule = commands[:, control_index, :]
    if np.any(before_first):
        init = (
            np.zeros((population, n_axes))
            if initial_latched is None
            else np.asarray(initial_latched, float)
        )
        schedule[:, before_first, :] = init[:, None, :]
    return schedule


def _check_step_matches(plant_bank: DiscretePlantBank, timing: CardTiming) -> None:
    if not math.isclose(plant_bank.dt_s, timing.step_s, rel_tol=1e-12, abs_tol=0.0):
        raise ValueError(
            f"plant_bank.dt_s={plant_bank.dt_s!r} s differs from "
            f"card_timing.sim_step_s={timing.sim_step_s!r} s"
        )


def advance_one_control_period(
    plant_bank: DiscretePlantBank,
    card_timing: CardTiming,
    plant_state: np.ndarray,
    card_state: CardState,
    new_command: np.ndarray,
    control_index: int,
) -> tuple[np.ndarray, CardState, np.ndarray]:
    """Submit ``new_command`` at control instant ``control_index`` and simulate one control period.

    Call this right after reading the scales at instant ``control_index`` (whose value is the
    displacement returned by the previous call, or ``plant_bank.output`` of the initial state).
    The period covers simulation steps ``[n*s, (n+1)*s)`` with ``s = steps_per_control_period``;
    card boundaries inside it are honoured step by step.

    Returns ``(plant_state, card_state, displacement_mm [P, A])`` with the displacement at the end
    of the period, i.e. what the scales read at control instant ``control_index + 1``.
    """
    if int(control_index) != control_index or control_index < 0:
        raise ValueError(f"control_index must be a non-negative integer, got {control_index!r}")
    _check_step_matches(plant_bank, card_timing)
    card_state = card_submit(card_state, new_command)
    start = card_timing.control_start_step(int(control_index))
    displacement_mm: np.ndarray | None = None
    for sim_step in range(start, start + card_timing.steps_per_control_period):
        card_state, applied = card_tick(card_state, card_timing, sim_step)
        plant_state, displacement_mm = plant_bank.step(plant_state, applied)
    assert displacement_mm is not None  # a control period has at least one simulation step
    return plant_state, card_state, displacement_mm


def simulate_axes(
    plant_bank: DiscretePlantBank,
    card_timing: CardTiming,
    commands_per_control_period: np.ndarray,
    initial_state: np.ndarray | None = None,
    initial_card: CardState | None = None,
) -> np.ndarray:
    """Open-loop run: commands at every control instant through the card into the plants.

    ``commands_per_control_period [P, n_control, A]``; ``initial_state`` defaults to rest and
    ``initial_card`` to a zeroed card.  Returns ``displacement_mm [P, n_control + 1, A]`` where
    entry ``n`` is the scale-reading instant ``n`` (time ``n * control_period_s``), taken before
    command ``n`` is applied; entry 0 is the initial output and entry ``n_control`` the output at
    the end of the last period.
    """
    commands = np.asarray(commands_per_control_period, dtype=float)
    if commands.ndim != 3 or commands.shape[2] != plant_bank.n_axes:
        raise ValueError(
            "commands_per_control_period must have shape [population, n_control, "
            f"{plant_bank.n_axes}], "
            f"got {commands.shape}"
        )
    population, n_control, n_axes = commands.shape
    state = (
        plant_bank.initial_state(population)
        if initial_state is None
        else np.asarray(initial_state, float)
    )
    card = initial_card_state(population, n_axes) if initial_card is None else initial_card
    out = np.empty((population, n_control + 1, n_axes))
    out[:, 0] = plant_bank.output(state, card.latched)
    for n in range(n_control):
        state, card, out[:, n + 1] = advance_one_control_period(
            plant_bank, card_timing, state, card, commands[:, n], n
        )
    return out


@dataclass(frozen=True)
class CardDrivenAxes:
    """A plant bank behind a card: binds ``plant_bank`` and ``card_timing`` once.

    This is the object a closed-loop simulator or a ROS driver node steps once per control period.
    """

    plant_bank: DiscretePlantBank
    card_timing: CardTiming

    def __post_init__(self) -> None:
        _check_step_matches(self.plant_bank, self.card_timing)

    @classmethod
    def from_paper(cls, card_timing: CardTiming | None = None) -> "CardDrivenAxes":
        timing = CardTiming() if card_timing is None else card_timing
        return cls(DiscretePlantBank.from_paper(timing.step_s), timing)

    def initial(self, population: int = 1) -> tuple[np.ndarray, CardState]:
        """Rest plant state and zeroed card for ``population`` machines."""
        return self.plant_bank.initial_state(population), initial_card_state(
            population, self.plant_bank.n_axes
        )

    def advance_one_control_period(
        self,
        plant_state: np.ndarray,
        card_state: CardState,
        new_command: np.ndarray,
        time_index: int,
    ) -> tuple[np.ndarray, CardState, np.ndarray]:
        """See the module function :func:`advance_one_control_period`; ``time_index`` is the
        control index."""
        return advance_one_control_period(
            self.plant_bank, self.card_timing, plant_state, card_state, new_command, time_index
        )

    def simulate(
        self, commands_per_control_period: np.ndarray, initial_state: np.ndarray | None = None
    ) -> np.ndarray:
        """See :func:`simulate_axes`."""
        return simulate_axes(
            self.plant_bank, self.card_timing, commands_per_control_period, initial_state
        )
