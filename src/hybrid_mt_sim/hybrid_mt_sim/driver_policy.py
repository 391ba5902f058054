"""The card driver's policy, ROS-free: soft limits, the realtime command window, the command
watchdog and the lockstep step check (docs/card-driver-contract.md, docs/safety.md).

``pci8134_sim`` is wiring around these (messages, parameters, timers, publishing); the unit
tests drive them with a fake clock, since every time is passed in as float seconds. The
soft-limit prediction is one compiled kernel on one machine's arrays, so the numba-compiled
closed-loop simulator can call the same function.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hybrid_mt_sim.card import CardState, CardTiming, card_submit
from hybrid_mt_sim.plants import DiscretePlantBank, plant_step

__all__ = [
    "STOPPING_STEPS",
    "SOFT_LIMIT_RATE_BOUND",
    "SOFT_LIMIT_TIME_BOUND_S",
    "CHEAP_BOUND_CLEAR",
    "soft_limit_held_steps",
    "soft_limit_outward",
    "SoftLimits",
    "CommandWindow",
    "CommandWatchdog",
    "lockstep_step_refusal",
]

#: Simulation steps the soft-limit prediction follows an axis after its command is zeroed
#: (0.4 s at 10 ms: the slowest decay of the identified axis models, at 18 rad/s, is over).
STOPPING_STEPS = 40
#: Bounds used to skip that prediction far from the limits: mm/s per command unit (the legs'
#: 0.27, X 0.18, Y 0.17, with margin) and seconds of hold plus stopping.
SOFT_LIMIT_RATE_BOUND = 0.3
SOFT_LIMIT_TIME_BOUND_S = 0.6
#: :func:`soft_limit_outward`'s answer when the cheap bound alone cleared the command.
CHEAP_BOUND_CLEAR = -1


@numba.njit(cache=True)
def soft_limit_held_steps(sim_step, steps_per_control, steps_per_card, phase_steps):
    """Simulation steps the soft-limit prediction holds a command submitted at ``sim_step``:
    up to the first card boundary at or after the next control instant (the earliest a zero
    written then can act), plus one card cycle."""
    next_instant = sim_step + steps_per_control
    boundary = phase_steps + -(-(next_instant - phase_steps) // steps_per_card) * steps_per_card
    return max(boundary - sim_step, 0) + steps_per_card


@numba.njit(cache=True)
def soft_limit_outward(
    ad,
    bd,
    cd,
    dd,
    plant_state,
    displacement_mm,
    offsets_mm,
    low_mm,
    high_mm,
    command,
    held_steps,
    outward,
):
    """Which axes of one machine must not take ``command [A]``: held ``held_steps`` simulation
    steps from ``plant_state [A, N]`` (plants.plant_step), then zero for STOPPING_STEPS, an
    axis driven outward that leaves ``[low_mm, high_mm]`` (positions = displacement +
    ``offsets_mm``). Writes ``outward [A]`` (bool) and returns how many are set, or
    CHEAP_BOUND_CLEAR when no axis is near enough a limit to need the prediction. Inputs are
    not modified."""
    n_axes = command.shape[0]
    near = False
    for a in range(n_axes):
        outward[a] = False
        now = displacement_mm[a] + offsets_mm[a]
        # Above every axis model's rate gain and hold + stopping time: the axis cannot get there.
        reach = abs(command[a]) * SOFT_LIMIT_RATE_BOUND * SOFT_LIMIT_TIME_BOUND_S
        if not (now - reach > low_mm[a] and now + reach < high_mm[a]):
            near = True
    if not near:
        return CHEAP_BOUND_CLEAR
    state = plant_state.copy()
    lo = np.empty(n_axes)
    hi = np.empty(n_axes)
    for a in range(n_axes):
        lo[a] = displacement_mm[a] + offsets_mm[a]
        hi[a] = lo[a]
    zero = np.zeros(n_axes)
    disp = np.empty(n_axes)
    for k in range(held_steps + STOPPING_STEPS):
        plant_step(ad, bd, cd, dd, state, command if k < held_steps else zero, disp)
        for a in range(n_axes):
            position = disp[a] + offsets_mm[a]
            lo[a] = min(lo[a], position)
            hi[a] = max(hi[a], position)
    count = 0
    for a in range(n_axes):
        v = command[a]
        # Only outward commands: one that brings an axis back from beyond a limit passes.
        outward[a] = (hi[a] > high_mm[a] and v > 0.0) or (lo[a] < low_mm[a] and v < 0.0)
        if outward[a]:
            count += 1
    return count


class SoftLimits:
    """The card's own soft limits, from its model of the axes: an axis takes a command only if,
    held until the earliest card boundary at which a later zero command could act and then
    followed by zero, it stays inside its stroke (legs) or travel (base, either side of where
    the scales were zeroed) less ``margin_mm``. An axis that would leave gets zero; the others
    keep theirs. ``stops`` counts the commands that had an axis zeroed."""

    def __init__(
        self,
        bank: DiscretePlantBank,
        timing: CardTiming,
        offsets_mm,
        stroke_mm: tuple[float, float],
        base_travel_mm: float,
        margin_mm: float,
    ):
        offsets = np.asarray(offsets_mm, dtype=float)
        n_legs = offsets.shape[0] - 2
        self.bank, self.timing = bank, timing
        self.offsets_mm = offsets
        self.low_mm = (
            np.concatenate([np.full(n_legs, stroke_mm[0]), offsets[n_legs:] - base_travel_mm])
            + margin_mm
        )
        self.high_mm = (
            np.concatenate([np.full(n_legs, stroke_mm[1]), offsets[n_legs:] + base_travel_mm])
            - margin_mm
        )
        self.stops = 0

    def apply(
        self,
        command: np.ndarray,
        plant_state: np.ndarray,
        displacement_mm: np.ndarray,
        sim_step: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(command with the leaving axes zeroed, their indices) for one machine: command and
        displacement ``[1, A]``, plant state ``[1, A, N]``, the command submitted at
        ``sim_step``. The command is returned as given when no axis is zeroed."""
        t = self.timing
        held = soft_limit_held_steps(
            sim_step, t.steps_per_control_period, t.steps_per_card_cycle, t.card_phase_steps
        )
        outward = np.zeros(command.shape[1], dtype=np.bool_)
        b = self.bank
        count = soft_limit_outward(
            b.ad,
            b.bd,
            b.cd,
            b.dd,
            np.ascontiguousarray(plant_state[0]),
            np.ascontiguousarray(displacement_mm[0]),
            self.offsets_mm,
            self.low_mm,
            self.high_mm,
            np.ascontiguousarray(command[0], dtype=float),
            held,
            outward,
        )
        if count <= 0:
            return command, np.zeros(0, dtype=int)
        self.stops += 1
        command = command.copy()
        command[0, outward] = 0.0
        return command, np.flatnonzero(outward)


class CommandWindow:
    """Realtime: the wall time a control instant's tick waits for the command computed from its
    readings (recognised by their stamp), and the count of commands that miss it.

    ``late``: windows closed by their deadline or by the next tick, not by their command, and
    windows whose command came after ``deadline_s`` even if the deadline's tick had not run yet
    (its thread was kept from the core: the count is by the clock, not by who runs first).
    ``overruns``: instants whose command had not come by the next instant's readings (also
    late). ``events``: the latest EVENTS_KEPT of both, (kind, time the instant opened), for a
    bench to match each against host stalls. ``latency``: the time from readings out to their
    command in, of the latest LATENCIES_KEPT instants answered (late ones too). A method
    returning True tells the caller to run the held tick now (and stop the window's timer)."""

    EVENTS_KEPT = 256
    LATENCIES_KEPT = 6000  # 120 s of a 20 ms loop (the bench's realtime window)

    def __init__(self) -> None:
        from collections import deque

        self.waiting = False  # readings out, this instant's tick held for its command
        self.answered = True  # the command of the latest instant has arrived
        self.readings_stamp: object = None
        self.opened_at_s = 0.0
        self.deadline_s = math.inf  # monotonic s the open window's command is due by
        self.late = 0
        self.overruns = 0
        self.events: deque = deque(maxlen=self.EVENTS_KEPT)
        self._latency_s = np.zeros(self.LATENCIES_KEPT)
        self.answers = 0

    def close_overdue(self) -> bool:
        """At a tick: the last instant's window is still open a whole tick later."""
        if not self.waiting:
            return False
        self.late += 1
        self.events.append(("late", self.opened_at_s))
        self.waiting = False
        return True

    def open(self, stamp: object, now_s: float = 0.0) -> None:
        """At a control instant whose readings carry ``stamp`` (sent at ``now_s``, monotonic):
        hold its tick for its command."""
        if not self.answered:  # the last instant's command missed its whole period
            self.overruns += 1
            self.events.append(("overrun", self.opened_at_s))
        self.answered = False
        self.readings_stamp = stamp
        self.opened_at_s = now_s
        self.deadline_s = math.inf  # the caller sets it once the readings are out
        self.waiting = True

    def events_text(self) -> str:
        """``kind:opened_at_s`` of the kept events, space-separated (/diagnostics)."""
        return " ".join(f"{kind}:{t:.6f}" for kind, t in self.events)

    def command(self, stamp: object, now_s: float | None = None) -> bool:
        """An accepted command stamped ``stamp`` arrived (at ``now_s``, monotonic: timed if
        given); True if it closes the open window."""
        if stamp != self.readings_stamp:
            return False
        if not self.answered and now_s is not None:
            self._latency_s[self.answers % self.LATENCIES_KEPT] = now_s - self.opened_at_s
            self.answers += 1
        self.answered = True
        if not self.waiting:
            return False
        if now_s is not None and now_s > self.deadline_s:
            self.late += 1
            self.events.append(("late", self.opened_at_s))
        self.waiting = False
        return True

    def latency_summary(self) -> dict[str, str]:
        """Readings out -> command in, ms: median, p99 and max of the kept answers
        (/diagnostics; empty before the first)."""
        if self.answers == 0:
            return {}
        kept = self._latency_s[: min(self.answers, self.LATENCIES_KEPT)] * 1e3
        return {
            "command_latency_ms_median": f"{np.median(kept):.4f}",
            "command_latency_ms_p99": f"{np.percentile(kept, 99):.4f}",
            "command_latency_ms_max": f"{kept.max():.4f}",
            "command_latencies_kept": str(kept.size),
        }

    def expired(self) -> bool:
        """The window's deadline (``command_wait_s`` after it opened) passed."""
        return self.close_overdue()


class CommandWatchdog:
    """Realtime: zero the card once no command has been accepted for ``timeout_s`` (0 disables
    it). It arms on the first accepted command (before it the card is at zero anyway) and
    re-arms on the next accepted one."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.last_accept_s: float | None = None
        self.timed_out = False
        self.timeouts = 0

    def accepted(self, now_s: float) -> None:
        self.last_accept_s = now_s
        self.timed_out = False

    def check(self, now_s: float, card: CardState) -> tuple[CardState, float | None]:
        """(card, silence in s) with a zero command written if it fires now, else (card, None)."""
        if self.timeout_s <= 0.0 or self.last_accept_s is None or self.timed_out:
            return card, None
        silent_s = now_s - self.last_accept_s
        if silent_s <= self.timeout_s:
            return card, None
        self.timed_out = True
        self.timeouts += 1
        return card_submit(card, np.zeros_like(card.pending)), silent_s


def lockstep_step_refusal(step_index: int, waiting_step: int) -> str | None:
    """Lockstep: '' for a command of the step being waited for; None for a re-send of a step
    already done (ignored silently, not a rejection); else why the command is rejected."""
    if step_index == waiting_step:
        return ""
    if step_index < waiting_step:
        return None
    return f"axis command for step {step_index} while waiting for step {waiting_step}"
