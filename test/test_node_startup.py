"""A bad setting stops a node at start-up: exit 2, one line naming it, nothing published (#17).

Each case starts the installed executable as the launch file does (the machine file, the
node's name/value parameters in a parameter file of their own, hybrid_mt.launch.yaml's
defaults) plus one ``-p name:=value`` or a bad file, in an isolated ROS domain, while an
independent observer process (test/programs/startup_observer.py: rclpy, the message packages and
literal topic names only) listens on the graph's streams.
"""

import select
import subprocess
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
PROGRAMS = Path(__file__).parent / "programs"
MACHINE = INSTALL / "hybrid_mt_control" / "share" / "hybrid_mt_control" / "config" / "machine.yaml"
GAINS = (
    INSTALL / "hybrid_mt_bringup" / "share" / "hybrid_mt_bringup" / "config" / "gains_three.yaml"
)
HEADER = "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad"
#: gains_three.yaml as shipped at 2884bd6: it diverges on the bench circle (issue 25).
UNCERTIFIED = ROOT / "test" / "fixtures" / "gains_three_2884bd6.yaml"


def _common():
    return {"process_niceness": 0, "machine_file": str(MACHINE)}


#: executable -> (package, node name, parameter files, name/value parameters): the launch
#: file's node entries with its argument defaults.
LAUNCHED = {
    "trajectory_generator": (
        "hybrid_mt_control",
        "trajectory_generator",
        ["{machine}"],
        {**_common(), "trajectory": "three", "clock_mode": "lockstep"},
    ),
    "ccpm_controller": (
        "hybrid_mt_control",
        "ccpm_controller",
        ["{machine}", "{gains}"],
        {**_common(), "control_level": "CCPM", "clock_mode": "lockstep"},
    ),
    "ik_splitter": (
        "hybrid_mt_control",
        "ik_splitter",
        ["{machine}"],
        {**_common(), "allocation_strategy": "ga", "allocation_budget_s": 2.0},
    ),
    "mu_allocator": (
        "hybrid_mt_ga",
        "mu_allocator",
        ["{machine}"],
        {
            **_common(),
            "strategy": "ga",
            "seed": 1,
            "profile": "recommended",
            "warm_start": False,
            "change_weight": 0.0,
        },
    ),
    "pci8134_sim": (
        "hybrid_mt_sim",
        "pci8134_sim",
        ["{machine}"],
        {
            **_common(),
            "clock_mode": "lockstep",
            "start_trajectory": "three",
            "lockstep_autostart": True,
        },
    ),
    "pci8134_sim_ideal": (
        "hybrid_mt_sim",
        "pci8134_sim",
        ["{machine}"],
        {
            **_common(),
            "clock_mode": "lockstep",
            "start_trajectory": "three",
            "lockstep_autostart": True,
        },
    ),
    "recorder": (
        "hybrid_mt_bringup",
        "recorder",
        [],
        {"output": "", "use_sim_time": True, "metadata.trajectory": "three"},
    ),
    "gain_tuner": ("hybrid_mt_ga", "gain_tuner", [], {}),
}


def _csv(rows) -> str:
    return HEADER + "\n" + "\n".join(rows) + "\n"


STILL = [f"{0.02 * k:.2f},0,0,290,0,0,0" for k in range(10)]
#: Files a case may name as {tmp}/<name>.
FILES = {
    "nan.csv": _csv(STILL[:5] + ["0.10,nan,0,290,0,0,0"] + STILL[6:]),
    "ragged.csv": _csv(STILL[:5] + ["0.10,0,0,290,0"] + STILL[6:]),
    # z rises 20 mm a sample: leg_1 is past the 308 mm stroke end at the second sample.
    "too_far.csv": _csv([f"{0.02 * k:.2f},0,0,{290 + 20 * k},0,0,0" for k in range(10)]),
    "slow.csv": _csv([f"{0.05 * k:.2f},0,0,290,0,0,0" for k in range(10)]),
    # Part programs (#18): an unsupported word, and a block beyond the base's travel.
    "g64.ngc": "G21 G90\nG1 X5 F300\nG64 P0.1\nG1 X10\nM30\n",
    "far.ngc": "G21 G90\nG1 X5 F300\nG1 X150\nM30\n",
    "gains_five.yaml": "ccpm_controller:\n  ros__parameters:\n    kc: [1.0, 1.0, 1.0, 1.0, 1.0]\n",
    "gains_integers.yaml": "ccpm_controller:\n  ros__parameters:\n    kc: [1, 1, 1, 1, 1, 1]\n",
    "gains_negative.yaml": (
        "ccpm_controller:\n  ros__parameters:\n    ke: [1.0, -1.0, 1.0, 1.0, 1.0, 1.0]\n"
    ),
    "not_yaml.yaml": "ccpm_controller:\n  ros__parameters:\n    kc: [1.0, 2.0\n",
    "loose_limit.yaml": "ik_splitter:\n  ros__parameters:\n    max_leg_command: 400.0\n",
    "half_split.yaml": "ik_splitter:\n  ros__parameters:\n    split: half\n",
    # The machine file without its node sections: a -p of profile is then not outranked.
    "period_only.yaml": "/**:\n  ros__parameters:\n    control_period_s: 0.02\n",
}

#: (executable, -p overrides, replaced parameter files {index: file}, words the line must hold)
CASES = {
    "splitter_unknown_strategy": (
        "ik_splitter",
        ["allocation_strategy:=best"],
        {},
        ["allocation_strategy", "'best'", "one of"],
    ),
    # split is in the machine file, which a -p would not win over: a file after it does.
    "splitter_unknown_split": (
        "ik_splitter",
        [],
        {1: "{tmp}/half_split.yaml"},
        ["split", "'half'", "'plant_normalised', 'literal'"],
    ),
    "splitter_looser_limit": (
        "ik_splitter",
        [],
        {1: "{tmp}/loose_limit.yaml"},
        ["max_leg_command", "400", "[0, 300]"],
    ),
    "splitter_budget_string": (
        "ik_splitter",
        ["allocation_retry_s:=soon"],
        {},
        ["allocation_retry_s", "'soon'", "double"],
    ),
    "allocator_seed_string": ("mu_allocator", ["seed:=abc"], {}, ["seed", "'abc'", "integer"]),
    "allocator_seed_negative": ("mu_allocator", ["seed:=-3"], {}, ["seed", "-3"]),
    "allocator_fixed_mu_range": (
        "mu_allocator",
        ["fixed_mu:=[2.0, 1.0]"],
        {},
        ["fixed_mu", "[2.0, 1.0]", "[0, 1]"],
    ),
    "allocator_unknown_strategy": ("mu_allocator", ["strategy:=best"], {}, ["strategy", "best"]),
    "allocator_weight_integer": (
        "mu_allocator",
        ["change_weight:=5"],
        {},
        ["change_weight", "5", "double"],
    ),
    "allocator_unknown_profile": (
        "mu_allocator",
        ["profile:=best"],
        {0: "{tmp}/period_only.yaml"},
        ["profile", "'best'", "'recommended', 'paper', 'custom'"],
    ),
    # The custom profile's options with the default profile: refused, not ignored.
    "allocator_warm_start_without_custom": (
        "mu_allocator",
        ["warm_start:=true"],
        {},
        ["warm_start = true", "used only with profile 'custom'", "'recommended'"],
    ),
    "generator_unknown_trajectory": (
        "trajectory_generator",
        ["trajectory:=four"],
        {},
        ["trajectory", "'four'", "unknown trajectory"],
    ),
    "generator_nan_csv": (
        "trajectory_generator",
        ["trajectory:={tmp}/nan.csv"],
        {},
        ["trajectory", "nan.csv", "not finite"],
    ),
    "generator_ragged_csv": (
        "trajectory_generator",
        ["trajectory:={tmp}/ragged.csv"],
        {},
        ["trajectory", "ragged.csv", "expected 7 values, got 5"],
    ),
    "generator_beyond_stroke": (
        "trajectory_generator",
        ["trajectory:={tmp}/too_far.csv"],
        {},
        ["trajectory", "too_far.csv", "leg_1 length", "exceeds stroke max 308.0 mm"],
    ),
    "generator_unsupported_gcode": (
        "trajectory_generator",
        ["trajectory:={tmp}/g64.ngc"],
        {},
        ["trajectory", "g64.ngc:3:", "G64", "not supported"],
    ),
    "generator_program_out_of_workspace": (
        "trajectory_generator",
        ["trajectory:={tmp}/far.ngc"],
        {},
        ["trajectory", "far.ngc:3:", "base_x", "beyond the travel"],
    ),
    "generator_other_period": (
        "trajectory_generator",
        ["trajectory:={tmp}/slow.csv"],
        {},
        ["trajectory", "slow.csv", "0.05 s", "control_period_s"],
    ),
    "generator_clock_mode": (
        "trajectory_generator",
        ["clock_mode:=fast"],
        {},
        ["clock_mode", "'fast'", "'lockstep', 'realtime'"],
    ),
    "generator_lookahead_range": (
        "trajectory_generator",
        ["lookahead_samples:=99"],
        {},
        ["lookahead_samples", "99", "[0, 50]"],
    ),
    "generator_niceness_range": (
        "trajectory_generator",
        ["process_niceness:=40"],
        {},
        ["process_niceness", "40", "[-20, 19]"],
    ),
    "generator_missing_machine_file": (
        "trajectory_generator",
        ["machine_file:={tmp}/no_machine.yaml"],
        {},
        ["machine file", "no_machine.yaml", "cannot be read"],
    ),
    "controller_missing_gains_file": (
        "ccpm_controller",
        [],
        {1: "{tmp}/no_gains.yaml"},
        ["--params-file", "no_gains.yaml", "cannot be read"],
    ),
    "controller_gains_not_yaml": (
        "ccpm_controller",
        [],
        {1: "{tmp}/not_yaml.yaml"},
        ["--params-file", "not_yaml.yaml", "not YAML"],
    ),
    "controller_gains_five_values": (
        "ccpm_controller",
        [],
        {1: "{tmp}/gains_five.yaml"},
        ["kc", "6 values"],
    ),
    "controller_gains_integers": (
        "ccpm_controller",
        [],
        {1: "{tmp}/gains_integers.yaml"},
        ["kc", "double array"],
    ),
    "controller_gain_negative": (
        "ccpm_controller",
        [],
        {1: "{tmp}/gains_negative.yaml"},
        ["ke", "-1"],
    ),
    # No stability certificate: refused naming the axis and the margin (docs/stability.md).
    "controller_gains_uncertified": (
        "ccpm_controller",
        [],
        {1: str(UNCERTIFIED)},
        ["no stability certificate at CCPM", "axis ", "spectral radius"],
    ),
    "controller_gains_uncertified_at_us": (
        "ccpm_controller",
        ["control_level:=US"],
        {1: str(UNCERTIFIED)},
        ["no stability certificate at US", "axis ", "spectral radius"],
    ),
    "controller_unknown_level": (
        "ccpm_controller",
        ["control_level:=XYZ"],
        {},
        ["control_level", "'XYZ'", "'US', 'CCS', 'CCPM'"],
    ),
    "driver_clock_mode": ("pci8134_sim", ["clock_mode:=fast"], {}, ["clock_mode", "'fast'"]),
    "driver_unknown_start": (
        "pci8134_sim",
        ["start_trajectory:=four"],
        {},
        ["start_trajectory", "'four'"],
    ),
    "driver_resend_range": (
        "pci8134_sim",
        ["lockstep_resend_s:=0.0"],
        {},
        ["lockstep_resend_s", "[0.01, 10]"],
    ),
    "driver_pose_length": (
        "pci8134_sim",
        ["start_trajectory:=''", "initial_platform_pose:=[0.0, 0.0, 290.0]"],
        {},
        ["initial_platform_pose", "6 values"],
    ),
    "driver_start_pose_beyond_stroke": (
        "pci8134_sim",
        ["start_trajectory:=''", "initial_platform_pose:=[0.0, 0.0, 400.0, 0.0, 0.0, 0.0]"],
        {},
        ["initial_platform_pose", "leg_1 length 412.489 mm", "stroke [258, 308] mm"],
    ),
    "ideal_driver_unknown_start": (
        "pci8134_sim_ideal",
        ["start_trajectory:=four"],
        {},
        ["start_trajectory", "'four'"],
    ),
    "recorder_existing_bag": (
        "recorder",
        ["output:={tmp}/existing_bag"],
        {},
        ["output", "existing_bag", "exists already"],
    ),
    "recorder_output_not_a_string": ("recorder", ["output:=5"], {}, ["output", "5", "string"]),
    "tuner_negative_weight": (
        "gain_tuner",
        ["orientation_weight_mm_per_rad:=-1.0"],
        {},
        ["orientation_weight_mm_per_rad", "-1.0", "[0, 1e+06]"],
    ),
}


def _command(executable: str, overrides, files, tmp: Path) -> list[str]:
    package, node_name, param_files, values = LAUNCHED[executable]
    param_files = list(param_files)
    for index, file in files.items():  # a launch file's file replaced, or one more after them
        if index < len(param_files):
            param_files[index] = file
        else:
            param_files.append(file)
    param_files = [f.format(machine=MACHINE, gains=GAINS, tmp=tmp) for f in param_files]
    overrides = [o.format(tmp=tmp) for o in overrides]
    # rcl lets a parameter file win over -p: the overridden names leave the launch's file.
    named = {o.split(":=", 1)[0] for o in overrides}
    values = {k: v for k, v in values.items() if k not in named}
    cmd = [str(INSTALL / package / "lib" / package / executable), "--ros-args"]
    cmd += ["-r", f"__node:={node_name}"]
    for file in param_files:
        cmd += ["--params-file", file]
    if values:
        launch_file = tmp / f"{node_name}-launch.yaml"
        launch_file.write_text(yaml.safe_dump({node_name: {"ros__parameters": values}}))
        cmd += ["--params-file", str(launch_file)]
    for override in overrides:
        cmd += ["-p", override]
    return cmd


@pytest.fixture
def workdir(tmp_path):
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "existing_bag").mkdir()
    return tmp_path


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_setting_stops_the_node_before_it_publishes(
    case, module_ros_env, module_observer, workdir
):
    # One observer for every case (its counts are since it started): all of them must stay 0.
    executable, overrides, files, words = CASES[case]
    cmd = _command(executable, overrides, files, workdir)
    result = subprocess.run(
        cmd, env=module_ros_env, cwd=workdir, capture_output=True, text=True, timeout=60
    )
    counts = module_observer.counts()
    assert result.returncode == 2, (result.returncode, result.stderr[-3000:])
    assert "Traceback" not in result.stderr + result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    (line,) = lines
    assert line.startswith(f"{executable}: not started: "), line
    for word in words:
        assert word.format(tmp=workdir) in line, (word, line)
    assert counts == dict.fromkeys(counts, 0), counts
    if executable == "recorder":
        assert not (workdir / "out").exists()  # no bag was opened


def test_the_observer_sees_a_node_that_starts(ros_env, observer, workdir):
    """The control for the cases above: with the launch's settings the generator starts and the
    observer receives its latched planned path."""
    process = subprocess.Popen(
        _command("trajectory_generator", [], {}, workdir),
        env=ros_env,
        cwd=workdir,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        seen = []
        while not any("trajectory three" in line for line in seen):  # its start-up log line
            ready, _, _ = select.select([process.stderr], [], [], 60.0)
            assert ready and process.poll() is None, seen
            seen.append(process.stderr.readline())
        # Discovery of the new publisher takes its time: ask until the path is in (or 30 s).
        deadline = time.monotonic() + 30.0
        counts = observer.counts()
        while counts["/hmt/planned_path"] < 1 and time.monotonic() < deadline:
            counts = observer.counts()
    finally:
        process.terminate()
        process.communicate(timeout=30)
    assert counts["/hmt/planned_path"] >= 1, counts


def test_a_realtime_generator_waits_for_the_controller_not_for_any_subscriber(ros_env, workdir):
    """An observer or a recorder that subscribes to /hmt/reference first does not start the path:
    the samples wait for the controller (a publisher of /hmt/motion_command), and the first one
    out is step 0, so a controller that comes up seconds later still gets it."""
    import json
    import sys

    process = subprocess.Popen(
        _command("trajectory_generator", ["clock_mode:=realtime"], {}, workdir),
        env=ros_env,
        cwd=workdir,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        probe = subprocess.run(
            [sys.executable, str(PROGRAMS / "reference_start_probe.py"), "6.0"],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=90,
        )
    finally:
        process.terminate()
        process.communicate(timeout=30)
    assert probe.returncode == 0, probe.stderr[-3000:]
    result = json.loads(probe.stdout.strip().splitlines()[-1])
    assert result == {"before": 0, "after": 10, "first_after": 0}, result
