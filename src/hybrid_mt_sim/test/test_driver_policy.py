"""Unit tests of the card driver's policy (hybrid_mt_sim.driver_policy), without ROS or DDS."""

import numpy as np
import pytest

from hybrid_mt_sim.card import CardTiming, card_submit, card_tick, initial_card_state
from hybrid_mt_sim.driver_policy import (
    CHEAP_BOUND_CLEAR,
    SOFT_LIMIT_RATE_BOUND,
    SOFT_LIMIT_TIME_BOUND_S,
    STOPPING_STEPS,
    CommandWatchdog,
    CommandWindow,
    SoftLimits,
    lockstep_step_refusal,
    soft_limit_held_steps,
    soft_limit_outward,
)
from hybrid_mt_sim.plants import DiscretePlantBank

STROKE = (258.0, 308.0)
TRAVEL, MARGIN = 100.0, 0.5
TIMING = CardTiming(control_period_s=0.02, card_cycle_s=0.05)
BANK = DiscretePlantBank.from_paper(TIMING.sim_step_s)
# Legs at mid-stroke (283 mm), the base zeroed at its start (travel either side of 0).
OFFSETS = np.array([283.0] * 6 + [0.0, 0.0])


def limits(offsets=OFFSETS, timing=TIMING):
    return SoftLimits(BANK, timing, offsets, STROKE, TRAVEL, MARGIN)


def numpy_soft_limited(limit, command, state, displacement, sim_step, timing=TIMING):
    """The node's soft limit as it was written before driver_policy (numpy, bank.step): the
    reference the compiled kernel must equal."""
    now = displacement[0] + limit.offsets_mm
    reach = np.abs(command[0]) * SOFT_LIMIT_RATE_BOUND * SOFT_LIMIT_TIME_BOUND_S
    if np.all((now - reach > limit.low_mm) & (now + reach < limit.high_mm)):
        return command
    spc, spk, phase = (
        timing.steps_per_control_period,
        timing.steps_per_card_cycle,
        timing.card_phase_steps,
    )
    next_instant = sim_step + spc
    boundary = phase + -(-(next_instant - phase) // spk) * spk
    held_steps = max(boundary - sim_step, 0) + spk
    lo = hi = now
    zero = np.zeros_like(command)
    for k in range(held_steps + STOPPING_STEPS):
        state, disp = BANK.step(state, command if k < held_steps else zero)
        position = disp[0] + limit.offsets_mm
        lo, hi = np.minimum(lo, position), np.maximum(hi, position)
    outward = ((hi > limit.high_mm) & (command[0] > 0)) | ((lo < limit.low_mm) & (command[0] < 0))
    command = command.copy()
    command[0, outward] = 0.0
    return command


def moving_state(command, periods):
    """(plant state, displacement) after ``periods`` control periods of ``command`` via the
    card, as the node runs it."""
    state, disp = BANK.initial_state(1), np.zeros((1, BANK.n_axes))
    card, step = card_submit(initial_card_state(1, BANK.n_axes), command), 0
    for _ in range(periods * TIMING.steps_per_control_period):
        card, applied = card_tick(card, TIMING, step)
        state, disp = BANK.step(state, applied)
        step += 1
    return state, disp, step


def test_limits_are_the_stroke_and_the_travel_less_the_margin():
    limit = limits(OFFSETS + np.array([0.0] * 6 + [10.0, -20.0]))
    np.testing.assert_array_equal(limit.low_mm, [258.5] * 6 + [-89.5, -119.5])
    np.testing.assert_array_equal(limit.high_mm, [307.5] * 6 + [109.5, 79.5])


def test_far_from_the_limits_the_cheap_bound_passes_without_simulation():
    limit = limits()
    command = np.array([[100.0, -100.0, 50.0, 0.0, 20.0, -20.0, 300.0, -300.0]])
    # A state no plant could reach: a simulation would carry every axis far out.
    state = np.full((1, BANK.n_axes, BANK.state_size), 1e6)
    out, stopped = limit.apply(command, state, np.zeros((1, BANK.n_axes)), 0)
    assert out is command and stopped.size == 0 and limit.stops == 0
    flags = np.ones(BANK.n_axes, dtype=np.bool_)
    code = soft_limit_outward(
        BANK.ad,
        BANK.bd,
        BANK.cd,
        BANK.dd,
        state[0],
        np.zeros(8),
        OFFSETS,
        limit.low_mm,
        limit.high_mm,
        command[0],
        10,
        flags,
    )
    assert code == CHEAP_BOUND_CLEAR and not flags.any()


def test_only_the_outward_axes_that_would_leave_are_zeroed():
    # Leg 1 just below its upper end, leg 2 just above its lower one (the scales' offsets put
    # them there); base x driven out to within a few mm of its travel.
    offsets = OFFSETS.copy()
    offsets[0], offsets[1] = 306.0, 260.0
    limit = limits(offsets)
    drive = np.zeros((1, 8))
    drive[0, 6] = 300.0
    state, disp, step = moving_state(drive, 90)
    assert 90.0 < disp[0, 6] < 99.0
    command = np.array([[300.0, -300.0, 300.0, -300.0, 0.0, 0.0, 300.0, 300.0]])
    out, stopped = limit.apply(command, state, disp, step)
    assert stopped.tolist() == [0, 1, 6]
    np.testing.assert_array_equal(out, [[0.0, 0.0, 300.0, -300.0, 0.0, 0.0, 0.0, 300.0]])
    assert limit.stops == 1
    assert command[0, 0] == 300.0  # the caller's array is not changed
    # Base x held back from its travel: taking zero there is no stop.
    out, stopped = limit.apply(out, state, disp, step)
    assert stopped.size == 0 and limit.stops == 1


def test_inward_commands_pass_even_beyond_a_limit():
    offsets = OFFSETS.copy()
    offsets[0], offsets[1] = 308.2, 257.8  # past both ends (less the margin)
    limit = limits(offsets)
    command = np.array([[-300.0, 300.0, 0.0, 0.0, 0.0, 0.0, -300.0, 300.0]])
    out, stopped = limit.apply(command, BANK.initial_state(1), np.zeros((1, 8)), 0)
    assert stopped.size == 0 and out is command and limit.stops == 0


@pytest.mark.parametrize("phase_s", [0.0, 0.01, 0.04])
def test_the_kernel_equals_the_numpy_prediction(phase_s):
    timing = CardTiming(control_period_s=0.02, card_cycle_s=0.05, card_phase_s=phase_s)
    rng = np.random.default_rng(7)
    zeroed = 0
    for trial in range(40):
        limit = limits(timing=timing)
        drive = rng.uniform(-300.0, 300.0, (1, 8))
        state, disp, step = moving_state(drive, int(rng.integers(0, 40)))
        disp = disp + np.concatenate([rng.uniform(-26.0, 26.0, 6), rng.uniform(-102, 102, 2)])
        command = rng.uniform(-300.0, 300.0, (1, 8))
        step += int(rng.integers(0, 5))
        expected = numpy_soft_limited(limit, command, state, disp, step, timing)
        out, stopped = limit.apply(command, state, disp, step)
        np.testing.assert_array_equal(out, expected)
        zeroed += stopped.size
    assert zeroed > 0  # the comparison covered commands the limit stops


def test_held_steps_reach_the_boundary_after_the_next_instant_and_its_cycle():
    def reference(sim_step, spc, spk, phase):
        next_instant = sim_step + spc
        boundary = phase + -(-(next_instant - phase) // spk) * spk
        return max(boundary - sim_step, 0) + spk

    # 20 ms / 50 ms at 10 ms: submitted at 0 ms, to the boundary at 50 ms and a cycle more;
    # submitted at 40 ms, to the boundary at 100 ms (the first after 60 ms) and a cycle more.
    assert soft_limit_held_steps(0, 2, 5, 0) == 10
    assert soft_limit_held_steps(4, 2, 5, 0) == 11
    for sim_step in range(0, 30):
        for spc, spk, phase in ((2, 5, 0), (2, 5, 4), (2, 2, 0), (1, 3, 2), (3, 7, 6)):
            assert soft_limit_held_steps(sim_step, spc, spk, phase) == reference(
                sim_step, spc, spk, phase
            )


def test_a_command_on_time_closes_the_window_and_is_not_late():
    window = CommandWindow()
    window.open((1, 0))
    assert window.waiting
    assert window.command((1, 0))  # run the held tick now
    assert not window.waiting and not window.expired() and not window.close_overdue()
    window.open((1, 20))
    assert window.command((1, 20))
    assert (window.late, window.overruns) == (0, 0)


def test_a_command_of_another_instant_does_not_close_the_window():
    window = CommandWindow()
    window.open((1, 0))
    assert not window.command((0, 980))
    assert window.waiting


def test_a_window_that_expires_counts_late_and_its_later_command_is_no_overrun():
    window = CommandWindow()
    window.open((1, 0))
    assert window.expired()  # the deadline ran the tick
    assert not window.expired()  # once
    assert not window.command((1, 0))  # taken, but the tick already ran
    window.open((1, 20))
    assert (window.late, window.overruns) == (1, 0)


def test_a_window_open_a_whole_tick_later_is_late():
    window = CommandWindow()
    window.open((1, 0))
    assert window.close_overdue()
    assert window.late == 1 and not window.waiting


def test_an_instant_without_its_command_by_the_next_instant_is_an_overrun():
    window = CommandWindow()
    window.open((1, 0))
    assert window.expired()
    window.open((1, 20))  # no command for (1, 0)
    assert (window.late, window.overruns) == (1, 1)
    assert window.command((1, 20))
    window.open((1, 40))
    assert (window.late, window.overruns) == (1, 1)


def test_the_window_times_readings_to_command_once_per_instant_late_ones_too():
    window = CommandWindow()
    assert window.latency_summary() == {}
    for k, (delay_s, resent) in enumerate(((0.002, False), (0.004, True), (0.012, False))):
        opened = 10.0 + 0.02 * k
        window.open((1, k), opened)
        if delay_s > 0.008:
            assert window.expired()  # late: still timed when it comes
        window.command((1, k), opened + delay_s)
        if resent:  # a re-send of the same instant is not a second answer
            window.command((1, k), opened + 0.019)
    window.open((1, 9), 11.0)
    window.command((0, 0), 11.001)  # another instant's: not this one's answer
    summary = window.latency_summary()
    assert summary["command_latencies_kept"] == "3"
    assert float(summary["command_latency_ms_median"]) == pytest.approx(4.0, abs=1e-6)
    assert float(summary["command_latency_ms_max"]) == pytest.approx(12.0, abs=1e-6)


def test_the_watchdog_writes_zero_once_and_rearms_on_the_next_accepted_command():
    dog = CommandWatchdog(0.2)
    card = card_submit(initial_card_state(1, 8), np.full((1, 8), 5.0))
    card, silent = dog.check(10.0, card)
    assert silent is None  # not armed before the first accepted command
    dog.accepted(10.0)
    card, silent = dog.check(10.2, card)
    assert silent is None and not dog.timed_out  # at the timeout exactly: not yet
    card, silent = dog.check(10.25, card)
    assert silent == pytest.approx(0.25) and dog.timed_out and dog.timeouts == 1
    np.testing.assert_array_equal(card.pending, np.zeros((1, 8)))
    card = card_submit(card, np.full((1, 8), 3.0))  # something else writes: left alone
    card, silent = dog.check(11.0, card)
    assert silent is None and dog.timeouts == 1 and card.pending[0, 0] == 3.0
    dog.accepted(12.0)
    assert not dog.timed_out
    card, silent = dog.check(12.1, card)
    assert silent is None
    card, silent = dog.check(12.3, card)
    assert silent == pytest.approx(0.3) and dog.timeouts == 2 and not card.pending.any()


def test_a_zero_timeout_disables_the_watchdog():
    dog = CommandWatchdog(0.0)
    dog.accepted(0.0)
    card = initial_card_state(1, 8)
    assert dog.check(1e6, card) == (card, None)


def test_lockstep_step_check():
    assert lockstep_step_refusal(5, 5) == ""
    assert lockstep_step_refusal(4, 5) is None  # a re-send: ignored, not rejected
    assert lockstep_step_refusal(6, 5) == "axis command for step 6 while waiting for step 5"


def test_late_and_overrun_events_keep_the_time_their_instant_opened():
    window = CommandWindow()
    window.open((1, 0), 100.0)
    assert window.expired()  # late
    window.open((1, 20), 100.02)  # the first one's command never came: an overrun too
    window.open((1, 40), 100.04)
    assert list(window.events) == [("late", 100.0), ("overrun", 100.0), ("overrun", 100.02)]
    assert window.events_text() == "late:100.000000 overrun:100.000000 overrun:100.020000"
    for k in range(1000):
        window.open((2, k), 200.0 + k)
    assert len(window.events) == CommandWindow.EVENTS_KEPT


def test_a_command_after_the_deadline_is_late_even_before_the_deadline_tick_ran():
    """The deadline's tick may not have run (its thread kept from the core): the clock decides."""
    window = CommandWindow()
    window.open((1, 0), now_s=10.0)
    window.deadline_s = 10.008
    assert window.command((1, 0), now_s=10.0081)  # closes the window: run the held tick now
    assert (window.late, window.overruns) == (1, 0)
    assert not window.expired()  # counted once
    window.open((1, 20), now_s=10.02)
    window.deadline_s = 10.028
    assert window.command((1, 20), now_s=10.0279)
    assert window.late == 1
