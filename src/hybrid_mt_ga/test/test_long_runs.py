"""Issue 25, item 5: every shipped gains file on paths it was not tuned on and longer than any
tuning saw (the bench's 125 s circle, a 150 s tour of every axis with tilt, exact stops and
straight moves), on time and with every command one step late: no divergence or HOLD, and no
growth (the largest error over the last 30 s at most 1.5x the largest over seconds 10-40), at
mu 1 and under the allocation's extremes. Also: each file has a certificate, and the fixture of
2884bd6 has none."""

from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.stability import LoopModel, certify
from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES, paper_trajectory
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate
from hybrid_mt_ga.gains_file import read_gains_file
from hybrid_mt_ga.stability_trials import run_verdicts, study_paths

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "src/hybrid_mt_bringup/config"
SHIPPED = sorted(CONFIG.glob("gains_*.yaml"))
UNCERTIFIED = ROOT / "test/fixtures/gains_three_2884bd6.yaml"


@pytest.fixture(scope="module")
def paths():
    return study_paths(1.0)


@pytest.fixture(scope="module")
def model():
    return LoopModel.from_config(load_machine())


def test_every_paper_trajectory_has_a_shipped_file():
    assert {f"gains_{name}.yaml" for name in PAPER_TRAJECTORIES} <= {p.name for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_file_is_certified_on_the_paper_paths(path, model):
    gains = read_gains_file(path).applied()
    for name in PAPER_TRAJECTORIES:
        certificate = certify(gains, model, paper_trajectory(name), with_margins=False)
        assert certificate.proven, (name, certificate.refusal)


def test_the_gains_of_2884bd6_have_no_certificate(model):
    certificate = certify(read_gains_file(UNCERTIFIED).applied(), model, with_margins=False)
    assert not certificate.proven and certificate.refusal.startswith("axis ")


@pytest.mark.parametrize("delay_s", [0.0, 0.01], ids=["on time", "one step late"])
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_the_shipped_gains_neither_diverge_nor_grow_on_long_paths(path, delay_s, paths):
    gains = read_gains_file(path).applied()
    machine = MachineModel(command_delay_s=delay_s)
    for name, windows in paths.items():
        for mu in (1.0, 0.0):
            run = simulate(windows.trajectory, gains, machine, fixed_allocator(mu, mu))
            (verdict,) = run_verdicts(run, windows)
            where = f"{name}, mu {mu}"
            assert verdict["diverged_at"] < 0, (where, verdict["reason"], verdict["diverged_at_s"])
            assert verdict["bounded"], (where, verdict)
            assert np.isfinite(run.er_max_position[0]), where
