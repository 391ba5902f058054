"""The allocation study's figures are the simulator's, ratio for ratio."""

import json

import numpy as np
import pytest

from hybrid_mt_control.trajectory_loading import load_trajectory
from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS, make_allocator
from hybrid_mt_ga.allocation_study import ROOT, committed_gains, study
from hybrid_mt_ga.closed_loop import MachineModel, simulate
from hybrid_mt_ga.gains_file import read_gains_file


def test_the_study_reports_the_simulated_ratios_over_seeds(tmp_path):
    (row,) = study(
        ROOT,
        2,
        tmp_path,
        cases=(("three", "docs/results/tuning_three.json"),),
        readings=(("command", "literal"),),
        profiles=(("recommended", RECOMMENDED_GA_OPTIONS),),
    )
    gains = committed_gains(ROOT / "docs/results/tuning_three.json")
    trajectory, machine = load_trajectory("three"), MachineModel(split="literal")
    base = simulate(trajectory, gains, machine)
    runs = [
        simulate(
            trajectory,
            gains,
            machine,
            make_allocator("ga", seed=s, ga_options=RECOMMENDED_GA_OPTIONS),
        )
        for s in (1, 2)
    ]
    er = [r.er_max_position[0] / base.er_max_position[0] for r in runs]
    assert row["er_max_ratio"] == [float(np.median(er)), min(er), max(er)]
    assert row["er_max_mm_without"] == float(base.er_max_position[0])
    assert row["diverged_or_held"] == 0 and row["seeds"] == 2
    assert row["ga_options"] == RECOMMENDED_GA_OPTIONS._asdict()
    assert (tmp_path / "mu_three.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "name",
    [
        "one",
        # The certified gains of issue 25 (tuned at mu = 1): median Er,max 1.52x on three.
        pytest.param(
            "three",
            marks=pytest.mark.xfail(
                strict=True, reason="certified gains: the allocation hurts three (issue 26)"
            ),
        ),
    ],
)
def test_the_recommended_allocation_does_no_harm_with_the_shipped_gains(name):
    """Issue 15's bar: median over GA seeds 1-8 of Er,max <= 1.1x and IAE <= 1.2x the run
    without allocation, and no seed diverges or holds (machine.yaml's reading)."""
    shipped = ROOT / "src/hybrid_mt_bringup/config" / f"gains_{name}.yaml"
    gains, trajectory, machine = read_gains_file(shipped).applied(), load_trajectory(name), None
    base = simulate(trajectory, gains, machine)
    runs = [
        simulate(
            trajectory,
            gains,
            machine,
            make_allocator("ga", seed=s, ga_options=RECOMMENDED_GA_OPTIONS),
        )
        for s in range(1, 9)
    ]
    assert all(r.diverged_at[0] < 0 for r in runs), [r.reason[0] for r in runs]
    er = np.median([r.er_max_position[0] for r in runs]) / base.er_max_position[0]
    iae = np.median([r.iae_position[0] for r in runs]) / base.iae_position[0]
    assert er <= 1.1 and iae <= 1.2, (er, iae)


def test_over_the_tuning_seeds_each_seeds_gains_are_run():
    from hybrid_mt_ga.allocation_study import over_tuning_seeds, tuning_seed_gains

    results = "docs/results/tuning_three.json"
    (row,) = over_tuning_seeds(
        ROOT,
        1,
        cases=(("three", results),),
        readings=(("command", "plant_normalised"),),  # machine.yaml's
        profiles=(("recommended", RECOMMENDED_GA_OPTIONS),),
    )
    per_seed = tuning_seed_gains(ROOT / results)
    seeds = json.loads((ROOT / results).read_text())["seeds"]
    assert row["tuning_seeds"] == sorted(per_seed) and sorted(per_seed) == sorted(seeds)
    trajectory = load_trajectory("three")
    er = []
    for gains in per_seed.values():
        base = simulate(trajectory, gains)
        run = simulate(
            trajectory,
            gains,
            None,
            make_allocator("ga", seed=1, ga_options=RECOMMENDED_GA_OPTIONS),
        )
        er.append(run.er_max_position[0] / base.er_max_position[0])
    assert row["er_max_ratio"] == [float(np.median(er)), min(er), max(er)]


def test_a_tunings_kp_is_read_with_its_gains_and_one_without_kp_is_the_papers_law(tmp_path):
    import json

    from hybrid_mt_control.gains import Gains

    tuned = Gains(*(np.full(6, v) for v in (1.0, 2.0, 3.0, 4.0)))
    path = tmp_path / "tuning.json"
    path.write_text(json.dumps({"levels": [{"gains": tuned.as_dict()}]}))
    np.testing.assert_array_equal(committed_gains(path).kp, tuned.kp)
    old = {k: v for k, v in tuned.as_dict().items() if not k.startswith("kp_")}
    path.write_text(json.dumps({"levels": [{"gains": old}]}))
    gains = committed_gains(path)
    assert not gains.kp.any() and (gains.kv == 3.0).all()
