"""One gains set over a family of paths, the certified search range, the genome cache, the
checks on contenders only, and a tuner that says so when nothing is usable (issue 26)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.control_law import LEVEL_CCS, LEVEL_US, Gains
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga import tuner_cli, tuning
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import (
    DEFAULT_RANGES,
    family_name,
    genome_layout,
    late_command_machine,
    path_speed_mm_per_s,
    stability_check_machine,
    tune_level,
    tune_loopwise,
    tuning_cost,
)

SHORT_ONE = paper_trajectory("one", duration_s=2.0)
SHORT_TWO = paper_trajectory("two", duration_s=2.0)
SMALL = GASettings(population=8, generations=3, seed=3)
WEIGHT = MachineModel().geometry.platform_radius_mm


def test_a_family_is_one_gains_set_whose_cost_is_the_worst_paths_lag():
    paths = (SHORT_ONE, SHORT_TWO)
    level = tune_level(paths, LEVEL_US, Gains.zeros(), settings=SMALL)
    assert family_name(paths) == "one+two" and level.usable
    lags = []
    for path, row in zip(paths, level.per_path):
        run = simulate(path, level.gains, MachineModel())
        assert row["trajectory"] == path.name
        assert row["iae_position_mm"] == run.iae_position[0]
        assert row["er_max_position_mm"] == run.er_max_position[0]
        speed = path_speed_mm_per_s(path, WEIGHT)
        assert row["speed_mm_per_s"] == speed
        lags.append(tuning_cost(run, path, WEIGHT)[0] / speed)
    assert level.best_cost == pytest.approx(max(lags), rel=1e-12)
    # The level's own figures are the worst path's.
    assert level.er_max_position_mm == max(r["er_max_position_mm"] for r in level.per_path)


def test_a_family_tunes_the_gains_of_every_axis_any_path_moves():
    # one moves x, y, z; two alpha, beta: at CCS the family's Ke covers all five.
    names = genome_layout((SHORT_ONE, SHORT_TWO), LEVEL_CCS).names
    assert list(names) == ["ke_x", "ke_y", "ke_z", "ke_alpha", "ke_beta"]


def test_a_path_that_never_moves_has_no_cost_scale():
    still = replace(SHORT_ONE, pose=np.repeat(SHORT_ONE.pose[:1], SHORT_ONE.n_samples, axis=0))
    with pytest.raises(ValueError, match="never moves"):
        path_speed_mm_per_s(still, WEIGHT)


def test_the_ccs_range_is_cut_where_the_certificate_stops_accepting_one_gain_alone():
    us = tune_level(SHORT_ONE, LEVEL_US, Gains.zeros(), settings=SMALL)
    assert us.certified
    machine = MachineModel()
    loop = tuning.certificate_model(machine)
    limits = tuning.CERTIFICATE_LIMITS["tracking_p"]
    configs = tuning.configurations(loop, SHORT_ONE, gain_margin=limits.gain_margin)
    base = us.gains.at_level(LEVEL_CCS)
    layout = genome_layout(SHORT_ONE, LEVEL_CCS)

    def gains(values):
        return tuning.genome_gains(base, values, SHORT_ONE, LEVEL_CCS)

    cut = tuning.certified_layout(layout, gains, loop, configs, limits)
    assert any(c.upper < v.upper for c, v in zip(cut.variables, layout.variables))
    for j, (c, v) in enumerate(zip(cut.variables, layout.variables)):
        step = (v.upper - v.lower) / (tuning.NARROWING_POINTS - 1)
        values = np.zeros((2, len(layout.variables)))
        values[:, j] = [c.upper - step, c.upper]
        below, at = tuning.proven(gains(values), loop, configs, limits)
        assert below  # the last point kept is certified alone ...
        assert not at or c.upper == v.upper  # ... and the cut is where it stops being


def test_the_checks_run_on_contenders_and_the_best_passes_them():
    outcome = tune_loopwise(SHORT_ONE, settings=SMALL)
    machine = MachineModel()
    for level in outcome.levels:
        assert level.distinct_genomes <= level.evaluations
        for mu in tuning.ALLOCATION_CHECK:
            run = simulate(
                SHORT_ONE, level.gains, stability_check_machine(machine), fixed_allocator(mu, mu)
            )
            assert run.diverged_at[0] < 0, (level.level, mu)
        late = simulate(SHORT_ONE, level.gains, late_command_machine(machine))
        assert late.diverged_at[0] < 0


@pytest.fixture
def nothing_certifies(monkeypatch):
    """A certificate no gains pass (a gain margin of 1000): every level finds nothing usable."""
    impossible = tuning.CertificateLimits(gain_margin=1000.0)
    monkeypatch.setattr(tuning, "CERTIFICATE_LIMITS", {"tracking_p": impossible})


TINY = ["--population", "4", "--generations", "2", "--quiet"]


@pytest.mark.parametrize("force", [False, True])
def test_when_nothing_is_usable_the_tuner_says_why_writes_nothing_and_exits_1(
    nothing_certifies, tmp_path, capsys, force
):
    out = tmp_path / "out"
    argv = ["--trajectory", "one", "--level", "US", *TINY, "--output-dir", str(out)]
    assert tuner_cli.main(argv + (["--force"] if force else [])) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tune_offline: nothing usable for one: US")
    assert "none of its" in err[0] and "has a stability certificate" in err[0]
    assert err[0].endswith("nothing written")
    assert list(out.iterdir()) == []


def test_a_family_cli_run_writes_one_gains_file_with_every_paths_figures(tmp_path, capsys):
    root = Path(__file__).resolve().parents[3]
    argv = [
        "--trajectory",
        "one",
        str(root / "examples/programs/helix.ngc"),
        "--name",
        "shop",
        "--level",
        "US",
        *TINY,
        "--output-dir",
        str(tmp_path),
    ]
    assert tuner_cli.main(argv) == 0
    record = json.loads((tmp_path / "tuning_shop.json").read_text())
    assert record["family"] == ["one", "helix"] and record["usable"]
    assert [row["trajectory"] for row in record["levels"][-1]["per_path"]] == ["one", "helix"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "gains_shop.yaml",
        "tables.md",
        "tuning_shop.json",
    ]
    assert "| helix |" in (tmp_path / "tables.md").read_text()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--name", "a/b"], "--name 'a/b': letters, digits"),
        (["--paper-tables", "--name", "x"], "--name: --paper-tables"),
    ],
)
def test_a_bad_name_is_refused_in_one_line(tmp_path, capsys, argv, message):
    assert tuner_cli.main([*argv, "--output-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tune_offline: error: {message}") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_the_default_ranges_are_what_the_narrowing_starts_from():
    assert genome_layout(SHORT_ONE, LEVEL_CCS).variables[0].upper == DEFAULT_RANGES.ke[1][0]
