"""The conformance suite's checks: each one's mode, name, what it checks and how it gets its
driver, in the order they run (CHECKS), and the choice of them by --check."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable, Sequence, TextIO

from hybrid_mt_sim.conformance import (
    DriverSession,
)
from hybrid_mt_sim.conformance_common import (
    UsageError,
)
from hybrid_mt_sim.conformance_lockstep import (
    lockstep_clock_starts_at_zero_and_advances_one_period_per_accepted_command,
    lockstep_command_moves_axes_after_the_card_latency,
    lockstep_joint_states_names_order_and_units,
    lockstep_rejects_bad_commands_and_ignores_old_ones_without_advancing,
    lockstep_resends_the_waiting_instant_without_advancing,
    lockstep_starts_where_the_start_parameters_say,
    lockstep_topic_types_and_qos,
)
from hybrid_mt_sim.conformance_realtime import (
    realtime_a_stop_command_stops_the_axes,
    realtime_commands_move_the_axes,
    realtime_joint_states_names_order_and_units,
    realtime_publishes_readings_every_control_period,
    realtime_topic_types_and_qos,
    realtime_zeroes_the_command_when_commands_stop,
)
from hybrid_mt_sim.conformance_shared import (
    check_declares_the_contract_parameters,
)

SHARED, OWN_DRIVER, ON_EXIT = "shared", "own driver", "on exit"


@dataclass(frozen=True)
class Check:
    """One check: ``run`` on a started session. ``driver`` says which session it gets: the
    mode's shared one, a fresh one of its own, or (ON_EXIT) it judges the shared one's exit."""

    mode: str
    name: str
    what: str
    run: Callable[[DriverSession], None] | None
    driver: str = SHARED

    @property
    def label(self) -> str:
        return f"{self.mode}/{self.name}"


def _checks() -> tuple[Check, ...]:
    lock = "lockstep"
    real = "realtime"
    return (
        Check(lock, "declares_the_contract_parameters",
              "the 6 contract parameters read back, clock_mode as started, positive doubles "
              "(and card_cycle_s as --expect-card-cycle-s)",
              check_declares_the_contract_parameters),
        Check(lock, "joint_states_names_order_and_units",
              "JOINT_NAMES in order, 8 positions, metres, whole scale counts",
              lockstep_joint_states_names_order_and_units),
        Check(lock, "starts_where_the_start_parameters_say",
              "the first readings (instant 0) are --expect-start-mm to the count",
              lockstep_starts_where_the_start_parameters_say),
        Check(lock, "clock_starts_at_zero_and_advances_one_period_per_accepted_command",
              "/clock from 0, +T per accepted command, never without one; stamps = /clock; a "
              "use_sim_time node follows",
              lockstep_clock_starts_at_zero_and_advances_one_period_per_accepted_command),
        Check(lock, "resends_the_waiting_instant_without_advancing",
              "instant n re-sent (same clock, same readings) at least twice a second",
              lockstep_resends_the_waiting_instant_without_advancing),
        Check(lock, "rejects_bad_commands_and_ignores_old_ones_without_advancing",
              "future step, NaN, inf, |command| > max_command rejected and counted (WARN); an "
              "old step ignored, not counted; no advance; a right command works after",
              lockstep_rejects_bad_commands_and_ignores_old_ones_without_advancing),
        Check(lock, "topic_types_and_qos",
              "types and QoS of readings, commands, /clock, /diagnostics; loop and observer "
              "receive",
              lockstep_topic_types_and_qos),
        Check(lock, "command_moves_axes_after_the_card_latency",
              "motion shows exactly at instant floor(b / T) + 1 (b the first card boundary), "
              "in the commanded direction per axis, no axis permutation",
              lockstep_command_moves_axes_after_the_card_latency),
        Check(lock, "exits_cleanly_on_sigint",
              "exit status 0 on SIGINT (how the runner stops a graph)", None, ON_EXIT),
        Check(real, "declares_the_contract_parameters",
              "as in lockstep, clock_mode realtime", check_declares_the_contract_parameters),
        Check(real, "joint_states_names_order_and_units", "as in lockstep",
              realtime_joint_states_names_order_and_units),
        Check(real, "topic_types_and_qos", "as in lockstep, and no /clock",
              realtime_topic_types_and_qos),
        Check(real, "publishes_readings_every_control_period",
              "mean rate 0.8..1.2 x 1/T over 2 s, no gap >= 200 ms, stamps in system time",
              realtime_publishes_readings_every_control_period),
        Check(real, "commands_move_the_axes",
              "0.5 s of commands move every axis its way (> 50 counts); a NaN and an "
              "over-max_command one among them keep the previous command",
              realtime_commands_move_the_axes),
        Check(real, "exits_cleanly_on_sigint", "as in lockstep", None, ON_EXIT),
        Check(real, "zeroes_the_command_when_commands_stop",
              "watchdog: after command_timeout_s without commands the axes stop (rate < 1/4 of "
              "the commanded one) and command_timeouts counts it (own driver)",
              realtime_zeroes_the_command_when_commands_stop, OWN_DRIVER),
        Check(real, "a_stop_command_stops_the_axes",
              "stop commands (all zero, stop true) stop the axes and are accepted, not "
              "rejected (own driver)",
              realtime_a_stop_command_stops_the_axes, OWN_DRIVER),
    )  # fmt: skip


#: Every check, in the order they run.
CHECKS = _checks()


def list_checks(out: TextIO = sys.stdout) -> None:
    for check in CHECKS:
        print(f"{check.label}: {check.what}", file=out)


def select_checks(modes: Sequence[str], names: Sequence[str]) -> list[Check]:
    """The checks of ``modes`` named by ``names`` (NAME or MODE/NAME; none: all of them)."""
    known = {c.name for c in CHECKS} | {c.label for c in CHECKS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UsageError(f"--check {unknown[0]!r}: no such check (see --list-checks)")
    chosen = [
        c for c in CHECKS if c.mode in modes and (not names or c.name in names or c.label in names)
    ]
    if not chosen:
        raise UsageError(
            f"--check {' '.join(names)}: none of these checks is in {'/'.join(modes)}"
        )
    return chosen
