"""Loop-wise tuning (Sec. 3.2) and the command-line tuner."""

import json

import numpy as np
import yaml

from hybrid_mt_control.control_law import LEVEL_CCPM, LEVEL_CCS, LEVEL_US
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga import tuner_cli
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import DEFAULT_RANGES, GainRanges, tune_loopwise

SHORT_ONE = paper_trajectory("one", duration_s=2.0)
SMALL = GASettings(population=8, generations=3, seed=3)


def test_loopwise_order_fixes_lower_levels_and_tunes_only_active_axes():
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCPM, settings=SMALL)
    us, ccs, ccpm = outcome.levels
    assert [lv.level for lv in outcome.levels] == [LEVEL_US, LEVEL_CCS, LEVEL_CCPM]
    assert not us.gains.ke.any() and not us.gains.kv.any()
    np.testing.assert_array_equal(ccs.gains.kc, us.gains.kc)
    assert not ccs.gains.kv.any()
    np.testing.assert_array_equal(ccpm.gains.kc, us.gains.kc)
    np.testing.assert_array_equal(ccpm.gains.ke, ccs.gains.ke)
    # Trajectory one moves x, y, z only: orientation gains stay zero (Table 3).
    for lv in outcome.levels:
        for family in ("kc", "ke", "kv"):
            assert not getattr(lv.gains, family)[3:].any()
    assert outcome.evaluations == sum(lv.evaluations for lv in outcome.levels)


def test_a_seeded_tuning_is_bit_identical_when_repeated():
    a = tune_loopwise(SHORT_ONE, LEVEL_CCS, settings=SMALL)
    b = tune_loopwise(SHORT_ONE, LEVEL_CCS, settings=SMALL)
    for la, lb in zip(a.levels, b.levels):
        assert la.gains.as_dict() == lb.gains.as_dict()
        assert la.iae_position_mm == lb.iae_position_mm
        assert [r.best_cost for r in la.history] == [r.best_cost for r in lb.history]


def test_gains_that_end_on_a_bound_are_reported():
    tight = GainRanges(kc=((0.0,) * 6, (0.05,) * 6), ke=DEFAULT_RANGES.ke, kv=DEFAULT_RANGES.kv)
    # 2 bits per gain: the lattice is 0, 1/3, 2/3, 1 of the span, so the GA can sit on the bound.
    outcome = tune_loopwise(
        SHORT_ONE,
        LEVEL_US,
        ranges=tight,
        bits_per_gain=2,
        settings=GASettings(population=16, generations=6, seed=1),
    )
    # More gain always helps below 0.05 here, so the best ends on the upper bound.
    assert set(outcome.levels[0].gains_on_bound) == {"kc_x", "kc_y", "kc_z"}


def test_cancel_returns_the_best_so_far_and_stops():
    calls = []

    def cancel_after_two(level, generation, record):
        calls.append((level, generation))
        return False if len(calls) == 2 else None

    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCPM, settings=SMALL, callback=cancel_after_two)
    assert len(outcome.levels) == 1 and outcome.cancelled
    assert np.isfinite(outcome.levels[0].best_cost)


def test_cli_writes_ros_parameter_yaml_and_json_summary(tmp_path, capsys):
    rc = tuner_cli.main(
        [
            "--trajectory",
            "two",
            "--population",
            "6",
            "--generations",
            "2",
            "--seed",
            "4",
            "--quiet",
            "--output-dir",
            str(tmp_path),
        ]
    )
    assert rc == 0
    params = yaml.safe_load((tmp_path / "gains_two.yaml").read_text())
    node = params["ccpm_controller"]["ros__parameters"]
    assert node["control_level"] == "CCPM" and len(node["kc"]) == 6
    # Trajectory two tunes only alpha and beta gains (as in the paper).
    assert node["kc"][0] == node["kc"][2] == node["kc"][5] == 0.0
    summary = json.loads((tmp_path / "tuning_two.json").read_text())
    assert summary["seed"] == 4 and [lv["level"] for lv in summary["levels"]] == [
        "US",
        "CCS",
        "CCPM",
    ]
    assert summary["evaluations"] == sum(lv["evaluations"] for lv in summary["levels"])
    assert node["kv"] == [
        summary["levels"][-1]["gains"][f"kv_{a}"]
        for a in ("x", "y", "z", "alpha", "beta", "gamma")
    ]


def test_cli_refuses_an_unreachable_trajectory_with_the_reason(tmp_path, capsys):
    csv = tmp_path / "high.csv"
    rows = ["t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad"]
    rows += [f"{0.02 * i:.2f},0,0,{280 + i},0,0,0" for i in range(40)]
    csv.write_text("\n".join(rows) + "\n")
    rc = tuner_cli.main(["--trajectory", str(csv), "--quiet", "--output-dir", str(tmp_path)])
    assert rc == 2
    assert "exceeds stroke max 308.0 mm" in capsys.readouterr().err
