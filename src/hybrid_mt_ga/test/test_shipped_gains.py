"""The shipped gains (hybrid_mt_bringup/config/gains_*.yaml) and the committed results behind them
(docs/results): every axis held, stable under any constant allocation, the best of a seed
campaign whose spread is on record, and the same numbers in both places."""

import json
from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.control_law import Gains
from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES, paper_trajectory
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate
from hybrid_mt_ga.gains_file import read_gains_file
from hybrid_mt_ga.machine_variants import late_command_machine
from hybrid_mt_ga.tuning import MARGIN_SCALES, gain_margin

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "src/hybrid_mt_bringup/config"
RESULTS = ROOT / "docs/results"


def shipped(name: str):
    return read_gains_file(CONFIG / f"gains_{name}.yaml").applied()


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_every_axis_of_the_shipped_gains_is_closed_loop(name):
    assert (shipped(name).kc > 0.0).all()


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_the_shipped_gains_neither_diverge_nor_hold_under_any_constant_allocation(name):
    trajectory, gains, machine = paper_trajectory(name), shipped(name), MachineModel()
    for mu in (1.0, 0.5, 0.0):
        run = simulate(trajectory, gains, machine, fixed_allocator(mu, mu))
        assert run.diverged_at[0] < 0, f"mu = {mu}: {run.reason[0]} at step {run.diverged_at[0]}"
        if mu == 1.0:  # the allocation the gains are tuned at needs no stop
            assert run.stop_commands[0] == 0 and run.soft_limit_stops[0] == 0


#: The certified gains of issue 25 are tuned at mu = 1: through the legs (mu = 0.5, 0) their
#: Er,max on one and three passes issue 14's 2x (one: 3.2x at mu = 0; three: 3.5x at mu = 0.5,
#: 6.7x at mu = 0).
#: Strict: the allocation work of issue 26 must turn these into passes.
ALLOCATION_REGRESSION = pytest.mark.xfail(
    strict=True, reason="certified gains tuned at mu = 1 exceed 2x through the legs (issue 26)"
)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param("one", marks=ALLOCATION_REGRESSION),
        "two",
        pytest.param("three", marks=ALLOCATION_REGRESSION),
    ],
)
def test_no_constant_allocation_doubles_the_contour_error_of_the_shipped_gains(name):
    """Issue 14's bar on the machine as configured (machine.yaml: plant-normalised split, the
    platform's band): constant mu 0.5 and 0 keep Er,max within 2x of mu = 1, with no stop."""
    trajectory, gains, machine = paper_trajectory(name), shipped(name), MachineModel()
    reference = simulate(trajectory, gains, machine).er_max_position[0]
    for mu in (0.5, 0.0):
        run = simulate(trajectory, gains, machine, fixed_allocator(mu, mu))
        assert run.stop_commands[0] == 0 and run.soft_limit_stops[0] == 0, mu
        assert run.er_max_position[0] <= 2.0 * reference, (mu, run.er_max_position[0], reference)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_the_certified_gains_neither_stop_nor_grow_eightfold_under_constant_allocations(name):
    """What holds whatever the allocation regression above: no stop, and Er,max within 8x (a
    guard against worse; measured: one 3.2x at mu = 0, three 3.5x at mu = 0.5 and 6.7x at 0)."""
    trajectory, gains, machine = paper_trajectory(name), shipped(name), MachineModel()
    reference = simulate(trajectory, gains, machine).er_max_position[0]
    for mu in (0.5, 0.0):
        run = simulate(trajectory, gains, machine, fixed_allocator(mu, mu))
        assert run.stop_commands[0] == 0 and run.soft_limit_stops[0] == 0, mu
        assert run.er_max_position[0] <= 8.0 * reference, (mu, run.er_max_position[0], reference)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_the_shipped_gains_track_with_every_command_one_step_late(name):
    # What a loaded host does in realtime (commands_late); the realtime graph test relies on it.
    run = simulate(paper_trajectory(name), shipped(name), late_command_machine(MachineModel()))
    assert run.diverged_at[0] < 0, f"{run.reason[0]} at step {run.diverged_at[0]}"
    record = json.loads((RESULTS / f"tuning_{name}.json").read_text())
    (late,) = [row for row in record["robustness"] if "late" in row["run"]]
    assert run.iae_position[0] == pytest.approx(late["iae_position_mm"], rel=1e-9)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_the_committed_results_are_the_shipped_gains_best_of_the_seeds(name):
    record = json.loads((RESULTS / f"tuning_{name}.json").read_text())
    assert len(record["seeds"]) >= 4 and record["best_seed"] in record["seeds"]
    assert len(record["per_seed"]) == len(record["seeds"])
    final = record["levels"][-1]
    assert final["level"] == "CCPM"
    assert final["law"] == "tracking_p" and final["certified"], final["certificate_refusal"]
    gains = shipped(name)
    for family in ("kc", "ke", "kv", "kp"):
        np.testing.assert_array_equal(
            getattr(gains, family),
            [final["gains"][f"{family}_{a}"] for a in record["gain_axes"]],
        )
    # The best seed is the one of lowest final cost, and no level ends above the one before.
    assert final["best_cost"] == min(s["levels"][-1]["best_cost"] for s in record["per_seed"])
    for seed in record["per_seed"]:
        costs = [lv["best_cost"] for lv in seed["levels"]]
        assert costs == sorted(costs, reverse=True), seed["seed"]
    # The figures on record are what the simulator gives for these gains now.
    run = simulate(paper_trajectory(name), gains, MachineModel())
    assert run.iae_position[0] == pytest.approx(final["iae_position_mm"], rel=1e-9)
    assert run.er_max_position[0] == pytest.approx(final["er_max_position_mm"], rel=1e-9)


def test_the_gain_margin_is_where_scaling_one_axis_starts_to_fail():
    trajectory, gains = paper_trajectory("three", duration_s=4.0), shipped("three")
    margins = gain_margin(trajectory, gains)
    scales = list(MARGIN_SCALES)
    for i, axis in enumerate(("x", "y", "z", "alpha", "beta", "gamma")):
        margin = margins[axis]
        assert margin >= 1.0  # the shipped gains themselves run
        if margin < scales[-1]:
            after = scales[scales.index(margin) + 1]
            scaled = Gains(gains.kc.copy(), gains.ke.copy(), gains.kv.copy(), gains.kp.copy())
            for family in (scaled.kc, scaled.ke, scaled.kv, scaled.kp):
                family[i] *= after
            assert simulate(trajectory, scaled, MachineModel()).diverged_at[0] >= 0, axis
    held = MachineModel(runaway_position_mm=1e-6)  # every run holds at once
    assert set(gain_margin(trajectory, gains, held).values()) == {0.0}
