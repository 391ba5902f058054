"""tune_campaign through a dask scheduler and workers started here as separate processes, a
campaign that resumes after an interruption (a torn last line included), one over a family of
trajectories, and one whose seeds find nothing usable."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_control.control_law import LEVEL_CCS, Gains
from hybrid_mt_control.trajectories import CSV_COLUMNS, paper_trajectory, trajectory_from_csv
from hybrid_mt_ga import campaign, tuning
from hybrid_mt_ga.genome import GASettings

pytestmark = pytest.mark.graph
TINY = ["--population", "6", "--generations", "2", "--level", "CCS", "--seeds", "2"]


def write_short(tmp_path: Path, name: str) -> Path:
    """Paper trajectory ``name`` cut to 2 s, as <name>_2s.csv."""
    trajectory = paper_trajectory(name, duration_s=2.0)
    path = tmp_path / f"{name}_2s.csv"
    rows = [",".join(CSV_COLUMNS)]
    rows += [
        f"{t:.2f}," + ",".join(f"{v:.12g}" for v in pose)
        for t, pose in zip(trajectory.time_s, trajectory.pose)
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture
def short_csv(tmp_path) -> Path:
    return write_short(tmp_path, "one")


@pytest.fixture
def dask_cluster(tmp_path, monkeypatch):
    """A scheduler and two single-threaded worker processes, as on a cluster; dask's scratch
    files (and the campaign client's) under tmp_path."""
    monkeypatch.setenv("DASK_TEMPORARY_DIRECTORY", str(tmp_path / "dask-tmp"))
    scheduler_file = tmp_path / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    logs = open(tmp_path / "dask.log", "w")
    common = {"stdout": logs, "stderr": subprocess.STDOUT, "env": dict(os.environ)}
    scheduler = subprocess.Popen(
        [
            dask,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        **common,
    )
    workers = []
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        workers = [
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                ],
                **common,
            )
            for _ in range(2)
        ]
        yield address
    finally:
        for process in workers + [scheduler]:
            process.terminate()
        for process in workers + [scheduler]:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


def test_a_campaign_runs_on_a_dask_scheduler_given_by_address(dask_cluster, short_csv, tmp_path):
    out = tmp_path / "campaign"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "hybrid_mt_ga.campaign",
            "--trajectory",
            str(short_csv),
            "--variant",
            "nominal",
            "plant_gain_-10",
            *TINY,
            "--scheduler",
            dask_cluster,
            "--output-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"dask scheduler {dask_cluster}" in done.stdout
    records = campaign.read_results(out / "results.jsonl")
    assert sorted(records) == sorted(
        f"{short_csv}|{variant}|tracking_p|{seed}"
        for variant in ("nominal", "plant_gain_-10")
        for seed in (1, 2)
    )
    assert all([lv["level"] for lv in r["levels"]] == ["US", "CCS"] for r in records.values())
    table = (out / "results.md").read_text()
    assert "| nominal | 2 | CCS |" in table and "| plant_gain_-10 | 2 | US |" in table
    # The same seed tuned here, in this process, gives the same gains as on the workers.
    here = campaign.run_task(
        campaign.Task((str(short_csv),), 2, "nominal"), {"population": 6, "generations": 2}, 1
    )
    there = records[f"{short_csv}|nominal|tracking_p|2"]
    assert here["levels"][-1]["gains"] == there["levels"][-1]["gains"]


def test_an_interrupted_campaign_resumes_without_running_what_is_done(short_csv, tmp_path, capsys):
    out = tmp_path / "campaign"
    args = ["--trajectory", str(short_csv), *TINY, "--local", "--output-dir", str(out)]
    assert campaign.main(args) == 0
    results = out / "results.jsonl"
    first, second = results.read_text().splitlines()
    # Interrupted: the second task's line was being written.
    results.write_text(first + "\n" + second[: len(second) // 2])
    capsys.readouterr()
    assert campaign.main(args) == 0
    printed = capsys.readouterr().out
    assert "2 tasks, 1 already in" in printed and "1 to run" in printed
    records = campaign.read_results(results)
    assert len(records) == 2
    before, again = json.loads(second)["levels"], records[json.loads(second)["key"]]["levels"]
    assert [lv["gains"] for lv in again] == [lv["gains"] for lv in before]  # the seed reproduces
    assert [lv["best_cost"] for lv in again] == [lv["best_cost"] for lv in before]
    # Run again: nothing left to do.
    assert campaign.main(args) == 0
    assert "2 already in" in capsys.readouterr().out


def test_a_bad_trajectory_or_seed_count_is_refused_before_any_task(tmp_path, capsys):
    assert campaign.main(["--trajectory", "four", "--local", "--output-dir", str(tmp_path)]) == 2
    assert "four" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        campaign.main(["--seeds", "0", "--local", "--output-dir", str(tmp_path)])
    assert not (tmp_path / "results.jsonl").exists()


def test_several_trajectories_are_one_family_tuned_per_seed(short_csv, tmp_path, capsys):
    two = write_short(tmp_path, "two")
    out = tmp_path / "campaign"
    args = ["--trajectory", str(short_csv), str(two), "--name", "pair", *TINY, "--local"]
    assert campaign.main([*args, "--output-dir", str(out)]) == 0
    records = campaign.read_results(out / "results.jsonl")
    assert sorted(records) == [f"{short_csv}+{two}|nominal|tracking_p|{seed}" for seed in (1, 2)]
    paths = (trajectory_from_csv(short_csv), trajectory_from_csv(two))
    for record in records.values():
        assert record["family"] == [str(short_csv), str(two)] and record["name"] == "pair"
        assert record["usable"] and record["refusal"] == ""
        expected = tuning.tune_loopwise(
            paths, LEVEL_CCS, settings=GASettings(population=6, generations=2, seed=record["seed"])
        )
        final = record["levels"][-1]
        # One gains set over both paths, that of the same tuning here.
        assert final["gains"] == json.loads(json.dumps(expected.gains.as_dict()))
        assert [row["trajectory"] for row in final["per_path"]] == ["one_2s", "two_2s"]
        assert final["per_path"] == expected.levels[-1].per_path
    table = (out / "results.md").read_text()
    assert "| pair | nominal | 2 | CCS | tracking_p |" in table and "| 2 of 2 |" in table
    assert "worst path IAE" in capsys.readouterr().out


def test_a_campaign_whose_seeds_find_nothing_usable_says_so_and_exits_1(
    short_csv, tmp_path, monkeypatch, capsys
):
    # Every task's tuning (a real one) starts at CCS with Kc held at 50, which no certificate
    # accepts whatever Ke the GA tries: no seed can be usable.
    real = tuning.tune_loopwise
    zero = np.zeros(6)
    held = Gains(kc=np.full(6, 50.0), ke=zero, kv=zero, kp=zero)

    def from_unstable_kc(trajectory, up_to_level, **kwargs):
        return real(trajectory, up_to_level, start_level=LEVEL_CCS, fixed=held, **kwargs)

    monkeypatch.setattr(tuning, "tune_loopwise", from_unstable_kc)
    out = tmp_path / "campaign"
    args = ["--trajectory", str(short_csv), *TINY, "--local", "--output-dir", str(out)]
    assert campaign.main(args) == 1
    printed = capsys.readouterr()
    records = campaign.read_results(out / "results.jsonl")
    assert len(records) == 2
    for record in records.values():
        assert not record["usable"]
        assert record["refusal"].startswith("CCS found no usable gains: ")
        assert f"NOT USABLE: {record['refusal']}" in printed.out
    (line,) = [line for line in printed.err.splitlines() if "nothing usable" in line]
    assert line.startswith(
        "tune_campaign: nothing usable for one_2s, variant nominal, law tracking_p: no seed of 2 "
        "found usable gains (best seed 1: CCS found no usable gains: "
    )
    assert "| 0 of 2 |" in (out / "results.md").read_text()
