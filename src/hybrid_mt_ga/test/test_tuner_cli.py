"""tune_offline's command line: progress fit for a terminal and a log, no NaN/inf statistics,
every refusal (arguments, trajectories, the output folder) before any tuning, --help without
the model's imports (the same for the other non-node executables)."""

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_ga import tuner_cli
from hybrid_mt_ga.tuning_progress import GenerationStats, Progress, progress_line, progress_text

INF, NAN = math.inf, math.nan


class TuningStarted(Exception):
    """Raised by the stand-in for seed_campaign.tune_seeds: the CLI got as far as tuning."""


@pytest.fixture
def no_tuning(monkeypatch):
    """tune_seeds replaced: a test that expects a refusal fails loudly if tuning starts."""
    from hybrid_mt_ga import seed_campaign

    def refuse(*args, **kwargs):
        raise TuningStarted

    monkeypatch.setattr(seed_campaign, "tune_seeds", refuse)


def record(generation, costs, best_so_far):
    """An engine.GenerationRecord as run_ga fills it for ``costs``."""
    from hybrid_mt_ga.engine import GenerationRecord

    costs = np.asarray(costs, dtype=float)
    finite = costs[np.isfinite(costs)]
    return GenerationRecord(
        generation=generation,
        best_cost=float(finite.min()) if finite.size else INF,
        mean_cost=float(finite.mean()) if finite.size else NAN,
        n_finite=int(finite.size),
        best_values=np.zeros(1),
        best_genes=np.zeros(1),
        best_cost_so_far=best_so_far,
        evaluations=(generation + 1) * costs.size,
    )


# -- statistics and lines ----------------------------------------------------------------------


def test_a_generation_in_which_every_member_diverged_says_so_without_nan_or_inf():
    text = progress_text(GenerationStats.from_costs([INF, INF, NAN, INF]))
    assert text.startswith("all diverged (4 of 4)")
    assert "nan" not in text.lower() and "inf" not in text.lower()
    # A finite best from an earlier generation is still reported.
    later = progress_text(GenerationStats.from_costs([INF] * 4, best_cost_so_far=2.5))
    assert "all diverged (4 of 4)" in later and "best so far 2.5" in later


def test_with_some_diverged_the_statistics_are_over_the_finite_costs():
    stats = GenerationStats.from_costs([4.0, INF, 2.0, NAN, 6.0], best_cost_so_far=1.5)
    assert (stats.members, stats.diverged, stats.best_cost, stats.mean_cost) == (5, 2, 2.0, 4.0)
    text = progress_text(stats)
    assert "best cost 2  mean of finite 4  2 of 5 diverged  best so far 1.5" == text
    assert "nan" not in text and "inf" not in text
    assert "0 of 3 diverged" in progress_text(GenerationStats.from_costs([1.0, 2.0, 3.0]))


@pytest.mark.parametrize(
    "costs", [[INF, INF, INF], [3.0, INF, 1.0], [1.0, 2.0, 4.0]], ids=["all", "some", "none"]
)
def test_the_engines_record_gives_the_same_line_as_the_costs(costs):
    from_record = GenerationStats.from_record(record(0, costs, 1.0), members=len(costs))
    assert progress_text(from_record) == progress_text(GenerationStats.from_costs(costs, 1.0))


def test_off_a_terminal_each_generation_is_one_plain_line():
    stream = io.StringIO()
    progress = Progress(stream, generations=3, members=4, tty=False)
    for generation, costs in enumerate([[INF] * 4, [5.0, INF, 3.0, INF], [2.0, 2.0, 2.0, 2.0]]):
        progress(0, generation, record(generation, costs, min([INF, *costs])))
    progress.close()
    text = stream.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert text.splitlines() == [
        "    US  generation   1/3  all diverged (4 of 4)  no finite cost so far",
        "    US  generation   2/3  best cost 3  mean of finite 4  2 of 4 diverged  best so far 3",
        "    US  generation   3/3  best cost 2  mean 2  0 of 4 diverged  best so far 2",
    ]
    assert progress_line("CCPM", 7, 60, GenerationStats.from_costs([1.0])).startswith(
        "  CCPM  generation   7/60  "
    )


def test_on_a_terminal_a_bar_is_rewritten_in_place_and_ended_per_level():
    stream = io.StringIO()
    progress = Progress(stream, generations=4, members=2, tty=True)
    progress(1, 0, record(0, [1.0, INF], 1.0))
    progress(1, 1, record(1, [1.0, 2.0], 1.0))
    assert stream.getvalue().count("\r") == 2 and "\n" not in stream.getvalue()
    assert "[##########..........]   2/4" in stream.getvalue()
    progress.close()  # a level that stopped early: the bar is ended before other output
    assert stream.getvalue().endswith("\n")
    progress(2, 3, record(3, [1.0, 2.0], 1.0))  # a level's last generation ends its bar
    assert stream.getvalue().endswith("\x1b[K\n") and "CCPM [####################]" in (
        stream.getvalue()
    )


# -- refusals before any tuning ----------------------------------------------------------------


def test_a_non_empty_output_dir_is_refused_without_force_before_tuning(
    tmp_path, capsys, no_tuning
):
    earlier = tmp_path / "gains_two.yaml"
    earlier.write_text("earlier results\n")
    rc = tuner_cli.main(["--trajectory", "two", "--output-dir", str(tmp_path)])
    assert rc == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and str(tmp_path) in err and "--force" in err
    assert "not empty" in err and "tuning trajectory" not in out
    assert earlier.read_text() == "earlier results\n"
    # With --force the same command goes on to tune.
    with pytest.raises(TuningStarted):
        tuner_cli.main(["--trajectory", "two", "--output-dir", str(tmp_path), "--force"])


def test_an_output_dir_that_cannot_be_created_is_refused_before_tuning(
    tmp_path, capsys, no_tuning
):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for path, reason in (
        (blocker / "results", "cannot be created or written"),
        (blocker, "exists and is not a folder"),
    ):
        assert tuner_cli.main(["--trajectory", "two", "--output-dir", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.strip() == err.strip().splitlines()[0] and str(path) in err and reason in err


def test_a_new_output_dir_is_created_and_tuning_starts(tmp_path, no_tuning):
    with pytest.raises(TuningStarted):
        tuner_cli.main(["--trajectory", "two", "--output-dir", str(tmp_path / "new" / "dir")])
    assert (tmp_path / "new" / "dir").is_dir()


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--population", "1"], "--population 1: must be >= 2"),
        (["--generations", "0"], "--generations 0: must be >= 1"),
        (["--bits", "41"], "--bits 41: must be within 1..40"),
        (["--pc", "1.5"], "--pc 1.5: a probability, must be within [0, 1]"),
        (["--pm", "-0.1"], "--pm -0.1: a probability"),
        (["--elitism", "40"], "--elitism 40: must be within [0, --population 40)"),
        (["--seed", "-1"], "--seed -1: must be >= 0"),
        (["--allocation-check", "1.2"], "--allocation-check 1.2: mu must be within [0, 1]"),
        (["--population", "many"], "argument --population: invalid int value: 'many'"),
    ],
)
def test_a_number_out_of_range_is_one_line_and_exit_2(tmp_path, capsys, arguments, message):
    out_dir = tmp_path / "out"
    with pytest.raises(SystemExit) as stop:
        tuner_cli.main([*arguments, "--output-dir", str(out_dir)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tune_offline: error: {message}") and err.count("\n") == 1
    assert not out_dir.exists()  # refused before the output folder was touched


def test_an_unknown_or_unreadable_trajectory_is_refused_before_tuning(tmp_path, capsys, no_tuning):
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("t_s,x_mm\n0,not a number\n")
    for spec, reason in (("four", "unknown trajectory 'four'"), (str(bad_csv), str(bad_csv))):
        rc = tuner_cli.main(["--trajectory", "two", spec, "--output-dir", str(tmp_path / "o")])
        assert rc == 2
        err = capsys.readouterr().err
        assert err.startswith("tune_offline: error: --trajectory: ") and reason in err
        assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.fixture
def tuned_laws(monkeypatch):
    """tune_seeds replaced: records the law of each tuning asked for, then stops the CLI."""
    from hybrid_mt_ga import seed_campaign

    laws = []

    def record_law(*args, law, **kwargs):
        laws.append(law)
        raise TuningStarted

    monkeypatch.setattr(seed_campaign, "tune_seeds", record_law)
    return laws


@pytest.mark.parametrize(
    "arguments, law",
    [
        ([], "tracking_p"),
        (["--law", "paper"], "paper"),
        (["--law", "tracking_p"], "tracking_p"),
        # Tables 3, 5, 7 are the paper's law, whatever --law says.
        (["--paper-tables"], "paper"),
        (["--paper-tables", "--law", "tracking_p"], "paper"),
    ],
)
def test_the_law_profile_tuned_is_law_and_the_papers_for_the_paper_tables(
    tmp_path, tuned_laws, arguments, law
):
    with pytest.raises(TuningStarted):
        tuner_cli.main(["--trajectory", "two", *arguments, "--output-dir", str(tmp_path)])
    assert tuned_laws == [law]


def test_an_unknown_law_is_refused_as_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        tuner_cli.main(["--law", "pid", "--output-dir", str(tmp_path / "o")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "argument --law: invalid choice: 'pid'" in err and err.count("\n") == 1


# -- a real (tiny) tuning, progress as a log sees it ------------------------------------------


def test_a_tiny_tuning_logs_one_line_per_generation(tmp_path, capsys):
    rc = tuner_cli.main(
        [
            "--trajectory",
            "two",
            "--level",
            "CCS",
            "--population",
            "4",
            "--generations",
            "2",
            "--output-dir",
            str(tmp_path),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if " generation " in line]
    assert [line.split()[:3] for line in lines] == [
        ["US", "generation", "1/2"],
        ["US", "generation", "2/2"],
        ["CCS", "generation", "1/2"],
        ["CCS", "generation", "2/2"],
    ]
    assert "\r" not in err and "nan" not in err and " inf" not in err
    assert all(" of 4 diverged" in line or "all diverged (4 of 4)" in line for line in lines)


# -- the defaults --help shows, and --help without the model -----------------------------------


def test_the_defaults_help_shows_are_those_of_their_sources():
    from hybrid_mt_control.gains import LEVELS
    from hybrid_mt_ga import genome, tuning

    assert tuner_cli.LEVEL_CHOICES == tuple(LEVELS)
    assert tuner_cli.DEFAULT_ALLOCATION_CHECK == tuning.ALLOCATION_CHECK
    assert tuner_cli.DEFAULT_PEAK_WEIGHT == tuning.PEAK_WEIGHT
    assert tuner_cli.DEFAULT_BITS_PER_GAIN == tuning.BITS_PER_GAIN
    assert tuner_cli.MAX_BITS_PER_GAIN == genome.MAX_BITS_PER_VARIABLE
    settings = genome.GASettings()
    assert (
        tuner_cli.DEFAULT_POPULATION,
        tuner_cli.DEFAULT_GENERATIONS,
        tuner_cli.DEFAULT_PC,
        tuner_cli.DEFAULT_PM,
    ) == (settings.population, settings.generations, settings.pc, settings.pm)
    from hybrid_mt_ga import tune_gains_cli, tuning_goal

    assert tune_gains_cli.LEVEL_ALL == tuning_goal.LEVEL_ALL
    assert tuner_cli.LAW_CHOICES == tune_gains_cli.LAW_CHOICES == tuning.LAW_PROFILES
    assert tuner_cli.DEFAULT_LAW == tune_gains_cli.LAW_CHOICES[0] == tuning.DEFAULT_LAW
    assert tuner_cli.PAPER_TABLES_LAW in tuning.LAW_PROFILES
    parser = tuner_cli.build_parser()
    for action in parser._actions:
        if action.dest != "help":
            assert action.help, f"{action.dest} has no help, so --help shows no default"


CLI_MODULES = [
    "hybrid_mt_ga.tuner_cli",
    "hybrid_mt_ga.tune_gains_cli",
    "hybrid_mt_ga.allocation_cli",
    "hybrid_mt_ga.allocation_study",
    "hybrid_mt_ga.campaign",
    "hybrid_mt_bringup.bench",
    "hybrid_mt_bringup.demo",
    "hybrid_mt_bringup.report.cli",
]
# What --help must not wait for: the compiled kernels, ROS, numpy's import.
HEAVY = ("numba", "rclpy", "numpy", "matplotlib")
HELP_PROBE = """
import importlib, sys
module = importlib.import_module(sys.argv[1])
try:
    module.main(["--help"])
except SystemExit as stop:
    assert stop.code == 0, stop.code
print(" ".join(m for m in sys.argv[2:] if m in sys.modules))
"""


@pytest.mark.parametrize("module", CLI_MODULES)
def test_help_imports_none_of_the_heavy_modules(module):
    run = subprocess.run(
        [sys.executable, "-c", HELP_PROBE, module, *HEAVY],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    *usage, imported = run.stdout.splitlines()
    assert any(line.startswith("usage:") for line in usage)
    assert "default" in "\n".join(usage)
    assert imported == "", f"{module} --help imported {imported}"


# -- a part program is tuned like any trajectory (#18) -----------------------------------------


@pytest.mark.parametrize("name", ["pocket", "helix", "five_axis"])
def test_an_example_part_program_is_tuned_and_its_gains_file_reads_back(name, tmp_path, capsys):
    from hybrid_mt_ga.gains_file import read_gains_file

    root = Path(__file__).resolve().parents[3]
    program = root / "examples" / "programs" / f"{name}.ngc"
    rc = tuner_cli.main(
        [
            "--trajectory",
            str(program),
            "--population",
            "4",
            "--generations",
            "2",
            "--output-dir",
            str(tmp_path),
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "part program" in out and "exact stop" in out
    gains = read_gains_file(tmp_path / f"gains_{name}.yaml")
    assert gains.applied().kc.shape == (6,)
    summary = json.loads((tmp_path / f"tuning_{name}.json").read_text())
    assert summary["trajectory"] == name
