"""Tests of the PCI-8134 card timing model (hybrid_mt_sim.card)."""

import numpy as np
import pytest

from hybrid_mt_sim.card import (
    CardDrivenAxes,
    CardState,
    CardTiming,
    advance_one_control_period,
    card_submit,
    card_tick,
    held_command_schedule,
    initial_card_state,
    simulate_axes,
)
from hybrid_mt_sim.plants import DiscretePlantBank

N_AXES = 8


class RecordingPlant:
    """Stand-in plant bank that records the command applied over every simulation step."""

    def __init__(self, dt_s, n_axes=N_AXES):
        self.dt_s = dt_s
        self.n_axes = n_axes
        self.applied = []

    def step(self, state, command):
        self.applied.append(np.array(command))
        return state, np.zeros_like(command)


def numbered_commands(n_control, population=1, n_axes=N_AXES):
    """Command c_n = (n + 1) * [1, 2, ..., n_axes] (+ 1000 * member): easy to identify."""
    n = np.arange(n_control)[None, :, None] + 1.0
    axes = np.arange(1, n_axes + 1)[None, None, :]
    members = 1000.0 * np.arange(population)[:, None, None]
    return n * axes + members


def applied_indices(applied, commands):
    """Map each recorded applied command back to its control index n (or -1 for the zero
    command)."""
    out = []
    for u in applied:
        if np.all(u == 0):
            out.append(-1)
            continue
        hits = [n for n in range(commands.shape[1]) if np.array_equal(u, commands[:, n])]
        assert len(hits) == 1
        out.append(hits[0])
    return out


def record_applied(timing, commands):
    plant = RecordingPlant(timing.sim_step_s, commands.shape[2])
    card = initial_card_state(commands.shape[0], commands.shape[2])
    state = np.zeros((commands.shape[0], commands.shape[2], 1))
    for n in range(commands.shape[1]):
        state, card, _ = advance_one_control_period(plant, timing, state, card, commands[:, n], n)
    return plant.applied


def test_default_timing():
    t = CardTiming()
    assert (t.control_period_s, t.card_cycle_s, t.sim_step_s, t.card_phase_s) == (
        0.02,
        0.05,
        0.01,
        0.0,
    )
    assert (t.steps_per_control_period, t.steps_per_card_cycle, t.card_phase_steps) == (2, 5, 0)
    assert [k for k in range(16) if t.is_card_boundary(k)] == [0, 5, 10, 15]


def test_20ms_commands_50ms_card_cycle_explicit_schedule():
    """c0@0, c1@20, c2@40, c3@60, c4@80, c5@100, c6@120, c7@140 ms.

    Card latches at 0, 50, 100, 150 ms the latest command received at or before the boundary:
    c0 over 0-50, c2 over 50-100, c5 over 100-150, c7 from 150.  c1, c3, c4, c6 never act.
    """
    timing = CardTiming(control_period_s=0.020, card_cycle_s=0.050)
    commands = numbered_commands(8)  # 8 control periods = 160 ms = 16 sim steps of 10 ms
    expected = [0] * 5 + [2] * 5 + [5] * 5 + [7] * 1  # one entry per 10 ms sub-step
    applied = record_applied(timing, commands)
    assert applied_indices(applied, commands) == expected
    schedule = held_command_schedule(timing, commands)
    assert applied_indices(list(schedule.transpose(1, 0, 2)), commands) == expected


def test_card_cycle_equal_to_control_period_has_no_latency():
    for timing in (CardTiming(0.020, 0.020), CardTiming(0.020, 0.020, sim_step_s=0.010)):
        spc = timing.steps_per_control_period
        commands = numbered_commands(6)
        expected = [n for n in range(6) for _ in range(spc)]
        assert applied_indices(record_applied(timing, commands), commands) == expected

        bank = DiscretePlantBank.from_paper(timing.sim_step_s)
        rng = np.random.default_rng(5)
        u = rng.uniform(-1, 1, size=(2, 25, N_AXES))
        y = simulate_axes(bank, timing, u)
        _, y_direct = bank.run(bank.initial_state(2), np.repeat(u, spc, axis=1))
        assert np.array_equal(y[:, 1:], y_direct[:, spc - 1 :: spc])


def test_card_phase_offset():
    timing = CardTiming(0.020, 0.050, card_phase_s=0.010)  # boundaries at 10, 60, 110 ms
    commands = numbered_commands(6)
    # step 0 (0-10 ms): power-up zero; 10-60: c0 (@0); 60-110: c3 (@60, arrives at the boundary);
    # 110-120: c5 (@100)
    expected = [-1] + [0] * 5 + [3] * 5 + [5]
    assert applied_indices(record_applied(timing, commands), commands) == expected


@pytest.mark.parametrize(
    "periods",
    [
        (0.020, 0.050, None, 0.0),
        (0.020, 0.020, None, 0.0),
        (0.010, 0.030, None, 0.0),
        (0.030, 0.020, None, 0.0),
        (0.020, 0.050, 0.005, 0.015),
        (0.020, 0.050, None, 0.040),
        (0.050, 0.020, None, 0.010),
    ],
)
def test_closed_form_schedule_equals_stepwise_card(periods):
    control_s, card_s, step_s, phase_s = periods
    timing = CardTiming(control_s, card_s, step_s, phase_s)
    commands = numbered_commands(23, population=3)
    recorded = np.stack(record_applied(timing, commands), axis=1)
    assert np.array_equal(recorded, held_command_schedule(timing, commands))


def test_simulate_axes_equals_plant_run_on_held_schedule():
    timing = CardTiming()
    bank = DiscretePlantBank.from_paper(timing.sim_step_s)
    rng = np.random.default_rng(11)
    commands = rng.uniform(-1, 1, size=(4, 40, N_AXES))
    y = simulate_axes(bank, timing, commands)
    assert y.shape == (4, 41, N_AXES)
    assert np.all(y[:, 0] == 0.0)
    _, y_steps = bank.run(bank.initial_state(4), held_command_schedule(timing, commands))
    spc = timing.steps_per_control_period
    assert np.array_equal(y[:, 1:], y_steps[:, spc - 1 :: spc])


def test_population_members_equal_single_runs_through_card():
    axes = CardDrivenAxes.from_paper()
    rng = np.random.default_rng(2)
    commands = rng.uniform(-1, 1, size=(5, 30, N_AXES))
    y_batch = axes.simulate(commands)
    for p in range(5):
        assert np.array_equal(axes.simulate(commands[p : p + 1])[0], y_batch[p])


def test_advance_does_not_modify_inputs_and_copies_command():
    axes = CardDrivenAxes.from_paper()
    plant, card = axes.initial(2)
    command = np.ones((2, N_AXES))
    plant, card, _ = axes.advance_one_control_period(plant, card, command, 0)
    plant_copy, latched_copy, pending_copy = plant.copy(), card.latched.copy(), card.pending.copy()
    buffer = command * 3.0
    plant2, card2, y = axes.advance_one_control_period(plant, card, buffer, 1)
    buffer[:] = -7.0  # caller reuses its buffer
    assert np.all(card2.pending == 3.0)
    assert np.array_equal(plant, plant_copy)
    assert np.array_equal(card.latched, latched_copy) and np.array_equal(
        card.pending, pending_copy
    )
    assert y.shape == (2, N_AXES)


def test_submit_and_tick_last_write_wins():
    timing = CardTiming()
    state = initial_card_state(1, 2)
    state = card_submit(state, [[1.0, 1.0]])
    state = card_submit(state, [[2.0, 2.0]])
    state, applied = card_tick(state, timing, 1)  # not a boundary: still the power-up zero
    assert np.all(applied == 0.0)
    state, applied = card_tick(state, timing, 5)  # boundary: latest write, not a sum/queue
    assert np.all(applied == 2.0)
    assert isinstance(state, CardState)
    with pytest.raises(ValueError, match="command"):
        card_submit(state, np.zeros((2, 2)))


def test_integer_time_bookkeeping():
    # float noise in the periods is absorbed by the conversion to whole nanoseconds
    t = CardTiming(control_period_s=0.1 + 0.2 - 0.28, card_cycle_s=0.05)
    assert (t.steps_per_control_period, t.steps_per_card_cycle) == (2, 5)
    # far into a run boundaries are still exact (no accumulated float time)
    n = 10**9
    assert t.is_card_boundary(t.control_start_step(5 * n))  # 5n * 20 ms is a multiple of 50 ms
    assert not t.is_card_boundary(t.control_start_step(5 * n + 1))
    assert CardTiming(0.02, 0.03).sim_step_s == 0.01
    assert CardTiming(0.004, 0.05).sim_step_s == 0.002


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(sim_step_s=0.015), "control_period_s"),
        (dict(sim_step_s=0.020), "card_cycle_s"),
        (dict(sim_step_s=0.003), "control_period_s"),
        (dict(control_period_s=0.0), "control_period_s"),
        (dict(control_period_s=-0.02), "control_period_s"),
        (dict(card_cycle_s=float("nan")), "card_cycle_s"),
        (dict(card_cycle_s="fast"), "card_cycle_s"),
        (dict(sim_step_s=0.0), "sim_step_s"),
        (dict(card_phase_s=0.005), "card_phase_s"),
        (dict(card_phase_s=0.05), "card_phase_s"),
        (dict(card_phase_s=-0.01), "card_phase_s"),
        (dict(control_period_s=0.02 + 1e-10), "control_period_s"),
    ],
)
def test_invalid_timing_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CardTiming(**kwargs)


def test_plant_step_must_match_card_step():
    bank = DiscretePlantBank.from_paper(0.005)
    with pytest.raises(ValueError, match="plant_bank.dt_s"):
        simulate_axes(bank, CardTiming(), np.zeros((1, 3, N_AXES)))
    with pytest.raises(ValueError, match="plant_bank.dt_s"):
        CardDrivenAxes(bank, CardTiming())
    with pytest.raises(ValueError, match="control_index"):
        advance_one_control_period(
            DiscretePlantBank.from_paper(0.01),
            CardTiming(),
            np.zeros((1, 8, 4)),
            initial_card_state(1, 8),
            np.zeros((1, 8)),
            -1,
        )
