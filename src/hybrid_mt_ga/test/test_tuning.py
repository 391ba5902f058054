"""Loop-wise tuning (Sec. 3.2) and the command-line tuner."""

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml

from hybrid_mt_control.control_law import LEVEL_CCPM, LEVEL_CCS, LEVEL_US
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga import tuner_cli
from hybrid_mt_ga.closed_loop import MachineModel, simulate
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.seed_campaign import tune_seeds
from hybrid_mt_ga.tuning import (
    DEFAULT_RANGES,
    LAW_PROFILES,
    GainRanges,
    genome_gains,
    genome_layout,
    level_seed,
    tune_level,
    tune_loopwise,
)

SHORT_ONE = paper_trajectory("one", duration_s=2.0)
SMALL = GASettings(population=8, generations=3, seed=3)


def test_loopwise_order_fixes_lower_levels_holds_every_axis_and_tunes_ke_kv_on_moved_axes():
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCPM, settings=SMALL)
    us, ccs, ccpm = outcome.levels
    assert [lv.level for lv in outcome.levels] == [LEVEL_US, LEVEL_CCS, LEVEL_CCPM]
    assert not us.gains.ke.any() and not us.gains.kv.any()
    np.testing.assert_array_equal(ccs.gains.kc, us.gains.kc)
    assert not ccs.gains.kv.any()
    np.testing.assert_array_equal(ccpm.gains.kc, us.gains.kc)
    np.testing.assert_array_equal(ccpm.gains.ke, ccs.gains.ke)
    # Trajectory one moves x, y, z only: alpha, beta, gamma are held by a Kc (no axis is left
    # open-loop), their Ke and Kv stay zero (Table 3).
    for lv in outcome.levels:
        assert lv.gains.kc.all()
        for family in ("ke", "kv"):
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
        law="paper",  # Kc alone: the stability-only certificate accepts all of this lattice
    )
    # More gain always helps below 0.05 here, so the best ends on the upper bound.
    assert {"kc_x", "kc_y", "kc_z"} <= set(outcome.levels[0].gains_on_bound)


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
    # Trajectory two has Ke and Kv on alpha and beta only (as in the paper).
    assert node["ke"][0] == node["ke"][2] == node["ke"][5] == 0.0
    assert node["kv"][0] == node["kv"][2] == node["kv"][5] == 0.0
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


def test_a_level_keeps_the_incumbent_when_the_ga_finds_nothing_better():
    # Ke searched only in [1000, 1001]: worse than none on this path, so CCS must end exactly
    # where US did and say so.
    wild = GainRanges(
        kc=DEFAULT_RANGES.kc, ke=((1000.0,) * 6, (1001.0,) * 6), kv=DEFAULT_RANGES.kv
    )
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCS, ranges=wild, settings=SMALL)
    us, ccs = outcome.levels
    assert ccs.incumbent_kept and not us.incumbent_kept
    assert not ccs.gains.ke.any() and ccs.gains_on_bound == []
    np.testing.assert_array_equal(ccs.gains.kc, us.gains.kc)
    assert ccs.best_cost == ccs.incumbent_cost == us.best_cost
    assert ccs.iae_position_mm == us.iae_position_mm


def test_generations_in_which_every_member_diverged_are_counted():
    # A following-error limit of 1 nm: every member (and the incumbent) holds at once.
    strict = MachineModel(runaway_position_mm=1e-6)
    outcome = tune_loopwise(SHORT_ONE, LEVEL_US, settings=SMALL, machine=strict)
    us = outcome.levels[0]
    assert us.diverged_generations == SMALL.generations
    assert us.incumbent_kept and us.best_cost == np.inf


def test_no_level_ends_worse_than_the_one_before():
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCPM, settings=SMALL)
    costs = [lv.best_cost for lv in outcome.levels]
    assert costs == sorted(costs, reverse=True)
    for lv in outcome.levels:
        assert lv.best_cost <= lv.incumbent_cost


def test_the_levels_of_different_seeds_draw_disjoint_streams():
    streams = {level_seed(seed, level) for seed in range(8) for level in range(3)}
    assert len(streams) == 24 and level_seed(None, 1) is None


def test_a_seed_campaign_keeps_the_best_and_reports_the_spread():
    campaign = tune_seeds(SHORT_ONE, [1, 2, 3], SMALL, up_to_level=LEVEL_CCS)
    assert campaign.seeds == [1, 2, 3]
    finals = [o.levels[-1].best_cost for o in campaign.outcomes]
    assert campaign.best.levels[-1].best_cost == min(finals)
    rows = campaign.spread()
    assert [r["level"] for r in rows] == ["US", "CCS"]
    for i, row in enumerate(rows):
        values = [o.levels[i].iae_position_mm for o in campaign.outcomes]
        cell = row["iae_position_mm"]
        assert cell["min"] == min(values) and cell["max"] == max(values)
        assert cell["median"] == float(np.median(values))
        assert cell["best"] == campaign.best.levels[i].iae_position_mm
    # Each seed reproduces on its own.
    again = tune_loopwise(SHORT_ONE, LEVEL_CCS, settings=replace(SMALL, seed=2))
    assert again.levels[-1].gains.as_dict() == campaign.outcomes[1].levels[-1].gains.as_dict()


def test_cli_with_several_seeds_writes_the_best_and_the_spread(tmp_path, capsys):
    rc = tuner_cli.main(
        [
            "--trajectory",
            "two",
            "--population",
            "6",
            "--generations",
            "2",
            "--seeds",
            "2",
            "--level",
            "CCS",
            "--quiet",
            "--output-dir",
            str(tmp_path),
        ]
    )
    assert rc == 0
    summary = json.loads((tmp_path / "tuning_two.json").read_text())
    assert summary["seeds"] == [1, 2] and summary["best_seed"] in (1, 2)
    assert len(summary["per_seed"]) == 2 and [r["level"] for r in summary["spread"]] == [
        "US",
        "CCS",
    ]
    out = capsys.readouterr().out
    assert "median [min, max] over the seeds" in out
    assert "| IAE ori a-b (rad) |" in out  # the orientation without gamma, beside the whole


def test_cli_refuses_zero_seeds_at_once(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        tuner_cli.main(["--seeds", "0", "--output-dir", str(tmp_path)])
    assert stop.value.code == 2
    assert "--seeds 0: at least 1" in capsys.readouterr().err


# Trajectory two's CCPM gains as the GA found them before the late-command check: they track
# with every command on time and hold (alpha-beta following error) with each one step late.
LATE_FRAGILE_TWO = {
    "kc": (
        3.664382614500632,
        4.264740242710345,
        1.2337601029969243,
        2.1958372076389385,
        1.2580883580096798,
        2.805917554776721,
    ),
    "ke": (0.0, 0.0, 0.0, 23.80058651026393, 211.10278234747156, 0.0),
    "kv": (0.0, 0.0, 0.0, 198.6782061369001, 181.447202155306, 0.0),
}


@pytest.mark.parametrize("late_command_check", [False, True])
def test_the_late_command_check_rules_out_gains_that_hold_when_commands_are_late(
    late_command_check,
):
    """Gains that pass trajectory two's 10 s on time and hold with late commands: the
    certificate shows them unstable on time too (a beta mode along the path that 10 s do not
    show), so they are out before any run, with or without the late-command check."""
    from hybrid_mt_control.control_law import Gains
    from hybrid_mt_control.stability import certify
    from hybrid_mt_ga.machine_variants import late_command_machine
    from hybrid_mt_ga.tuning import certificate_model, tune_level

    two = paper_trajectory("two")
    fragile = Gains(*(np.array(LATE_FRAGILE_TWO[f]) for f in ("kc", "ke", "kv")))
    machine = MachineModel()
    assert simulate(two, fragile, machine).diverged_at[0] < 0
    assert simulate(two, fragile, late_command_machine(machine)).diverged_at[0] >= 0
    refusal = certify(fragile, certificate_model(machine), two, with_margins=False).refusal
    assert refusal.startswith("axis beta: unstable"), refusal
    # Kv searched only within a hair of the fragile gains: every candidate is (nearly) them.
    kv = fragile.kv
    narrow = GainRanges(
        kc=DEFAULT_RANGES.kc, ke=DEFAULT_RANGES.ke, kv=(tuple(kv), tuple(kv + 1e-3))
    )
    level = tune_level(
        two, LEVEL_CCPM, fragile, narrow, SMALL, late_command_check=late_command_check
    )
    assert level.late_command_check is late_command_check
    assert level.diverged_generations == SMALL.generations and level.incumbent_kept
    assert not level.gains.kv.any()  # the incumbent: the CCS gains, Kv = 0
    assert not level.certified and level.certificate_refusal.startswith("axis beta")


def test_a_card_that_latches_every_period_is_tuned_without_the_late_command_check():
    # Its simulation step is the whole period: a command one step late is not representable.
    from hybrid_mt_ga.machine_variants import late_command_machine, machine_variant

    card_20ms = machine_variant("card_20ms", MachineModel())
    assert late_command_machine(card_20ms) is None
    outcome = tune_loopwise(SHORT_ONE, LEVEL_US, settings=SMALL, machine=card_20ms)
    assert outcome.levels[0].late_command_check is False
    assert late_command_machine(MachineModel()).command_delay_s == 0.01


# -- law profiles: tracking_p (Kc and Kp at US) and paper (Kc alone, Kp = 0) --------------------

AXES = ("x", "y", "z", "alpha", "beta", "gamma")


def test_the_us_genome_is_kc_then_kp_of_every_axis_under_tracking_p_and_kc_alone_under_paper():
    assert LAW_PROFILES == ("tracking_p", "paper")
    tracking = genome_layout(SHORT_ONE, LEVEL_US, law="tracking_p")
    paper = genome_layout(SHORT_ONE, LEVEL_US, law="paper")
    assert len(tracking.variables) == 12 and len(paper.variables) == 6
    assert list(tracking.names) == [f"kc_{a}" for a in AXES] + [f"kp_{a}" for a in AXES]
    assert list(paper.names) == [f"kc_{a}" for a in AXES]
    kp = tracking.variables[6:]
    assert [v.upper for v in kp] == [30.0, 20.0, 30.0, 30.0, 30.0, 30.0]
    assert {v.lower for v in kp} == {0.0} and DEFAULT_RANGES.kp == GainRanges(
        kc=DEFAULT_RANGES.kc, ke=DEFAULT_RANGES.ke, kv=DEFAULT_RANGES.kv
    ).kp
    # CCS and CCPM are the same under both: Ke, then Kv, on the moved axes (one: x, y, z).
    for law in LAW_PROFILES:
        assert list(genome_layout(SHORT_ONE, LEVEL_CCS, law=law).names) == ["ke_x", "ke_y", "ke_z"]
        assert list(genome_layout(SHORT_ONE, LEVEL_CCPM, law=law).names) == [
            "kv_x",
            "kv_y",
            "kv_z",
        ]


def test_genome_values_land_on_their_gains_and_the_rest_is_the_base():
    from hybrid_mt_control.control_law import Gains

    # A base with every family set, so that what is kept and what is overwritten shows.
    base = Gains(*(np.full(6, v) for v in (5.0, 9.0, 11.0, 7.0)))
    values = np.arange(24.0).reshape(2, 12)
    gains = genome_gains(base, values, SHORT_ONE, LEVEL_US, "tracking_p")
    np.testing.assert_array_equal(gains.kc, values[:, :6])
    np.testing.assert_array_equal(gains.kp, values[:, 6:])
    np.testing.assert_array_equal(gains.ke, np.full((2, 6), 9.0))
    np.testing.assert_array_equal(gains.kv, np.full((2, 6), 11.0))
    paper = genome_gains(base, values[:, :6], SHORT_ONE, LEVEL_US, "paper")
    np.testing.assert_array_equal(paper.kc, values[:, :6])
    np.testing.assert_array_equal(paper.kp, np.full((2, 6), 7.0))  # not tuned: the base's
    # Above US the moved axes only (one: x, y, z); the others keep the base's.
    ccs = genome_gains(base, np.array([[1.0, 2.0, 3.0]]), SHORT_ONE, LEVEL_CCS)
    np.testing.assert_array_equal(ccs.ke[0], [1.0, 2.0, 3.0, 9.0, 9.0, 9.0])
    np.testing.assert_array_equal(ccs.kp[0], base.kp)


def test_under_tracking_p_us_tunes_kp_and_the_levels_above_keep_it():
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCS, settings=SMALL)  # tracking_p: the default
    us, ccs = outcome.levels
    assert us.law == ccs.law == "tracking_p" and us.summary()["law"] == "tracking_p"
    assert us.gains.kp.any()
    np.testing.assert_array_equal(ccs.gains.kp, us.gains.kp)
    assert set(us.summary()["gains"]) >= {f"kp_{a}" for a in AXES}


def test_under_paper_kp_stays_zero_at_every_level():
    outcome = tune_loopwise(SHORT_ONE, LEVEL_CCPM, settings=SMALL, law="paper")
    assert [lv.law for lv in outcome.levels] == ["paper"] * 3
    assert all(not lv.gains.kp.any() for lv in outcome.levels)
    assert all(lv.summary()["law"] == "paper" for lv in outcome.levels)
    assert not any(name.startswith("kp_") for lv in outcome.levels for name in lv.gains_on_bound)


def test_an_unknown_law_is_refused_naming_it():
    from hybrid_mt_control.control_law import Gains

    for call in (
        lambda: tune_level(SHORT_ONE, LEVEL_US, Gains.zeros(), settings=SMALL, law="pid"),
        lambda: tune_loopwise(SHORT_ONE, LEVEL_US, settings=SMALL, law="pid"),
        lambda: tune_seeds(SHORT_ONE, [1], SMALL, law="pid", up_to_level=LEVEL_US),
        lambda: genome_layout(SHORT_ONE, LEVEL_US, law="pid"),
    ):
        with pytest.raises(ValueError, match="unknown law profile 'pid'.*tracking_p, paper"):
            call()


def test_the_paper_law_refuses_fixed_gains_with_a_kp():
    from hybrid_mt_control.control_law import Gains

    fixed = Gains(np.ones(6), np.zeros(6), np.zeros(6), np.full(6, 2.0))
    with pytest.raises(ValueError, match="'paper' has no Kp"):
        tune_level(SHORT_ONE, LEVEL_CCS, fixed, settings=SMALL, law="paper")
