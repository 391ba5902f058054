"""The runner as a new user meets it: bad settings refused before anything starts, a node that
dies named with its reason, a realtime run that ends with a summary.

Every case runs the runner as a user does (``python -m hybrid_mt_bringup.runner``) in its own
process; an independent observer (test/programs/startup_observer.py: rclpy and the message
packages only) records the command topics in the same ROS domain.
"""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

pytestmark = pytest.mark.graph

RUNNER = [sys.executable, "-m", "hybrid_mt_bringup.runner"]
CSV_HEADER = "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n"
UNCERTIFIED = Path(__file__).parent / "fixtures" / "gains_three_2884bd6.yaml"
#: A generous bound for the fault paths (they once took 61 s); the figures are printed.
CONSOLE_BOUND_S = 10.0


def shipped_gains() -> str:
    from ament_index_python.packages import get_package_share_directory

    return str(Path(get_package_share_directory("hybrid_mt_bringup")) / "config/gains_one.yaml")


def write_csv(path: Path, edit=None, z_rate_mm_s: float = 0.0) -> str:
    t = np.arange(0.0, 2.0, 0.02)
    rows = [f"{s:.2f},{np.sin(s):.4f},0,{257.5 + z_rate_mm_s * s:.3f},0,0,0" for s in t]
    if edit:
        edit(rows)
    path.write_text(CSV_HEADER + "\n".join(rows) + "\n")
    return str(path)


def test_bad_settings_are_refused_in_one_line_before_any_node_starts(ros_env, observer, tmp_path):
    gains = shipped_gains()
    bag = tmp_path / "existing_bag"
    bag.mkdir()

    def nan(rows):
        rows[30] = rows[30].replace(",0,257.5", ",nan,257.5", 1)

    def ragged(rows):
        rows[40] = "0.80,1,2"

    cases = [
        (["trajectory:=four"], "trajectory"),
        (["control_level:=XYZ"], "control_level"),
        ([f"gains_file:={tmp_path / 'missing.yaml'}"], "gains_file"),
        ([f"trajectory:={write_csv(tmp_path / 'nan.csv', nan)}", f"gains_file:={gains}"], "traj"),
        ([f"trajectory:={write_csv(tmp_path / 'r.csv', ragged)}", f"gains_file:={gains}"], "traj"),
        (
            [
                f"trajectory:={write_csv(tmp_path / 'z.csv', z_rate_mm_s=100)}",
                f"gains_file:={gains}",
            ],
            "traj",
        ),
        # Gains without a stability certificate (issue 25): the fixture of commit 2884bd6.
        ([f"gains_file:={UNCERTIFIED}"], "gains_file"),
        (["allocation_strategy:=best"], "allocation_strategy"),
        (["allocation_seed:=abc"], "allocation_seed"),
        (["record:=true", f"bag_path:={bag}"], "bag_path"),
        (["driver_package:=no_such_driver"], "driver_package"),
        (["clock_mode:=realtime", "process_niceness:=-21"], "process_niceness"),
    ]
    took = []
    try:
        for k, (arguments, named) in enumerate(cases):
            logs = tmp_path / f"logs_{k}"
            began = time.monotonic()
            run = subprocess.run(
                RUNNER + arguments + ["--until-finished", "--log-dir", str(logs)],
                env=ros_env,
                capture_output=True,
                text=True,
                timeout=120,
            )
            took.append(time.monotonic() - began)
            lines = run.stderr.strip().splitlines()
            assert run.returncode == 2, (arguments, run.stdout, run.stderr)
            assert len(lines) == 1 and lines[0].startswith("runner: error: " + named), lines
            assert "Traceback" not in run.stderr + run.stdout
            assert "started" not in run.stdout and not logs.exists(), arguments
            if str(UNCERTIFIED) in arguments[0]:
                assert "no stability certificate" in lines[0] and "axis alpha" in lines[0], lines
    finally:
        counts = observer.counts()
    print(f"refusals took {min(took):.2f}-{max(took):.2f} s (median {np.median(took):.2f} s)")
    assert max(took) < CONSOLE_BOUND_S
    assert not any(counts.values()), counts


def runner_children(runner: subprocess.Popen) -> dict[str, psutil.Process]:
    found = {}
    for child in psutil.Process(runner.pid).children():
        for part in child.cmdline():
            if "/lib/" in part:
                found[Path(part).name] = child
    return found


def wait_for_log(path: Path, text: str, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.1)
    raise AssertionError(f"{path} never said {text!r}")


def test_a_node_killed_mid_run_stops_the_graph_and_is_named(ros_env, tmp_path):
    logs = tmp_path / "logs"
    runner = subprocess.Popen(
        RUNNER
        + ["trajectory:=three", "clock_mode:=realtime", "allocation_strategy:=exact"]
        + ["--until-finished", "--log-dir", str(logs)],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for_log(logs / "ccpm_controller.log", "starting the path")
        children = runner_children(runner)
        children["trajectory_generator"].kill()
        killed = time.monotonic()
        out, err = runner.communicate(timeout=60)
        took = time.monotonic() - killed
    finally:
        if runner.poll() is None:
            runner.kill()
    print(f"runner exited {took:.2f} s after the kill")
    assert runner.returncode != 0
    assert "runner: error: trajectory_generator was killed by SIGKILL" in err, err
    assert "Traceback" not in out + err
    assert took < CONSOLE_BOUND_S
    assert not any(p.is_running() and p.status() != "zombie" for p in children.values())


def test_a_node_that_refuses_its_parameters_is_named_with_its_reason(ros_env, tmp_path):
    from hybrid_mt_bringup.runner import default_launch_file

    # A launch file whose splitter takes, from a parameter file of its own (the preflight
    # checks the launch's name/value parameters, the machine and the gains file, not others),
    # a probe period its declared range refuses: the node refuses it at its own start-up.
    launch = Path(default_launch_file()).read_text()
    budget = '$(eval \'2.0 if \\"$(var clock_mode)\\" == \\"lockstep\\" else 0.005\')'
    assert budget in launch
    extra = tmp_path / "splitter.yaml"
    extra.write_text("ik_splitter:\n  ros__parameters:\n    allocation_probe_s: -1.0\n")
    bad = tmp_path / "bad.launch.yaml"
    bad.write_text(
        launch.replace(
            f'    - {{name: allocation_budget_s, value: "{budget}"}}',
            f'    - {{name: allocation_budget_s, value: "{budget}"}}\n    - {{from: {extra}}}',
        )
    )
    assert str(extra) in bad.read_text()
    logs = tmp_path / "logs"
    run = subprocess.run(
        RUNNER + ["--launch-file", str(bad), "--until-finished", "--log-dir", str(logs)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    # The node's last words are its exit: the runner's must follow within the bound.
    took = time.time() - (logs / "ik_splitter.log").stat().st_mtime
    print(f"runner exited {took:.2f} s after the splitter's last log line")
    assert run.returncode != 0
    lines = [line for line in run.stderr.splitlines() if "ik_splitter exited" in line]
    assert len(lines) == 1 and "status 2" in lines[0] and "allocation_probe_s" in lines[0], (
        run.stderr
    )
    assert "Traceback" not in run.stdout + run.stderr
    assert took < CONSOLE_BOUND_S


def test_a_realtime_run_ends_with_a_summary_of_what_went_wrong(ros_env, tmp_path):
    run = subprocess.run(
        RUNNER
        + ["trajectory:=one", "clock_mode:=realtime", "allocation_strategy:=exact"]
        + ["--until-finished", "--log-dir", str(tmp_path / "logs")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    assert any(line.startswith("runner: FINISHED at step 500") for line in lines), lines
    for head in ("runner: controller: ", "runner: splitter: ", "runner: driver pci8134_sim: "):
        assert sum(line.startswith(head) for line in lines) == 1, (head, lines)
    driver = next(line for line in lines if line.startswith("runner: driver"))
    assert " late, " in driver and "soft-limit stop(s)" in driver
