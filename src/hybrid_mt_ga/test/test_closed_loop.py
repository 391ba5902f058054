"""The population-wide closed-loop simulator against the one-gain-set simulator, and its guards."""

from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.control_law import LEVEL_CCS, Gains
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate

MACHINE = MachineModel()
SHORT_THREE = paper_trajectory("three", duration_s=2.0)


def stable_gains(pop, rng):
    """Random gain sets inside a region this model tracks stably (measured: see docs/tuning.md)."""
    kc = rng.uniform(0.2, 1.5, (pop, 6))
    ke = rng.uniform(0.0, 40.0, (pop, 6))
    kv = rng.uniform(100.0, 300.0, (pop, 6))
    kc[:, 5] = ke[:, 5] = kv[:, 5] = 0.0
    return Gains(kc, ke, kv)


def test_population_equals_one_gain_set_at_a_time():
    rng = np.random.default_rng(5)
    gains = stable_gains(6, rng)
    batch = simulate(SHORT_THREE, gains, MACHINE)
    assert (batch.diverged_at < 0).all()
    for k in range(6):
        one = simulate(SHORT_THREE, gains.member(k), MACHINE)
        for field in (
            "tool_pose",
            "position_contour_error",
            "orientation_contour_error",
            "axis_command",
        ):
            np.testing.assert_allclose(
                getattr(batch, field)[k], getattr(one, field)[0], rtol=0, atol=1e-12, err_msg=field
            )
        assert abs(batch.iae_position[k] - one.iae_position[0]) <= 1e-12
        assert abs(batch.er_max_orientation[k] - one.er_max_orientation[0]) <= 1e-12


def test_zeroing_kv_turns_ccpm_into_ccs_exactly():
    rng = np.random.default_rng(6)
    ccpm = stable_gains(3, rng)
    zero_kv = simulate(SHORT_THREE, Gains(ccpm.kc, ccpm.ke, np.zeros_like(ccpm.kv)), MACHINE)
    ccs = simulate(SHORT_THREE, ccpm.at_level(LEVEL_CCS), MACHINE)
    np.testing.assert_array_equal(zero_kv.tool_pose, ccs.tool_pose)
    np.testing.assert_array_equal(zero_kv.iae_position, ccs.iae_position)


def test_kp_acts_in_the_closed_loop_and_kp_zero_is_the_papers_law_bit_for_bit():
    rng = np.random.default_rng(9)
    gains = stable_gains(3, rng)
    kp = rng.uniform(0.5, 3.0, (3, 6))
    kp[:, 5] = 0.0
    with_kp = simulate(SHORT_THREE, Gains(gains.kc, gains.ke, gains.kv, kp), MACHINE)
    paper = simulate(SHORT_THREE, gains, MACHINE)
    assert (with_kp.diverged_at < 0).all() and np.isfinite(with_kp.iae_position).all()
    assert not np.array_equal(with_kp.axis_command, paper.axis_command)
    zero_kp = simulate(SHORT_THREE, Gains(gains.kc, gains.ke, gains.kv, np.zeros((3, 6))), MACHINE)
    for field in ("tool_pose", "axis_command", "iae_position", "er_max_orientation"):
        np.testing.assert_array_equal(getattr(zero_kp, field), getattr(paper, field))
    # One gain set with Kp runs as its member of the population.
    one = simulate(SHORT_THREE, Gains(gains.kc, gains.ke, gains.kv, kp).member(1), MACHINE)
    np.testing.assert_allclose(one.tool_pose[0], with_kp.tool_pose[1], rtol=0, atol=1e-12)


def test_a_diverging_member_gets_infinite_indices_and_is_frozen_without_exception():
    rng = np.random.default_rng(7)
    gains = stable_gains(3, rng)
    kc = gains.kc.copy()
    kc[1] = 60.0  # far beyond the stability limit of the accumulated-error loop
    # Without the splitter's limits, which would turn its growing commands into stops.
    unlimited = MachineModel(max_leg_command=1e12, max_base_command=1e12)
    result = simulate(SHORT_THREE, Gains(kc, gains.ke, gains.kv), unlimited)
    assert result.diverged_at[1] > 0 and result.reason[1]
    assert np.isinf(result.iae_position[1]) and np.isinf(result.er_max_orientation[1])
    assert np.isnan(result.tool_pose[1, result.diverged_at[1] :]).all()
    # The other members are unaffected by the diverging one.
    alone = simulate(
        SHORT_THREE, Gains(gains.kc[[0, 2]], gains.ke[[0, 2]], gains.kv[[0, 2]]), unlimited
    )
    np.testing.assert_allclose(result.iae_position[[0, 2]], alone.iae_position, rtol=0, atol=1e-12)


def test_the_splitters_limits_turn_a_period_into_a_stop_as_in_the_graph():
    rng = np.random.default_rng(7)
    gains = stable_gains(3, rng)
    kc = gains.kc.copy()
    kc[1] = 60.0
    result = simulate(SHORT_THREE, Gains(kc, gains.ke, gains.kv), MACHINE)
    assert result.stop_commands[1] > 0 and list(result.stop_commands[[0, 2]]) == [0, 0]
    stopped = np.flatnonzero(
        ~np.any(result.axis_command[1], axis=-1) & np.isfinite(result.axis_command[1, :, 0])
    )
    assert len(stopped) >= result.stop_commands[1]  # a stop is every axis at zero
    # A stop never exceeds a limit; every period sent is within the machine's limits.
    sent = result.axis_command[1][np.isfinite(result.axis_command[1, :, 0])]
    assert np.abs(sent[:, :6]).max() <= MACHINE.max_leg_command
    assert np.abs(sent[:, 6:]).max() <= MACHINE.max_base_command


def test_all_members_diverging_ends_the_run_early():
    gains = Gains(np.full((2, 6), 60.0), np.zeros((2, 6)), np.zeros((2, 6)))
    result = simulate(
        SHORT_THREE, gains, MachineModel(max_leg_command=1e12, max_base_command=1e12)
    )
    assert (result.diverged_at > 0).all() and (
        result.diverged_at < SHORT_THREE.n_samples - 1
    ).all()
    assert np.isinf(result.iae_position).all()


def test_start_is_on_the_reference_and_readings_are_quantised():
    rng = np.random.default_rng(8)
    result = simulate(SHORT_THREE, stable_gains(1, rng).member(0), MACHINE)
    # The start readings are already quantised to 1 um, so FK recovers the start within that.
    np.testing.assert_allclose(result.tool_pose[0, 0], SHORT_THREE.pose[0], atol=1e-3)
    base_counts = result.base_xy[0] / 1e-3
    np.testing.assert_allclose(base_counts, np.rint(base_counts), atol=1e-6)


def test_card_latency_is_visible_in_the_response():
    # With the card cycle equal to the control period the loop reacts sooner: a different run.
    from hybrid_mt_sim.card import CardTiming

    fast_card = MachineModel(card_timing=CardTiming(control_period_s=0.02, card_cycle_s=0.02))
    rng = np.random.default_rng(9)
    gains = stable_gains(1, rng).member(0)
    slow = simulate(SHORT_THREE, gains, MACHINE)
    fast = simulate(SHORT_THREE, gains, fast_card)
    assert not np.allclose(slow.tool_pose, fast.tool_pose)


def test_allocator_output_is_used_and_recorded():
    rng = np.random.default_rng(10)
    gains = stable_gains(2, rng)
    result = simulate(SHORT_THREE, gains, MACHINE, fixed_allocator(0.25, 0.75))
    np.testing.assert_array_equal(
        result.mu[:, :-1], np.broadcast_to([0.25, 0.75], (2, SHORT_THREE.n_samples - 1, 2))
    )
    default = simulate(SHORT_THREE, gains, MACHINE)
    assert not np.array_equal(default.tool_pose, result.tool_pose)


def test_trajectory_period_must_match_the_control_period():
    with pytest.raises(ValueError, match="control period"):
        simulate(paper_trajectory("one", period_s=0.01, duration_s=1.0), Gains.zeros(), MACHINE)


def test_the_default_simulated_machine_is_the_machine_file():
    from hybrid_mt_control.machine import MachineConfig

    config = MachineConfig.load()
    default, built = MachineModel(), MachineModel.from_config(config)
    for name in (
        "geometry",
        "card_timing",
        "scale_resolution_mm",
        "base_travel_mm",
        "curvature_term",
    ):
        assert getattr(default, name) == getattr(built, name), name
    assert MACHINE.geometry == config.geometry and MACHINE.base_travel_mm == config.base_travel_mm
    assert (MACHINE.card_timing.control_period_s, MACHINE.card_timing.card_cycle_s) == (
        config.control_period_s,
        config.card_cycle_s,
    )


def test_a_late_command_changes_the_run_and_no_delay_is_the_default():
    rng = np.random.default_rng(11)
    gains = stable_gains(2, rng)
    on_time = simulate(SHORT_THREE, gains, MACHINE)
    np.testing.assert_array_equal(
        simulate(SHORT_THREE, gains, MachineModel(command_delay_s=0.0)).tool_pose,
        on_time.tool_pose,
    )
    late = simulate(SHORT_THREE, gains, MachineModel(command_delay_s=0.01))
    assert (late.diverged_at < 0).all() and not np.allclose(late.tool_pose, on_time.tool_pose)


@pytest.mark.parametrize("delay_s", [0.005, 0.02, -0.01, float("nan")])
def test_a_command_delay_must_be_whole_steps_below_the_control_period(delay_s):
    with pytest.raises(ValueError, match="command_delay_s"):
        MachineModel(command_delay_s=delay_s)


@pytest.mark.parametrize("split", ["literal", "plant_normalised"])
def test_the_allocation_is_asked_for_each_members_command_or_for_the_reference(split):
    from hybrid_mt_control.allocation_split import command_displacement
    from hybrid_mt_ga.gains_file import read_gains_file

    gains_file = Path(__file__).resolve().parents[2] / "hybrid_mt_bringup/config/gains_three.yaml"
    gains = read_gains_file(gains_file).applied()
    trajectory = paper_trajectory("three")
    asked = {}

    def spy(step_index, increment, platform_pose):
        asked[step_index] = np.array(increment)
        return np.full((platform_pose.shape[0], 2), 0.5)

    by_reference = MachineModel(split=split, allocation_input="reference")
    simulate(trajectory, gains, by_reference, spy)
    np.testing.assert_array_equal(asked[7], trajectory.increments[7])
    by_command = MachineModel(split=split, allocation_input="command")
    run = simulate(trajectory, gains, by_command, spy)
    assert asked[7].shape == (1, 6)
    # The base got mu_x U_x of the command the allocation was asked for: U = Dp / (v T).
    command = asked[7][0] / command_displacement(np.ones(6), split, by_command.period_s)
    np.testing.assert_allclose(run.axis_command[0, 7, 6:], 0.5 * command[:2], rtol=1e-12)
    with pytest.raises(ValueError, match="allocation_input must be one of"):
        MachineModel(allocation_input="plan")
    with pytest.raises(ValueError, match="split must be one of"):
        MachineModel(split="normalised")


def tilted_line(duration_s: float = 10.0):
    """A long straight segment (5 mm/s along x) with a steady tilting about y: Eq. 14 hands the
    platform part of every x step, so the allocation walks it off centre."""
    from hybrid_mt_control.trajectories import parametric_trajectory

    start = paper_trajectory("three").pose[0]

    def pose(t):
        p = np.tile(start, (t.size, 1))
        p[:, 0] += 5.0 * t
        p[:, 4] = -0.01 * t
        return p

    return parametric_trajectory("tilted_line", pose, duration_s)


def test_the_workspace_band_keeps_a_walking_platform_inside_it():
    from hybrid_mt_control.splitter_policy import BAND_TOLERANCE
    from hybrid_mt_ga.allocation import make_allocator
    from hybrid_mt_ga.gains_file import read_gains_file

    gains_file = Path(__file__).resolve().parents[2] / "hybrid_mt_bringup/config/gains_three.yaml"
    gains, trajectory = read_gains_file(gains_file).applied(), tilted_line()
    free = simulate(
        trajectory, gains, MachineModel(platform_xy_band_mm=np.inf), make_allocator("exact")
    )
    assert free.diverged_at[0] < 0 and np.abs(free.platform_pose[0, :, 0]).max() > 2.0
    banded = simulate(
        trajectory, gains, MachineModel(platform_xy_band_mm=1.0), make_allocator("exact")
    )
    assert banded.diverged_at[0] < 0 and banded.stop_commands[0] == 0
    excursion = np.abs(banded.platform_pose[0, :, 0]).max()
    # Up to the band; past it only by the legs' own tracking error, within the stop's tolerance.
    assert 0.9 < excursion <= 1.0 * (1.0 + BAND_TOLERANCE)
    assert (banded.mu[0, 200:, 0] > free.mu[0, 200:, 0]).mean() > 0.5  # mu raised at the edge


def test_a_platform_outside_its_band_stops_the_periods():
    from hybrid_mt_ga.allocation import make_allocator
    from hybrid_mt_ga.gains_file import read_gains_file

    gains_file = Path(__file__).resolve().parents[2] / "hybrid_mt_bringup/config/gains_three.yaml"
    tiny = MachineModel(platform_xy_band_mm=1e-4)  # the legs' own error carries it past
    run = simulate(
        tilted_line(), read_gains_file(gains_file).applied(), tiny, make_allocator("exact")
    )
    assert run.stop_commands[0] > 0
    with pytest.raises(ValueError, match="platform_xy_band_mm must be > 0"):
        MachineModel(platform_xy_band_mm=0.0)
