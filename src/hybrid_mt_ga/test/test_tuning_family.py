"""One gains set over a family of paths, the certified search range, the genome cache, the
checks on contenders only, and a tuner that says so when nothing is usable (issue 26)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.control_law import LEVEL_CCS, LEVEL_US, Gains
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_control.trajectory_loading import load_trajectory
from hybrid_mt_ga import seed_campaign, tuner_cli, tuning, tuning_report
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.machine_variants import late_command_machine, stability_check_machine
from hybrid_mt_ga.tuning import (
    DEFAULT_RANGES,
    family_name,
    genome_layout,
    path_speed_mm_per_s,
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
    assert level.peak_weight == tuning.PEAK_WEIGHT  # a family is never the paper's cost
    lags = []
    for path, row in zip(paths, level.per_path):
        run = simulate(path, level.gains, MachineModel())
        assert row["trajectory"] == path.name
        assert row["iae_position_mm"] == run.iae_position[0]
        assert row["er_max_position_mm"] == run.er_max_position[0]
        speed = path_speed_mm_per_s(path, WEIGHT)
        assert row["speed_mm_per_s"] == speed
        lags.append(tuning_cost(run, path, WEIGHT, tuning.PEAK_WEIGHT)[0] / speed)
        assert row["path_distance_max_mm"] == tuning.path_distance_peak(run, path)[0]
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


def random_program(rng: np.random.Generator) -> str:
    """A part program of straight moves and arcs with exact stops, inside the machine's reach."""
    lines = ["G21 G90 G17", f"F{rng.uniform(120.0, 900.0):.1f}"]
    x = y = 0.0
    for _ in range(int(rng.integers(3, 7))):
        nx, ny = np.clip([x, y] + rng.uniform(-6.0, 6.0, 2), -20.0, 20.0)
        chord = float(np.hypot(nx - x, ny - y))
        if rng.uniform() < 0.5 and chord > 0.5:
            radius = chord / 2 + rng.uniform(0.5, 4.0)
            lines.append(f"G{rng.choice([2, 3])} X{nx:.3f} Y{ny:.3f} R{radius:.3f}")
        else:
            lines.append(f"G1 X{nx:.3f} Y{ny:.3f} Z{rng.uniform(-2.0, 2.0):.3f}")
        x, y = nx, ny
    return "\n".join(lines + ["M30"]) + "\n"


@pytest.mark.parametrize("program_seed", [1, 2, 3])
def test_a_random_part_program_tunes_to_usable_certified_gains_for_every_seed(program_seed):
    from hybrid_mt_control.feed_planning import plan_within_machine
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.part_program import parse_program

    machine = load_machine()
    text = random_program(np.random.default_rng(program_seed))
    program = parse_program(text, f"random_{program_seed}.ngc", machine.program_datum_mm)
    planned = plan_within_machine(program, machine.control_period_s, machine)
    campaign = seed_campaign.tune_seeds(planned.trajectory, [1, 2], SMALL)
    for outcome in campaign.outcomes:
        assert outcome.usable, (text, tuning_report.refusal_of(outcome))
        assert all(np.isfinite(lv.best_cost) and lv.certified for lv in outcome.levels)


def test_the_peak_term_is_off_for_a_paper_path_alone_and_on_for_anything_else():
    helix = load_trajectory(Path(__file__).resolve().parents[3] / "examples/programs/helix.ngc")
    assert tuning.default_peak_weight(SHORT_ONE) == 0.0
    assert tuning.default_peak_weight(helix) == tuning.PEAK_WEIGHT
    assert tuning.default_peak_weight((SHORT_ONE, SHORT_TWO)) == tuning.PEAK_WEIGHT
    with pytest.raises(ValueError, match="peak_weight"):
        tune_level(SHORT_ONE, LEVEL_US, Gains.zeros(), settings=SMALL, peak_weight=-1.0)


def test_the_windowed_distance_sees_an_overshoot_past_a_stop_and_never_undercuts_the_path():
    from hybrid_mt_control.contour import path_distance, windowed_path_distance

    # The path runs 0 -> 10 mm in x, then stands still; the tool overshoots to 12 mm.
    x = np.concatenate([np.linspace(0.0, 10.0, 51), np.full(50, 10.0)])
    path = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    tool = path.copy()
    tool[55:60, 0] = 12.0
    distance = windowed_path_distance(tool[None], path, 5)[0]
    assert distance[57] == pytest.approx(2.0) and distance[:55].max() == 0.0
    rng = np.random.default_rng(4)
    points = path[None] + rng.normal(0.0, 1.0, (3,) + path.shape)
    windowed = windowed_path_distance(points, path, 3)
    assert np.all(windowed >= path_distance(points, path) - 1e-12)
    np.testing.assert_allclose(
        windowed_path_distance(points, path, len(path)), path_distance(points, path), atol=1e-12
    )


def test_gains_with_an_open_loop_axis_are_not_usable_and_the_refusal_says_which():
    """A zero incumbent kept at US costs a finite amount on a short path (the plants are stable
    open loop) but tracks nothing: it must not be written as gains."""
    level = tune_level(SHORT_ONE, LEVEL_US, Gains.zeros(), settings=SMALL)
    assert level.usable and tuning_report.refusal_of(tuning.TuningOutcome("one", 3, [level])) == ""
    kc = level.gains.kc.copy()
    kp = level.gains.kp.copy()
    kc[5] = kp[5] = 0.0
    opened = replace(level, gains=Gains(kc, level.gains.ke, level.gains.kv, kp))
    assert opened.open_axes == ["gamma"] and not opened.usable
    outcome = tuning.TuningOutcome("one", 3, [opened])
    assert not outcome.usable and outcome.usable_levels == []
    assert "no feedback on gamma" in tuning_report.refusal_of(outcome)
