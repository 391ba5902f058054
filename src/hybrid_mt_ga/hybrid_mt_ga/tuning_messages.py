"""TuneGains messages and the tuner's outcomes, both ways: ``gain_tuner`` builds its result from
a ``TuningOutcome``, ``tune_gains`` rebuilds the ``TuningOutcome`` from the result (what
tuning_report's summary and campaign_record read), so the two write the same files.

Why gains are not usable is worded by ``tuning_report.refusal_of``, so the action's result and
tune_offline give the same reason.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_mt_control.gains import Gains
from hybrid_mt_ga.engine import GenerationRecord
from hybrid_mt_ga.tuning import LevelOutcome, TuningOutcome, family_name
from hybrid_mt_ga.tuning_report import refusal_of
from hybrid_mt_msgs.action import TuneGains
from hybrid_mt_msgs.msg import GainSet, LevelResult, PathResult

if TYPE_CHECKING:
    from hybrid_mt_ga.tuning_goal import TuningJob

__all__ = [
    "NOTHING_USABLE",
    "gains_to_msg",
    "level_to_msg",
    "msg_to_gains",
    "outcome_from_result",
    "outcome_to_result",
    "unusable_message",
]

#: How the result message of a tuning whose gains are not usable starts (then the reason).
NOTHING_USABLE = "nothing usable"
#: The fields LevelOutcome and LevelResult share by name, by type (the message's setters take
#: float, int and bool only, not numpy's).
LEVEL_FLOATS = (
    "iae_position_mm",
    "iae_orientation_rad",
    "er_max_position_mm",
    "er_max_orientation_rad",
    "best_cost",
    "wall_time_s",
    "incumbent_cost",
    "iae_orientation_ab_rad",
    "er_max_orientation_ab_rad",
    "spectral_radius",
    "path_distance_max_mm",
    "peak_weight",
)
LEVEL_COUNTS = ("evaluations", "diverged_generations", "distinct_genomes", "certified_genomes")
LEVEL_FLAGS = ("incumbent_kept", "late_command_check")
#: PathResult's figures: the keys of a LevelOutcome.per_path row besides ``trajectory``.
PATH_FIGURES = (
    "iae_position_mm",
    "iae_orientation_rad",
    "er_max_position_mm",
    "er_max_orientation_rad",
    "iae_orientation_ab_rad",
    "er_max_orientation_ab_rad",
    "path_distance_max_mm",
    "speed_mm_per_s",
)


def gains_to_msg(gains: Gains) -> GainSet:
    return GainSet(
        kc=[float(v) for v in gains.kc],
        ke=[float(v) for v in gains.ke],
        kv=[float(v) for v in gains.kv],
        kp=[float(v) for v in gains.kp],
    )


def msg_to_gains(msg: GainSet) -> Gains:
    return Gains(
        kc=np.array(msg.kc, dtype=float),
        ke=np.array(msg.ke, dtype=float),
        kv=np.array(msg.kv, dtype=float),
        kp=np.array(msg.kp, dtype=float),
    )


def level_to_msg(level: LevelOutcome) -> LevelResult:
    return LevelResult(
        control_level=level.level,
        gains=gains_to_msg(level.gains),
        **{name: float(getattr(level, name)) for name in LEVEL_FLOATS},
        **{name: int(getattr(level, name)) for name in LEVEL_COUNTS},
        **{name: bool(getattr(level, name)) for name in LEVEL_FLAGS},
        gains_on_bound=list(level.gains_on_bound),
        allocation_check=[float(mu) for mu in level.allocation_check],
        certificate_refusal=level.certificate_refusal,
        usable=level.usable,
        per_path=[
            PathResult(
                trajectory=row["trajectory"], **{name: float(row[name]) for name in PATH_FIGURES}
            )
            for row in level.per_path
        ],
    )


def unusable_message(outcome: TuningOutcome) -> str:
    """The result message of a tuning whose gains are not usable."""
    return f"{NOTHING_USABLE}: {refusal_of(outcome)}"


def outcome_to_result(outcome: TuningOutcome, wall_time_s: float) -> TuneGains.Result:
    """The result's data (success and message are the server's to set)."""
    result = TuneGains.Result()
    if outcome.levels:
        result.gains = gains_to_msg(outcome.gains)
    result.levels = [level_to_msg(level) for level in outcome.levels]
    result.evaluations = int(outcome.evaluations)
    result.wall_time_s = float(wall_time_s)
    result.gains_on_bound = [name for level in outcome.levels for name in level.gains_on_bound]
    result.usable = outcome.usable
    result.refusal = "" if outcome.usable else refusal_of(outcome)
    return result


def outcome_from_result(
    result: TuneGains.Result, job: TuningJob, cancelled: bool, history: dict[int, list]
) -> TuningOutcome:
    """The server's result as a TuningOutcome, with the per-generation history rebuilt from the
    feedback (``history``: level -> its Feedback messages)."""
    empty = np.zeros(0)
    levels = []
    for i, lv in enumerate(result.levels):
        last = i == len(result.levels) - 1
        records = [
            GenerationRecord(
                generation=f.generation - 1,
                best_cost=f.best_cost,
                mean_cost=f.mean_cost,
                n_finite=-1,
                best_values=empty,
                best_genes=empty,
                best_cost_so_far=f.best_cost_so_far,
                evaluations=f.evaluations,
            )
            for f in sorted(history.get(lv.control_level, []), key=lambda f: f.generation)
        ]
        levels.append(
            LevelOutcome(
                level=lv.control_level,
                gains=msg_to_gains(lv.gains),
                **{name: getattr(lv, name) for name in LEVEL_FLOATS + LEVEL_COUNTS + LEVEL_FLAGS},
                gains_on_bound=list(lv.gains_on_bound),
                allocation_check=tuple(lv.allocation_check),
                certificate_refusal=lv.certificate_refusal,
                stop_reason="cancelled" if cancelled and last else "max_generations",
                history=records,
                law=job.law,
                per_path=[
                    {"trajectory": p.trajectory, **{k: getattr(p, k) for k in PATH_FIGURES}}
                    for p in lv.per_path
                ],
            )
        )
    return TuningOutcome(family_name(job.paths), job.settings.seed, levels)
