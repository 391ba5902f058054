"""The gains file (hybrid_mt_ga.gains_file): round trip, the shipped files, clear errors."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybrid_mt_control.control_law import LEVEL_CCPM, LEVEL_CCS, Gains
from hybrid_mt_ga.gains_file import (
    GainsFileError,
    gains_from_parameters,
    read_gains_file,
    write_gains_file,
)

CONFIG = Path(__file__).resolve().parents[2] / "hybrid_mt_bringup" / "config"
GAINS = Gains(
    np.array([0.1, 1 / 3, 2.5e-4, 1.0, 0.0, 0.0]),
    np.array([1.9197, 1.9286, 1.8181, 0.0071, 0.0194, 0.0]),
    np.array([1967.0, 1700.2, 1237.9, 2.3056, 3.8527, 0.0]),
    np.array([12.5, 1 / 7, 0.0, 33.0, 1e-3, 59.0]),
)


def test_round_trip_is_bit_exact_with_level_and_comment(tmp_path):
    path = write_gains_file(
        tmp_path / "sub" / "gains.yaml", GAINS, LEVEL_CCS, "line one\nline two"
    )
    text = path.read_text()
    assert text.startswith("# line one\n# line two\nccpm_controller:\n  ros__parameters:\n")
    gains, level = read_gains_file(path)
    assert level == "CCS"
    for family in ("kc", "ke", "kv", "kp"):
        np.testing.assert_array_equal(getattr(gains, family), getattr(GAINS, family))
    # The level masks what the controller runs with (Table 1), not what the file holds; Kp is
    # kept at every level.
    applied = read_gains_file(path).applied()
    assert not applied.kv.any() and np.array_equal(applied.ke, GAINS.ke)
    assert np.array_equal(read_gains_file(path).applied("US").kp, GAINS.kp)


def test_kp_is_written_after_kv_and_a_file_without_it_is_the_papers_law(tmp_path):
    path = write_gains_file(tmp_path / "g.yaml", Gains(GAINS.kc, GAINS.ke, GAINS.kv), "CCPM")
    params = yaml.safe_load(path.read_text())["ccpm_controller"]["ros__parameters"]
    assert list(params) == ["control_level", "kc", "ke", "kv", "kp"]
    assert params["kp"] == [0.0] * 6  # written always, zeros too
    del params["kp"]
    path.write_text(yaml.safe_dump({"ccpm_controller": {"ros__parameters": params}}))
    gains = read_gains_file(path).gains
    assert gains.kp.tolist() == [0.0] * 6
    np.testing.assert_array_equal(gains.kv, GAINS.kv)


def test_level_by_name_and_a_file_without_level(tmp_path):
    path = write_gains_file(tmp_path / "g.yaml", GAINS, "CCPM")
    assert read_gains_file(path).level == "CCPM"
    document = yaml.safe_load(path.read_text())
    del document["ccpm_controller"]["ros__parameters"]["control_level"]
    path.write_text(yaml.safe_dump(document))
    read = read_gains_file(path)
    assert read.level is None  # the launch argument decides
    assert "control_level" not in read.parameters()
    assert np.array_equal(read.applied().kv, GAINS.kv)  # the controller's default, CCPM
    assert read.applied("US").ke.tolist() == [0.0] * 6
    with pytest.raises(ValueError, match="unknown control level 'FAST'"):
        write_gains_file(tmp_path / "h.yaml", GAINS, "FAST")


@pytest.mark.parametrize("name", ["one", "two", "three"])
def test_the_shipped_gains_files_read(name):
    gains, level = read_gains_file(CONFIG / f"gains_{name}.yaml")
    assert level is None and gains.kc.shape == (6,) and gains.kp.shape == (6,)


def test_parameters_are_the_files_values_in_its_order(tmp_path):
    path = write_gains_file(tmp_path / "g.yaml", GAINS, LEVEL_CCPM)
    params = read_gains_file(path).parameters()
    assert params == yaml.safe_load(path.read_text())["ccpm_controller"]["ros__parameters"]
    assert list(params) == ["control_level", "kc", "ke", "kv", "kp"]


def _params(**change):
    params = {"control_level": "CCPM", "kc": [0.0] * 6, "ke": [0.0] * 6, "kv": [0.0] * 6}
    params.update(change)
    params = {k: v for k, v in params.items() if v is not None}
    return {"ccpm_controller": {"ros__parameters": params}}


@pytest.mark.parametrize(
    "document, message",
    [
        (_params(kv=None), r"ccpm_controller\.ros__parameters\.kv is missing"),
        (_params(kp=[1.0] * 5), r"ccpm_controller\.ros__parameters\.kp must have 6 values"),
        (_params(kp=[0.0, float("inf"), 0, 0, 0, 0]), r"\.kp is not finite for y"),
        (
            _params(ke=[1.0] * 5),
            r"ccpm_controller\.ros__parameters\.ke must have 6 values .*got 5",
        ),
        (_params(kc="fast"), r"ccpm_controller\.ros__parameters\.kc must be a list of 6 numbers"),
        (_params(kc=[1, 2, "x", 4, 5, 6]), r"\.kc must be a list of 6 numbers"),
        (_params(kc=[True] * 6), r"\.kc must be a list of 6 numbers"),
        (
            _params(kv=[0.0, float("nan"), 0.0, 0.0, float("inf"), 0.0]),
            r"\.kv is not finite for y, beta",
        ),
        (_params(control_level="FAST"), r"control_level must be one of US, CCS, CCPM, got 'FAST'"),
        ({"gain_tuner": {"ros__parameters": {}}}, r"no ccpm_controller\.ros__parameters section"),
        ([1, 2], r"no ccpm_controller\.ros__parameters section"),
        ({"ccpm_controller": {"ros__parameters": [1]}}, r"ros__parameters is not a mapping"),
    ],
)
def test_malformed_file_refused_naming_file_and_field(tmp_path, document, message):
    path = tmp_path / "bad_gains.yaml"
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(GainsFileError, match=message) as info:
        read_gains_file(path)
    assert str(path) in str(info.value)


def test_unreadable_or_not_yaml_file_refused_naming_it(tmp_path):
    missing = tmp_path / "nowhere.yaml"
    with pytest.raises(GainsFileError, match=re.escape(f"gains file {missing}: cannot be read")):
        read_gains_file(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("ccpm_controller: [unclosed\n")
    with pytest.raises(GainsFileError, match=re.escape(f"gains file {broken}: not valid YAML")):
        read_gains_file(broken)


def test_the_parameters_survive_json_as_a_bag_carries_them(tmp_path):
    """The recorder stores parameters() as JSON (custom_data hmt.gains); the report reads it back
    with the same parser, its errors named after where the mapping came from."""
    import json

    path = write_gains_file(tmp_path / "g.yaml", GAINS, LEVEL_CCS)
    copy = json.loads(json.dumps(read_gains_file(path).parameters()))
    gains, level = gains_from_parameters(copy, "bag x: custom_data hmt.gains")
    assert level == "CCS" and np.array_equal(gains.kv, GAINS.kv)
    assert np.array_equal(gains.kp, GAINS.kp)
    del copy["ke"]
    with pytest.raises(GainsFileError, match=r"^bag x: custom_data hmt\.gains\.ke is missing$"):
        gains_from_parameters(copy, "bag x: custom_data hmt.gains")
