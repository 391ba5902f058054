"""tune_campaign through a dask scheduler and workers started here as separate processes, and a
campaign that resumes after an interruption (a torn last line included)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hybrid_mt_control.trajectories import CSV_COLUMNS, paper_trajectory
from hybrid_mt_ga import campaign

pytestmark = pytest.mark.graph
TINY = ["--population", "6", "--generations", "2", "--level", "CCS", "--seeds", "2"]


@pytest.fixture
def short_csv(tmp_path) -> Path:
    trajectory = paper_trajectory("one", duration_s=2.0)
    path = tmp_path / "one_2s.csv"
    rows = [",".join(CSV_COLUMNS)]
    rows += [
        f"{t:.2f}," + ",".join(f"{v:.12g}" for v in pose)
        for t, pose in zip(trajectory.time_s, trajectory.pose)
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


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
        campaign.Task(str(short_csv), 2, "nominal"), {"population": 6, "generations": 2}, 1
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
