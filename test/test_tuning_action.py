"""The TuneGains action (/hmt/tune_gains): the gain_tuner server and the tune_gains CLI, run as
their installed executables in real processes over Fast DDS (docs/tuning-action.md).

Every tuning here runs on trajectory one cut to 2 s (a CSV written in tmp_path), a family on it
and trajectory two cut so too, with a tiny GA (population 6, 3 generations unless a test needs
a longer run), so a whole run takes about a second; most of each test's time is process
start-up. Gains that cannot be usable: Kc held at 50 on every axis (fixed_gains), which no
certificate accepts whatever the GA tunes above it.
"""

import json
import math
import signal
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from action_msgs.msg import GoalStatus
from ament_index_python.packages import get_package_prefix

from hybrid_mt_control.control_law import LEVEL_CCPM, LEVEL_CCS, LEVEL_US, Gains
from hybrid_mt_control.trajectories import CSV_COLUMNS, paper_trajectory, trajectory_from_csv
from hybrid_mt_ga import tuner_cli, tuning_report
from hybrid_mt_ga.closed_loop import MachineModel
from hybrid_mt_ga.gains_file import write_gains_file
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import DEFAULT_RANGES, tune_loopwise
from hybrid_mt_ga.tuning_goal import GainArrays, GoalError, GoalFields, resolve_goal

SEED = 3  # all three levels of the 6 x 3 run stay finite (some seeds diverge in CCS)
SMALL = {"population": 6, "generations": 3, "seed": SEED}
LIB = Path(get_package_prefix("hybrid_mt_ga")) / "lib" / "hybrid_mt_ga"


def write_csv(path: Path, trajectory) -> Path:
    lines = [",".join(CSV_COLUMNS)]
    lines += [
        ",".join(repr(float(v)) for v in (t, *pose))
        for t, pose in zip(trajectory.time_s, trajectory.pose)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


#: Generations of a run that must still be going when the test acts on it (each generation of
#: population 6 on the 2 s trajectory takes a few milliseconds with the compiled simulator).
LONG_RUN = 100000


@pytest.fixture
def short_csv(tmp_path) -> Path:
    return write_csv(tmp_path / "one_2s.csv", paper_trajectory("one", duration_s=2.0))


@pytest.fixture
def short_two_csv(tmp_path) -> Path:
    return write_csv(tmp_path / "two_2s.csv", paper_trajectory("two", duration_s=2.0))


#: Kc that no certificate accepts (axis z's loop is unstable at rest): held, nothing is usable.
UNSTABLE_KC = [50.0] * 6


def us_gains(kc, kp=0.0) -> Gains:
    """Gains of US alone: Kc (and Kp) on every axis, Ke = Kv = 0."""
    zero = np.zeros(6)
    return Gains(kc=np.broadcast_to(kc, 6).copy(), ke=zero, kv=zero, kp=np.full(6, kp))


class Server:
    def __init__(self, env, log_path: Path):
        self.log_path = log_path
        self._log = log_path.open("w")
        self.process = subprocess.Popen(
            [str(LIB / "gain_tuner")], env=env, stdout=self._log, stderr=subprocess.STDOUT
        )

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


@pytest.fixture
def gain_tuner(ros_env, tmp_path):
    server = Server(ros_env, tmp_path / "gain_tuner.log")
    yield server
    server.stop()


def run_cli(env, *args, timeout_s=60.0):
    return subprocess.run(
        [str(LIB / "tune_gains"), *map(str, args)],
        env=env,
        text=True,
        capture_output=True,
        timeout=timeout_s,
    )


def small_cli_args(csv: Path, out: Path):
    return [
        "--trajectory",
        csv,
        "--population",
        6,
        "--generations",
        3,
        "--seed",
        SEED,
        "--output-dir",
        out,
    ]


def summaries_without_wall_times(tmp_path: Path, name: str) -> tuple[dict, dict]:
    """The JSON summaries ``name`` tune_gains wrote under action/ and tune_offline under
    offline/, without their wall times (the only figures two runs of one tuning differ in)."""
    docs = [json.loads((tmp_path / d / name).read_text()) for d in ("action", "offline")]
    for doc in docs:
        for level in doc["levels"]:
            level.pop("wall_time_s")
        doc.pop("wall_time_s")
    return docs[0], docs[1]


def by_kind(records, kind):
    return [r for r in records if r["kind"] == kind]


def as_lists(gains):
    return {name: [float(v) for v in getattr(gains, name)] for name in ("kc", "ke", "kv", "kp")}


# -- goal, feedback, result --------------------------------------------------------------------


@pytest.mark.graph
def test_goal_feedback_and_result_equal_the_in_process_tuner(gain_tuner, start_peer, short_csv):
    goal = {"trajectory": str(short_csv), "control_level": 255, **SMALL}
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    assert by_kind(records, "accepted") == [{"kind": "accepted", "accepted": True}]

    expected = tune_loopwise(
        trajectory_from_csv(short_csv),
        LEVEL_CCPM,
        DEFAULT_RANGES,
        GASettings(population=6, generations=3, seed=SEED),
        MachineModel(),
        20,
    )
    feedback = by_kind(records, "feedback")
    assert [(f["level"], f["generation"]) for f in feedback] == [
        (level, g) for level in (0, 1, 2) for g in (1, 2, 3)
    ]  # exactly one per generation
    assert {f["generations"] for f in feedback} == {3}
    for level in expected.levels:
        mine = [f for f in feedback if f["level"] == level.level]
        assert [f["best_cost"] for f in mine] == [r.best_cost for r in level.history]
        assert [f["mean_cost"] for f in mine] == [r.mean_cost for r in level.history]
        assert [f["best_cost_so_far"] for f in mine] == [r.best_cost_so_far for r in level.history]
        assert [f["evaluations"] for f in mine] == [6, 12, 18]
        if not level.incumbent_kept:  # the GA's best so far = the level's result
            assert mine[-1]["best_gains"] == as_lists(level.gains)

    (result,) = by_kind(records, "result")
    assert result["status"] == GoalStatus.STATUS_SUCCEEDED
    assert result["success"] and result["message"] == "tuned trajectory one_2s: US, CCS, CCPM"
    assert result["gains"] == as_lists(expected.gains)  # exactly equal
    assert [lv["control_level"] for lv in result["levels"]] == [0, 1, 2]
    for got, want in zip(result["levels"], expected.levels):
        assert got["gains"] == as_lists(want.gains)
        assert got["iae_position_mm"] == want.iae_position_mm
        assert got["iae_orientation_rad"] == want.iae_orientation_rad
        assert got["er_max_position_mm"] == want.er_max_position_mm
        assert got["best_cost"] == want.best_cost
        assert (
            got["evaluations"] == want.evaluations == 20
        )  # 18 members, the incumbent, the result
        assert got["gains_on_bound"] == want.gains_on_bound
        # The server tunes with the offline tuner's robustness rules, and says so.
        assert got["allocation_check"] == list(want.allocation_check) == [0.5, 0.0]
        assert got["late_command_check"] is want.late_command_check is True
        assert math.isfinite(got["iae_position_mm"])
    assert result["evaluations"] == expected.evaluations == 60
    assert result["gains_on_bound"] == [g for lv in expected.levels for g in lv.gains_on_bound]
    assert result["wall_time_s"] > 0.0


@pytest.mark.graph
def test_a_family_goal_tunes_one_gains_set_with_each_paths_figures(
    gain_tuner, start_peer, short_csv, short_two_csv
):
    goal = {"trajectories": [str(short_csv), str(short_two_csv)], "control_level": 255, **SMALL}
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    expected = tune_loopwise(
        (trajectory_from_csv(short_csv), trajectory_from_csv(short_two_csv)),
        LEVEL_CCPM,
        settings=GASettings(population=6, generations=3, seed=SEED),
    )
    assert expected.usable
    (result,) = by_kind(records, "result")
    assert result["status"] == GoalStatus.STATUS_SUCCEEDED
    assert result["success"] and result["usable"] and result["refusal"] == ""
    assert result["message"] == "tuned family one_2s+two_2s: US, CCS, CCPM"
    assert result["gains"] == as_lists(expected.gains)  # one set for both paths
    for got, want in zip(result["levels"], expected.levels, strict=True):
        assert got["per_path"] == want.per_path  # each path's figures, exactly
        assert [row["trajectory"] for row in got["per_path"]] == ["one_2s", "two_2s"]
        assert got["iae_position_mm"] == max(r["iae_position_mm"] for r in want.per_path)
        assert got["distinct_genomes"] == want.distinct_genomes > 0
        assert got["usable"] and got["best_cost"] == want.best_cost
    assert "accepted goal: family one_2s+two_2s" in gain_tuner.log()


@pytest.mark.graph
def test_a_goal_whose_gains_are_not_usable_ends_without_success_and_says_why(
    gain_tuner, start_peer, short_csv
):
    goal = {
        "trajectory": str(short_csv),
        "control_level": 255,
        "fixed_gains": {"kc": UNSTABLE_KC},
        "population": 6,
        "generations": 1,
        "seed": SEED,
    }
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    expected = tune_loopwise(
        trajectory_from_csv(short_csv),
        LEVEL_CCPM,
        settings=GASettings(population=6, generations=1, seed=SEED),
        start_level=LEVEL_CCS,
        fixed=us_gains(UNSTABLE_KC),
    )
    reason = tuning_report.refusal_of(expected)
    assert not expected.usable and reason.startswith("CCS found no usable gains: ")
    (result,) = by_kind(records, "result")
    assert result["status"] == GoalStatus.STATUS_ABORTED
    assert not result["success"] and not result["usable"]
    assert result["message"] == f"nothing usable: {reason}" and result["refusal"] == reason
    assert [lv["control_level"] for lv in result["levels"]] == [1, 2]  # still there, to judge
    assert not any(lv["usable"] for lv in result["levels"])
    assert all(lv["certificate_refusal"] for lv in result["levels"])
    assert result["gains"] == as_lists(expected.gains)
    assert f"nothing usable: {reason}" in gain_tuner.log()


# -- cancel ------------------------------------------------------------------------------------


@pytest.mark.graph
def test_cancel_returns_the_best_so_far_and_a_second_goal_is_rejected(
    gain_tuner, start_peer, short_csv
):
    n = 20  # generations per level: CCS has 18 left when the cancel is sent
    goal = {
        "trajectory": str(short_csv),
        "control_level": 255,
        "population": 6,
        "generations": n,
        "seed": SEED,
    }
    client = start_peer("tuning_client.py", json.dumps(goal), "--cancel-at", 1, 2, "--second-goal")
    rc, records, err = client.finish()
    assert rc == 0, err + gain_tuner.log()
    assert by_kind(records, "second_accepted") == [{"kind": "second_accepted", "accepted": False}]
    (result,) = by_kind(records, "result")
    assert result["status"] == GoalStatus.STATUS_CANCELED
    assert not result["success"] and result["message"] == "cancelled"
    levels = result["levels"]
    assert [lv["control_level"] for lv in levels] == [0, 1]  # US done, CCS cut short
    assert levels[0]["evaluations"] == 6 * n + 2  # + the incumbent and the result
    assert 6 * 2 + 2 <= levels[1]["evaluations"] < 6 * n + 2
    assert result["evaluations"] == levels[0]["evaluations"] + levels[1]["evaluations"]
    assert result["gains"] == levels[1]["gains"]
    assert all(math.isfinite(v) for family in result["gains"].values() for v in family)
    assert any(v != 0.0 for v in result["gains"]["ke"])  # CCS's best so far, not zeros
    feedback = by_kind(records, "feedback")
    assert feedback[-1]["level"] == 1 and feedback[-1]["best_gains"] == result["gains"]
    assert len(feedback) == n + (levels[1]["evaluations"] - 1) // 6
    log = gain_tuner.log()
    assert "rejected goal" in log and "busy: one goal at a time" in log


# -- invalid goals -----------------------------------------------------------------------------


def fields(csv: Path, **changes) -> GoalFields:
    return GoalFields(**{"trajectory": str(csv), **SMALL, **changes})


def test_zero_fields_mean_the_paper_defaults(short_csv):
    job = resolve_goal(GoalFields(trajectory=str(short_csv)))
    s = job.settings
    assert (s.population, s.generations, s.pc, s.pm, s.elitism, s.seed) == (
        40,
        60,
        0.85,
        0.006,
        0,
        0,
    )
    assert job.bits_per_gain == 20 and job.ranges == DEFAULT_RANGES
    assert (job.start_level, job.up_to_level, job.fixed) == (LEVEL_US, LEVEL_CCPM, None)
    assert job.law == "tracking_p" and "law tracking_p" in job.describe()  # empty: the default
    assert resolve_goal(fields(short_csv, law="paper")).law == "paper"
    assert resolve_goal(fields(short_csv, law="tracking_p")).law == "tracking_p"
    assert resolve_goal(fields(short_csv, control_level=1)).levels == [0, 1]
    assert resolve_goal(fields(short_csv, control_level=0)).levels == [0]
    held = resolve_goal(fields(short_csv, fixed_gains=GainArrays(kc=[5.0, 5.0, 2.0, 0, 0, 0])))
    assert held.levels == [1, 2] and list(held.fixed.kc) == [5.0, 5.0, 2.0, 0.0, 0.0, 0.0]
    # Kp goes with Kc: fixed Kc and Kp start at CCS, and Kp is held.
    held = resolve_goal(
        fields(short_csv, fixed_gains=GainArrays(kc=[5.0] * 6, kp=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    )
    assert held.levels == [1, 2] and list(held.fixed.kp) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


@pytest.mark.parametrize(
    "changes, reason",
    [
        ({"trajectory": "four"}, "unknown trajectory 'four'"),
        ({"trajectory": "/no/such/path.csv"}, "no such CSV file"),
        ({"trajectory": ""}, "trajectory must be one of"),
        ({"population": 1}, "population must be >= 2"),
        ({"crossover_rate": 1.5}, "crossover_rate (Pc) must be a probability in [0, 1]"),
        ({"crossover_rate": math.nan}, "crossover_rate (Pc) must be a probability"),
        ({"mutation_rate": -0.1}, "mutation_rate (Pm) must be a probability"),
        ({"control_level": 3}, "control_level must be 0 (US), 1 (CCS), 2 (CCPM) or 255"),
        ({"bits_per_gain": 53}, "bits_per_gain must be in 1..40"),
        ({"elitism": 6}, "elitism must be smaller than the population"),
        ({"range_min": GainArrays(kc=[30.0] * 6)}, "range_min.kc > range_max.kc for x, y, z"),
        ({"range_max": GainArrays(ke=[math.inf] * 6)}, "range_max.ke is not finite"),
        (
            {"range_min": GainArrays(kv=[5.0] * 6), "range_max": GainArrays(kv=[5.0] * 6)},
            "search range of kv: kv_x: need lower < upper",
        ),
        ({"fixed_gains": GainArrays(ke=[1.0] * 6)}, "fixed_gains must give Kc, or Kc and Ke"),
        ({"fixed_gains": GainArrays(kc=[1.0] * 6), "control_level": 0}, "nothing to tune"),
        (
            {"fixed_gains": GainArrays(kp=[1.0] * 6), "control_level": 0},
            "nothing to tune: fixed_gains already holds kp",
        ),
        ({"fixed_gains": GainArrays(kv=[1.0] * 6)}, "fixed_gains must give Kc, or Kc and Ke"),
        ({"law": "pid"}, "law must be tracking_p or paper (empty = tracking_p), got 'pid'"),
        ({"law": 3}, "law must be tracking_p or paper"),
        (
            {"law": "paper", "fixed_gains": GainArrays(kc=[1.0] * 6, kp=[2.0] * 6)},
            "fixed_gains.kp must be zero under law paper",
        ),
        (
            {"range_min": GainArrays(kp=[5.0] * 6), "range_max": GainArrays(kp=[5.0] * 6)},
            "search range of kp: kp_x: need lower < upper",
        ),
    ],
)
def test_invalid_goals_are_refused_with_a_reason(short_csv, changes, reason):
    with pytest.raises(GoalError) as error:
        resolve_goal(fields(short_csv, **changes))
    assert reason in str(error.value)


def test_a_family_goal_is_read_and_checked_path_by_path(short_csv, short_two_csv, tmp_path):
    job = resolve_goal(fields("", trajectories=[str(short_csv), str(short_two_csv)]))
    assert [p.name for p in job.paths] == ["one_2s", "two_2s"]
    assert job.specs == (str(short_csv), str(short_two_csv)) and job.name == "one_2s+two_2s"
    assert job.describe().startswith(f"family one_2s+two_2s ({short_csv}, {short_two_csv})")
    one = resolve_goal(fields(short_csv))
    assert one.label == "trajectory one_2s" and len(one.paths) == 1
    still = paper_trajectory("one", duration_s=2.0)
    still = replace(still, pose=np.repeat(still.pose[:1], still.n_samples, axis=0))
    still_csv = write_csv(tmp_path / "still.csv", still)
    with pytest.raises(GoalError, match=r"trajectories\[1\] '.*still.csv' never moves"):
        resolve_goal(fields("", trajectories=[str(short_csv), str(still_csv)]))


@pytest.mark.parametrize(
    "changes, reason",
    [
        (
            {"trajectories": ["two"]},
            "give trajectory (one path) or trajectories (a family), not both: got trajectory",
        ),
        ({"trajectory": "", "trajectories": ["one", "one"]}, "trajectories[1] 'one' is already"),
        (
            {"trajectory": "", "trajectories": ["one", "four"]},
            "trajectories[1]: unknown trajectory",
        ),
        ({"trajectory": "", "trajectories": ["one", " "]}, "trajectories[1] must be one of"),
        ({"trajectory": "", "trajectories": "one"}, "trajectories must be a list of strings"),
        (
            {"trajectory": "", "trajectories": ["/no/such.csv"]},
            "trajectories[0]: unknown trajectory '/no/such.csv'",
        ),
    ],
)
def test_invalid_family_goals_are_refused_naming_the_field(short_csv, changes, reason):
    with pytest.raises(GoalError) as error:
        resolve_goal(fields(short_csv, **changes))
    assert reason in str(error.value)


def test_the_cli_sends_several_trajectories_as_a_family_and_holds_a_gains_file(
    short_csv, tmp_path
):
    from hybrid_mt_ga import tune_gains_cli

    args = tune_gains_cli.parse_args(["--trajectory", "one", str(short_csv), "--name", "pair"])
    goal = tune_gains_cli.goal_fields(args)
    assert goal.trajectory == "" and goal.trajectories == ["one", str(short_csv)]
    assert list(tune_gains_cli.goal_message(goal).trajectories) == ["one", str(short_csv)]
    assert tune_gains_cli.goal_fields(tune_gains_cli.parse_args([])).trajectory == "three"
    held = tmp_path / "us.yaml"
    write_gains_file(held, us_gains(0.5, kp=2.0), LEVEL_US, "US")
    args = tune_gains_cli.parse_args(["--trajectory", str(short_csv), "--fixed-gains", str(held)])
    job = resolve_goal(tune_gains_cli.goal_fields(args))
    assert job.levels == [1, 2] and list(job.fixed.kp) == [2.0] * 6
    write_gains_file(held, us_gains(0.5), LEVEL_CCPM, "CCPM")
    args = tune_gains_cli.parse_args(["--trajectory", str(short_csv), "--fixed-gains", str(held)])
    with pytest.raises(GoalError, match="holds CCPM already: nothing left to tune"):
        tune_gains_cli.goal_fields(args)


def test_the_cli_writes_usable_gains_or_with_force_the_levels_before_the_unusable(short_csv):
    from hybrid_mt_ga.tune_gains_cli import written_outcome

    tuned = tune_loopwise(
        trajectory_from_csv(short_csv), LEVEL_US, settings=GASettings(population=6, generations=1)
    )
    assert tuned.usable and written_outcome(tuned, force=False) == (tuned, "")
    refused = replace(tuned.levels[0], level=LEVEL_CCS, certificate_refusal="axis z: unstable")
    partial = replace(tuned, levels=[tuned.levels[0], refused])
    reason = "CCS found no usable gains: no certificate (axis z: unstable)"
    assert written_outcome(partial, force=False) == (None, reason)
    written, why = written_outcome(partial, force=True)
    assert why == reason and written.levels == [tuned.levels[0]]
    assert written_outcome(replace(partial, levels=[refused]), force=True) == (None, reason)


def test_the_cli_goal_carries_the_law_and_every_gain_family(short_csv):
    from hybrid_mt_ga import tune_gains_cli

    assert tune_gains_cli.parse_args([]).law == "tracking_p"
    args = tune_gains_cli.parse_args(["--trajectory", str(short_csv), "--law", "paper"])
    goal = tune_gains_cli.goal_fields(args)
    assert goal.law == "paper" and resolve_goal(goal).law == "paper"
    goal.fixed_gains = GainArrays(kc=[1.0] * 6, kp=[2.0] * 6)
    goal.range_max = GainArrays(kp=[9.0] * 6)
    msg = tune_gains_cli.goal_message(goal)
    assert msg.law == "paper" and list(msg.fixed_gains.kp) == [2.0] * 6
    assert list(msg.fixed_gains.kc) == [1.0] * 6 and list(msg.range_max.kp) == [9.0] * 6


def test_unreachable_and_off_period_trajectories_are_refused(tmp_path):
    high = paper_trajectory("one", duration_s=2.0, z_datum_mm=60.0)  # legs beyond the stroke
    with pytest.raises(GoalError, match="is not reachable: .*exceeds stroke max"):
        resolve_goal(fields(write_csv(tmp_path / "high.csv", high)))
    slow = paper_trajectory("one", period_s=0.04, duration_s=2.0)
    with pytest.raises(GoalError, match="sampled every 0.04 s, the control period is 0.02 s"):
        resolve_goal(fields(write_csv(tmp_path / "slow.csv", slow)))


@pytest.mark.graph
def test_invalid_goal_is_refused_by_the_cli_and_rejected_by_the_server(
    gain_tuner, start_peer, ros_env, short_csv, tmp_path
):
    out = tmp_path / "out"
    cli = run_cli(ros_env, *small_cli_args(short_csv, out), "--pc", 1.5)
    assert cli.returncode == 2
    assert "invalid goal: crossover_rate (Pc) must be a probability in [0, 1]" in cli.stderr
    assert "1.5" in cli.stderr and not out.exists()

    # Sent anyway (the test client does not validate), the server rejects it with the reason
    # in its log and on /diagnostics.
    goal = {"trajectory": str(short_csv), "crossover_rate": 1.5, **SMALL}
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    assert by_kind(records, "accepted") == [{"kind": "accepted", "accepted": False}]
    (diag,) = by_kind(records, "diagnostics")
    assert diag["last_rejection"].startswith("crossover_rate (Pc) must be a probability")
    assert diag["goals_rejected"] == 1 and diag["level"] == 1  # WARN
    assert "rejected goal" in gain_tuner.log() and "crossover_rate (Pc)" in gain_tuner.log()


@pytest.mark.graph
def test_the_server_refuses_an_unknown_law_and_tunes_the_papers_law_on_request(
    gain_tuner, start_peer, short_csv
):
    goal = {"trajectory": str(short_csv), "control_level": 0, "law": "pid", **SMALL}
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    assert by_kind(records, "accepted") == [{"kind": "accepted", "accepted": False}]
    (diag,) = by_kind(records, "diagnostics")
    assert diag["last_rejection"].startswith("law must be tracking_p or paper")
    assert "'pid'" in diag["last_rejection"]

    # Seed 1: with the paper's law (no Kp) 6 x 3 members of seed 3 include none with a
    # certificate, and a tuning without usable gains ends ABORTED (tested above).
    goal["law"], goal["seed"] = "paper", 1
    rc, records, err = start_peer("tuning_client.py", json.dumps(goal)).finish()
    assert rc == 0, err + gain_tuner.log()
    (result,) = by_kind(records, "result")
    assert result["status"] == GoalStatus.STATUS_SUCCEEDED
    expected = tune_loopwise(
        trajectory_from_csv(short_csv),
        LEVEL_US,
        settings=GASettings(population=6, generations=3, seed=1),
        law="paper",
    )
    assert expected.usable
    assert result["gains"] == as_lists(expected.gains) and result["gains"]["kp"] == [0.0] * 6
    assert all(f["best_gains"]["kp"] == [0.0] * 6 for f in by_kind(records, "feedback"))


def test_cli_without_a_server_exits_2_after_the_timeout(ros_env, short_csv, tmp_path):
    cli = run_cli(ros_env, *small_cli_args(short_csv, tmp_path / "out"), "--timeout", 0.5)
    assert cli.returncode == 2
    assert "no action server on /hmt/tune_gains within 0.5 s" in cli.stderr


# -- the tune_gains CLI ------------------------------------------------------------------------


@pytest.mark.graph
def test_cli_writes_nothing_and_exits_1_when_nothing_is_usable(
    gain_tuner, ros_env, short_csv, tmp_path
):
    held = tmp_path / "unstable_us.yaml"
    write_gains_file(held, us_gains(UNSTABLE_KC), LEVEL_US, "Kc no certificate takes")
    out = tmp_path / "out"
    cli = run_cli(
        ros_env, *small_cli_args(short_csv, out), "--fixed-gains", held, "--generations", 1
    )
    assert cli.returncode == 1, cli.stderr + gain_tuner.log()
    lines = [line for line in cli.stderr.splitlines() if "nothing usable" in line]
    assert len(lines) == 1 and lines[0].startswith(
        "tune_gains: nothing usable for one_2s: CCS found no usable gains: "
    )
    assert lines[0].endswith("; nothing written")  # no level before it: --force has none either
    assert "NOT USABLE" in cli.stdout
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.graph
def test_cli_tunes_a_family_and_writes_what_tune_offline_writes(
    gain_tuner, ros_env, short_csv, short_two_csv, tmp_path
):
    common = ["--population", 6, "--generations", 3, "--seed", SEED, "--name", "pair"]
    paths = ["--trajectory", short_csv, short_two_csv]
    cli = run_cli(ros_env, *paths, *common, "--output-dir", tmp_path / "action")
    assert cli.returncode == 0, cli.stderr + gain_tuner.log()
    assert "tuned family one_2s+two_2s: US, CCS, CCPM" in cli.stdout
    assert "one_2s: IAE" in cli.stdout and "two_2s: IAE" in cli.stdout  # each path's figures
    offline = [*map(str, paths + common), "--output-dir", str(tmp_path / "offline"), "--quiet"]
    assert tuner_cli.main(offline) == 0
    gains = [
        yaml.safe_load((tmp_path / d / "gains_pair.yaml").read_text())
        for d in ("action", "offline")
    ]
    assert gains[0] == gains[1]
    mine, theirs = summaries_without_wall_times(tmp_path, "tuning_pair.json")
    assert mine["family"] == ["one_2s", "two_2s"] and mine["usable"]
    assert [row["trajectory"] for row in mine["levels"][-1]["per_path"]] == ["one_2s", "two_2s"]
    assert {r["run"].split(":")[0] for r in mine["robustness"]} == {"one_2s", "two_2s"}
    assert {k: v for k, v in mine.items() if k in theirs} == theirs


@pytest.mark.graph
def test_cli_writes_the_same_yaml_and_summary_as_tune_offline(
    gain_tuner, ros_env, short_csv, tmp_path
):
    cli = run_cli(ros_env, *small_cli_args(short_csv, tmp_path / "action"))
    assert cli.returncode == 0, cli.stderr + gain_tuner.log()
    assert cli.stderr.count("generation") == 9  # one progress line per generation (not a tty)
    document = yaml.safe_load((tmp_path / "action" / "gains_one_2s.yaml").read_text())
    assert list(document) == ["ccpm_controller"]
    assert list(document["ccpm_controller"]) == ["ros__parameters"]
    params = document["ccpm_controller"]["ros__parameters"]
    assert set(params) == {"control_level", "kc", "ke", "kv", "kp"}
    assert params["control_level"] == "CCPM"
    assert all(
        len(params[k]) == 6 and all(math.isfinite(v) for v in params[k])
        for k in ("kc", "ke", "kv", "kp")
    )
    assert any(v > 0.0 for v in params["kp"])  # the default law profile, tracking_p

    assert (
        tuner_cli.main(
            [
                "--trajectory",
                str(short_csv),
                "--population",
                "6",
                "--generations",
                "3",
                "--seed",
                str(SEED),
                "--output-dir",
                str(tmp_path / "offline"),
                "--quiet",
            ]
        )
        == 0
    )
    offline = yaml.safe_load((tmp_path / "offline" / "gains_one_2s.yaml").read_text())
    assert document == offline

    mine, theirs = summaries_without_wall_times(tmp_path, "tuning_one_2s.json")
    assert mine["status"] == "succeeded" and mine["success"] and not mine["cancelled"]
    assert {k: v for k, v in mine.items() if k in theirs} == theirs


@pytest.mark.graph
def test_cli_ctrl_c_cancels_writes_the_best_so_far_and_a_busy_server_says_why(
    gain_tuner, ros_env, short_csv, tmp_path
):
    out = tmp_path / "out"
    process = subprocess.Popen(
        [
            str(LIB / "tune_gains"),
            "--trajectory",
            str(short_csv),
            "--population",
            "6",
            "--generations",
            str(LONG_RUN),
            "--seed",
            str(SEED),
            "--output-dir",
            str(out),
        ],
        env=ros_env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        lines = []
        for line in process.stderr:  # progress lines, one per generation
            lines.append(line)
            if f"generation   3/{LONG_RUN}" in line:
                break
        # While it runs, a second goal is rejected; the CLI shows the reason from /diagnostics.
        busy = run_cli(ros_env, *small_cli_args(short_csv, tmp_path / "busy"))
        process.send_signal(signal.SIGINT)
        stdout, rest = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    stderr = "".join(lines) + rest
    assert busy.returncode == 2, busy.stderr
    assert "goal rejected by the server: busy: one goal at a time" in busy.stderr
    assert process.returncode == 1, stderr + gain_tuner.log()
    assert "cancelling; waiting for the best gains so far" in stderr
    assert "goal cancelled: cancelled (best gains so far written, US reached)" in stderr
    text = (out / "gains_one_2s.yaml").read_text()
    assert "CANCELLED in US" in text
    params = yaml.safe_load(text)["ccpm_controller"]["ros__parameters"]
    assert params["control_level"] == "US" and any(v > 0.0 for v in params["kc"])
    summary = json.loads((out / "tuning_one_2s.json").read_text())
    assert summary["cancelled"] and summary["status"] == "cancelled"
    assert [lv["level"] for lv in summary["levels"]] == ["US"]
    assert summary["levels"][0]["stop_reason"] == "cancelled"
    assert 3 <= len(summary["levels"][0]["history_best_cost"]) < LONG_RUN


@pytest.mark.graph
def test_server_shutdown_aborts_the_goal_with_the_best_so_far(
    gain_tuner, ros_env, short_csv, tmp_path
):
    process = subprocess.Popen(
        [
            str(LIB / "tune_gains"),
            "--trajectory",
            str(short_csv),
            "--population",
            "6",
            "--generations",
            str(LONG_RUN),
            "--seed",
            str(SEED),
            "--output-dir",
            str(tmp_path),
        ],
        env=ros_env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        lines = []
        for line in process.stderr:
            lines.append(line)
            if f"generation   3/{LONG_RUN}" in line:
                break
        gain_tuner.process.send_signal(signal.SIGINT)
        _, rest = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    stderr = "".join(lines) + rest
    assert process.returncode == 1, stderr + gain_tuner.log()
    assert (
        "goal aborted: aborted: gain_tuner is shutting down (best gains so far written" in stderr
    )
    assert gain_tuner.process.wait(timeout=15) == 0
    summary = json.loads((tmp_path / "tuning_one_2s.json").read_text())
    assert summary["status"] == "aborted" and [lv["level"] for lv in summary["levels"]] == ["US"]
