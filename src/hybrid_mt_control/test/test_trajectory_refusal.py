"""A run's trajectory refused as a node's start-up refuses it
(trajectory_loading.trajectory_refusal, load_checked_trajectory: the generator and the launch
preflight call them; #17)."""

import pytest

from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_control.trajectories import TrajectoryError, start_pose_refusal
from hybrid_mt_control.trajectory_loading import load_checked_trajectory, trajectory_refusal

HEADER = "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad"


def _csv(tmp_path, name, rows):
    path = tmp_path / name
    path.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    return str(path)


STILL = [f"{0.02 * k:.2f},0,0,290,0,0,0" for k in range(10)]


def test_the_paper_trajectories_and_a_good_csv_are_accepted(tmp_path):
    for name in ("one", "two", "three"):
        assert trajectory_refusal(name, 0.02) == ""
    path = _csv(tmp_path, "still.csv", STILL)
    assert load_checked_trajectory(path, 0.02).n_samples == 10


@pytest.mark.parametrize(
    "name, rows, words",
    [
        ("nan.csv", STILL[:5] + ["0.10,nan,0,290,0,0,0"] + STILL[6:], ["not finite"]),
        ("ragged.csv", STILL[:5] + ["0.10,0,0,290,0"] + STILL[6:], [":7: expected 7 values"]),
        ("text.csv", STILL[:5] + ["0.10,zero,0,290,0,0,0"] + STILL[6:], [":7:", "zero"]),
        (
            "far.csv",
            [f"{0.02 * k:.2f},0,0,{290 + 20 * k},0,0,0" for k in range(10)],
            ["sample 1", "leg_1 length", "exceeds stroke max 308.0 mm"],
        ),
        (
            "wide.csv",
            [f"{0.02 * k:.2f},{30 * k},0,290,0,0,0" for k in range(10)],
            ["base_x position", "travel limit +/-100.0 mm"],
        ),
        ("slow.csv", [f"{0.05 * k:.2f},0,0,290,0,0,0" for k in range(10)], ["0.05 s", "0.02 s"]),
        ("short.csv", STILL[:2], ["at least 3 samples"]),
    ],
)
def test_a_bad_csv_is_refused_in_one_sentence(tmp_path, name, rows, words):
    path = _csv(tmp_path, name, rows)
    why = trajectory_refusal(path, 0.02, geometry=PlatformGeometry())
    assert why and "\n" not in why
    for word in words:
        assert word in why, why
    with pytest.raises(TrajectoryError):
        load_checked_trajectory(path, 0.02)


def test_a_name_that_is_neither_a_paper_trajectory_nor_a_file_is_refused(tmp_path):
    assert "unknown trajectory 'four'" in trajectory_refusal("four", 0.02)
    assert "unknown trajectory ''" in trajectory_refusal("", 0.02)


def test_an_unreadable_path_is_refused_not_raised(tmp_path):
    assert "cannot be read" in trajectory_refusal(str(tmp_path), 0.02)  # a directory
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    assert trajectory_refusal(str(binary), 0.02)


def test_a_start_pose_outside_the_stroke_is_refused():
    geometry = PlatformGeometry()
    assert start_pose_refusal(geometry.home_pose(), geometry) == ""
    why = start_pose_refusal([0.0, 0.0, 400.0, 0.0, 0.0, 0.0], geometry)
    assert why == "leg_1 length 412.489 mm is outside the stroke [258, 308] mm"
    assert "not finite" in start_pose_refusal([0.0, 0.0, float("nan"), 0.0, 0.0, 0.0])
    assert "not 6 numbers" in start_pose_refusal([0.0, 0.0])
