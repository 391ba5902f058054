"""The stability study (hybrid_mt_ga.stability_study): a quick run writes its files, no set the
certificate accepts is unbounded there, and its investigation tells a stable slow loop from a
growing one."""

import json

import numpy as np
import pytest

from hybrid_mt_control.gains import Gains
from hybrid_mt_control.long_paths import multi_axis_tour
from hybrid_mt_ga import stability_study
from hybrid_mt_ga.stability_study import main
from hybrid_mt_ga.stability_trials import IDEAL_KV, _sig, draw_gains, standstill_decay


def test_a_quick_study_writes_its_files_and_accepts_no_unbounded_set(tmp_path):
    out = tmp_path / "study"
    assert main(["--sets", "6", "--duration-scale", "0.2", "--output-dir", str(out)]) == 0
    record = json.loads((out / "results.json").read_text())
    settings = record["settings"]
    assert settings["sets"] == 6 and settings["paths_s"] == {
        "bench_circle": 25.0,
        "multi_axis_tour": 30.0,
    }
    sets = record["sets"]
    assert len(sets) in (6, 12)  # the narrow family comes in when few are accepted
    for s in sets:
        assert set(s["runs"]) == {"circle", "circle_late", "tour", "tour_late"}
        assert s["proven"] == (s["refusal"] == "")
        assert s["all_bounded"] == all(r["bounded"] for r in s["runs"].values())
        assert len(s["gains"]["kc"]) == 6
    assert not [s["index"] for s in sets if s["proven"] and not s["all_bounded"]]
    text = (out / "confusion.md").read_text()
    assert "| certificate | all bounded | some not bounded | total |" in text
    assert f"| total | {sum(s['all_bounded'] for s in sets)} |" in text
    assert "None: every set the certificate accepts stays bounded" in text


def test_the_help_answers_at_once(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    assert "--duration-scale" in capsys.readouterr().out


def test_a_bad_argument_is_refused():
    assert main(["--sets", "0"]) == 2


def test_the_draw_is_fixed_by_the_seed_and_in_its_ranges():
    a = draw_gains(np.random.default_rng(1), 50, "broad")
    b = draw_gains(np.random.default_rng(1), 50, "broad")
    np.testing.assert_array_equal(a.kc, b.kc)
    assert a.kc.min() >= 1e-3 and a.kc.max() <= 5.0
    ratio = a.kv / np.asarray(IDEAL_KV)
    assert ratio.min() >= 0.7 and ratio.max() <= 1.1
    for family in (a.kp, a.ke):  # zero for whole sets, else within the range
        zero = np.all(family == 0.0, axis=1)
        assert 0 < zero.sum() < 50 and np.all(family[~zero] > 0.0)
    narrow = draw_gains(np.random.default_rng(1), 50, "narrow")
    assert narrow.kc.min() >= 1e-2 and narrow.kc.max() <= 1.0
    assert narrow.kp.min() >= 1.0 and narrow.kp.max() <= 25.0 and narrow.ke.max() <= 15.0


def test_floats_are_rounded_to_six_significant_digits():
    assert _sig({"a": [1.23456789, 0.000123456789], "b": float("inf"), "c": True}) == {
        "a": [1.23457, 0.000123457],
        "b": None,
        "c": True,
    }


def test_a_slow_loop_with_hardly_any_feedback_decays_standing_still():
    """The paper's law with tiny Kc (as sets the certificate accepts but the tour's HOLD stops):
    without the HOLD the error, mm large on the path, decays once the tool stands still."""
    gains = Gains(
        np.array([0.08, 0.003, 0.09, 0.1, 0.07, 0.006]),
        np.zeros(6),
        np.asarray(IDEAL_KV) * 0.9,
        np.zeros(6),
    )
    found = standstill_decay(gains, multi_axis_tour(30.0), 0.0)
    assert found["ran_through"] and found["decays"], found
    assert found["position_peak"] > 1.0  # a large error on the path
    assert found["position_final"] < 0.05 * found["position_peak"]


def test_the_module_imports_nothing_heavy_for_its_command_line():
    # numpy and the model are imported inside the functions (--help at once)
    assert "np" not in vars(stability_study) and "numba" not in vars(stability_study)
