"""The allocation study's figures are the simulator's, ratio for ratio."""

import numpy as np

from hybrid_mt_control.trajectories import load_trajectory
from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS, make_allocator
from hybrid_mt_ga.allocation_study import ROOT, committed_gains, study
from hybrid_mt_ga.closed_loop import MachineModel, simulate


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
