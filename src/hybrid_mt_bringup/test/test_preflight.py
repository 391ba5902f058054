"""The runner's preflight and console: bad launch arguments refused with one line, a dead node's
reason found in its log, --show-args. ROS-free apart from the ament index (installed packages)."""

from pathlib import Path

import numpy as np
import pytest

from hybrid_mt_bringup.preflight import PreflightError, check_launch_arguments
from hybrid_mt_bringup.runner import (
    LaunchError,
    declared_arguments,
    default_launch_file,
    exit_reason,
    parse_launch,
    show_arguments,
)

CSV_HEADER = "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n"


def csv_rows(z_rate_mm_s: float = 0.0) -> list[str]:
    t = np.arange(0.0, 2.0, 0.02)
    return [f"{s:.2f},{np.sin(s):.4f},0,{257.5 + z_rate_mm_s * s:.3f},0,0,0" for s in t]


def write_csv(path: Path, rows: list[str]) -> str:
    path.write_text(CSV_HEADER + "\n".join(rows) + "\n")
    return str(path)


def preflight(**overrides: str) -> None:
    launch = default_launch_file()
    variables, nodes = parse_launch(launch, overrides)
    check_launch_arguments(variables, declared_arguments(launch), nodes)


def gains() -> str:
    return str(Path(default_launch_file()).parents[1] / "config" / "gains_one.yaml")


def test_the_defaults_pass():
    preflight()
    preflight(trajectory="one", clock_mode="realtime", allocation_strategy="exact")


def test_the_allocation_profile_reaches_the_allocator_and_the_recorder():
    variables, nodes = parse_launch(default_launch_file(), {"record": "true"})
    assert variables["allocation_profile"] == "recommended"  # the default (issue 26)
    params = {spec.name: dict(spec.params) for spec in nodes}
    assert params["mu_allocator"]["profile"] == "recommended"
    assert params["recorder"]["metadata.allocation_profile"] == "recommended"
    preflight(allocation_profile="paper")
    preflight(allocation_profile="custom", allocation_warm_start="true")
    preflight(allocation_profile="custom", allocation_change_weight="30.0")


def test_a_good_csv_trajectory_with_gains_passes(tmp_path):
    preflight(trajectory=write_csv(tmp_path / "ok.csv", csv_rows()), gains_file=gains())


def test_without_gains_file_a_paper_trajectory_runs_its_gains_and_others_the_general_set(
    tmp_path,
):
    config = Path(default_launch_file()).parents[1] / "config"
    program = Path(__file__).resolve().parents[3] / "examples/programs/pocket.ngc"
    for trajectory, name in [
        ("one", "gains_one.yaml"),
        ("three", "gains_three.yaml"),
        (write_csv(tmp_path / "ok.csv", csv_rows()), "gains_general.yaml"),
        (str(program), "gains_general.yaml"),
    ]:
        variables, nodes = parse_launch(default_launch_file(), {"trajectory": trajectory})
        assert variables["gains_file"] == str(config / name), trajectory
        (controller,) = [spec for spec in nodes if spec.name == "ccpm_controller"]
        assert str(config / name) in controller.params_files
    # The general set is certified on the run's path like any gains file.
    preflight(trajectory=write_csv(tmp_path / "ok.csv", csv_rows()))


def bad_settings(tmp_path: Path) -> list[tuple[dict[str, str], str, str]]:
    """(overrides, argument named, words of the rule) of settings the graph cannot run."""
    nan = csv_rows()
    nan[30] = nan[30].replace(",0,257.5", ",nan,257.5", 1)
    ragged = csv_rows()
    ragged[40] = "0.80,1,2"
    existing = tmp_path / "bag"
    existing.mkdir()
    not_yaml = tmp_path / "not.yaml"
    not_yaml.write_text("ccpm_controller: [unclosed\n")
    return [
        ({"trajectory": "four"}, "trajectory", "not one of one, two, three"),
        ({"control_level": "XYZ"}, "control_level", "must be one of US, CCS, CCPM"),
        ({"allocation_strategy": "best"}, "allocation_strategy", "must be one of ga"),
        ({"clock_mode": "Realtime"}, "clock_mode", "must be one of lockstep, realtime"),
        ({"record": "yes"}, "record", "must be true or false"),
        ({"allocation_seed": "abc"}, "allocation_seed", "integer in 0..2147483647"),
        ({"allocation_seed": "-1"}, "allocation_seed", "integer in 0..2147483647"),
        ({"process_niceness": "-30"}, "process_niceness", "integer in -20..19"),
        ({"allocation_change_weight": "nan"}, "allocation_change_weight", "number in 0..1e+06"),
        (
            {"allocation_profile": "Paper"},
            "allocation_profile",
            "must be one of recommended, paper, custom",
        ),
        # The custom profile's options with another profile: refused, not ignored.
        (
            {"allocation_warm_start": "true"},
            "mu_allocator",
            "warm_start = true: used only with profile 'custom', not 'recommended'",
        ),
        (
            {"allocation_profile": "paper", "allocation_change_weight": "30.0"},
            "mu_allocator",
            "allocation_profile:=custom",
        ),
        ({"gains_file": str(tmp_path / "missing.yaml")}, "gains_file", "no such gains file"),
        ({"gains_file": str(not_yaml)}, "gains_file", "not valid YAML"),
        ({"machine_file": str(tmp_path / "none.yaml")}, "machine_file", "no such machine file"),
        ({"machine_file": str(not_yaml)}, "machine_file", "machine_file"),
        ({"record": "true", "bag_path": str(existing)}, "bag_path", "already exists"),
        ({"driver_package": "no_such_pkg"}, "driver_package", "not in the ament index"),
        ({"driver_executable": "no_such_exe"}, "driver_executable", "not found in package"),
        (
            {"trajectory": write_csv(tmp_path / "nan.csv", nan), "gains_file": gains()},
            "trajectory",
            "pose of sample 30 is not finite",
        ),
        (
            {"trajectory": write_csv(tmp_path / "ragged.csv", ragged), "gains_file": gains()},
            "trajectory",
            "ragged.csv:42: expected 7 values, got 3",
        ),
        (
            {
                "trajectory": write_csv(tmp_path / "far.csv", csv_rows(100.0)),
                "gains_file": gains(),
            },
            "trajectory",
            "exceeds stroke max 308.0 mm",
        ),
    ]


def test_every_bad_setting_is_refused_naming_the_argument_and_the_rule(tmp_path):
    for overrides, argument, rule in bad_settings(tmp_path):
        with pytest.raises((PreflightError, LaunchError)) as refused:
            preflight(**overrides)
        text = str(refused.value)
        assert text.startswith(argument), (overrides, text)
        assert rule in text, (overrides, text)
        assert "\n" not in text, text


def test_choices_are_refused_as_ros2_launch_refuses_them():
    with pytest.raises(LaunchError, match="control_level:='ccpm': must be one of"):
        parse_launch(default_launch_file(), {"control_level": "ccpm"})


def test_show_args_lists_every_argument_with_default_choices_and_description():
    text = show_arguments(default_launch_file())
    for name, argument in declared_arguments(default_launch_file()).items():
        assert f"{name} (default: {argument.default!r}" in text
        assert argument.description and argument.description in text
    assert "control_level (default: 'CCPM'; choices: US, CCS, CCPM)" in text


@pytest.mark.parametrize(
    "log, reason",
    [
        (
            "[INFO] [1.0] [x]: starting\nik_splitter: not started: parameter 'a' must be > 0\n",
            "parameter 'a' must be > 0",
        ),
        (
            'Traceback (most recent call last):\n  File "x.py", line 1, in <module>\n'
            "    f()\nhybrid_mt_control.trajectories.TrajectoryError: sample 3 is bad\n",
            "hybrid_mt_control.trajectories.TrajectoryError: sample 3 is bad",
        ),
        (
            'Traceback (most recent call last):\n  File "x.py", line 1\nKeyboardInterrupt\n',
            "KeyboardInterrupt",
        ),
        (
            "[INFO] [1.5] [d]: ok\n[ERROR] [2.5] [d]: card lost\n[INFO] [3.0] [d]: bye\n",
            "card lost",
        ),
        ("something odd\nlast words\n", "last words"),
        ("", "no output"),
    ],
)
def test_exit_reason_is_the_one_line_that_says_why(log, reason):
    assert exit_reason(log) == reason
