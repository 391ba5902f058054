"""The trajectory a run names (a launch argument, a CLI option, a tuning goal), loaded: a paper
name, a CSV path or a part program; and refused as a start-up would refuse it, ROS-free."""

from __future__ import annotations

import csv
from pathlib import Path

from hybrid_mt_control.feed_planning import plan_program_file
from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_control.part_program import is_program_path
from hybrid_mt_control.trajectories import (
    PAPER_TRAJECTORIES,
    Trajectory,
    TrajectoryError,
    UnknownTrajectoryError,
    check_feasibility,
    paper_trajectory,
    trajectory_from_csv,
)

__all__ = ["load_checked_trajectory", "load_trajectory", "trajectory_refusal"]


def load_trajectory(
    spec: str | Path, period_s: float = 0.02, duration_s: float = 10.0, machine=None
) -> Trajectory:
    """The trajectory a user names: a paper trajectory ("one", "two", "three") sampled at
    ``period_s`` for ``duration_s``; a part program (``.ngc``, ``.nc``, ``.gcode``, ``.tap``:
    parsed and feed-planned at ``period_s`` within the limits of ``machine``, a MachineConfig,
    default machine.yaml; ``hybrid_mt_control.feed_planning``); else a CSV file
    (``trajectory_from_csv``: its own period and length, ``period_s`` and ``duration_s`` do not
    apply).

    A spec that is neither raises :class:`UnknownTrajectoryError` naming it and the choices
    (a bare FileNotFoundError would hide that "four" was meant as a name).
    """
    text = str(spec)
    if text in PAPER_TRAJECTORIES:
        return paper_trajectory(text, period_s=period_s, duration_s=duration_s)
    if not text.strip() or not Path(text).exists():
        raise UnknownTrajectoryError(
            f"unknown trajectory {text!r}: not one of "
            f"{', '.join(PAPER_TRAJECTORIES)} and no such CSV file or part program"
        )
    if is_program_path(text):
        return plan_program_file(text, period_s, machine).trajectory
    return trajectory_from_csv(text)


def load_checked_trajectory(
    spec: str | Path,
    period_s: float,
    duration_s: float = 10.0,
    geometry: PlatformGeometry | None = None,
    base_travel_mm: float = 100.0,
    machine=None,
) -> Trajectory:
    """The trajectory a run names, refused as a start-up would refuse it: ``load_trajectory``
    (a part program planned within ``machine``'s limits), a CSV sampled at another period than
    ``period_s``, then ``check_feasibility`` (legs inside the stroke, base inside +/-
    ``base_travel_mm``, no singular pose). Raises :class:`TrajectoryError` with one sentence;
    the generator and the launch preflight both call this."""
    try:
        trajectory = load_trajectory(spec, period_s, duration_s, machine)
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise TrajectoryError(f"trajectory {str(spec)!r}: cannot be read ({error})") from None
    if abs(trajectory.period_s - period_s) > 1e-9:
        raise TrajectoryError(
            f"trajectory {str(spec)!r} is sampled every {trajectory.period_s:g} s, "
            f"control_period_s is {period_s:g} s"
        )
    check_feasibility(trajectory, geometry, base_travel_mm=base_travel_mm)
    return trajectory


def trajectory_refusal(
    spec: str | Path,
    period_s: float,
    duration_s: float = 10.0,
    geometry: PlatformGeometry | None = None,
    base_travel_mm: float = 100.0,
    machine=None,
) -> str:
    """'' if :func:`load_checked_trajectory` accepts ``spec``, else its one-sentence reason
    (an unreadable file too). Never raises."""
    try:
        load_checked_trajectory(spec, period_s, duration_s, geometry, base_travel_mm, machine)
    except ValueError as error:  # TrajectoryError, or a geometry the kinematics refuse
        return str(error)
    return ""
