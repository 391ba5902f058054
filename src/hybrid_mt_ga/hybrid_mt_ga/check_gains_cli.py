"""check_gains: the stability certificate of a gains file on this machine (docs/stability.md).

Prints the spectral radius of the closed loop per configuration group and each axis's classical
margins (axis x mu x delay), then one line: certified, or why not. Exit status 0: certified;
1: not certified; 2: the file, the trajectory or the machine file cannot be used.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "check_gains"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        epilog="Exit status: 0 certified, 1 not certified, 2 bad input.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("gains_file", type=Path, help="a gains file (ccpm_controller parameters)")
    parser.add_argument(
        "--trajectory",
        default=None,
        help="also cover this path's tangents: one, two, three, a CSV or a part program",
    )
    parser.add_argument(
        "--level",
        choices=("US", "CCS", "CCPM"),
        default=None,
        help="the control level to certify (default: the file's, else CCPM, as the controller)",
    )
    parser.add_argument(
        "--machine-file", type=Path, default=None, help="machine file (default: the installed one)"
    )
    return parser


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from hybrid_mt_control.machine import MachineConfigError, load_machine
    from hybrid_mt_control.stability import LoopModel, certify
    from hybrid_mt_control.trajectories import TrajectoryError
    from hybrid_mt_control.trajectory_loading import load_trajectory
    from hybrid_mt_ga.gains_file import GainsFileError, read_gains_file

    try:
        machine = load_machine(args.machine_file) if args.machine_file else load_machine()
        model = LoopModel.from_config(machine)
    except (MachineConfigError, ValueError, OSError) as exc:
        return _fail(f"machine file: {exc}")
    try:
        gains_file = read_gains_file(args.gains_file)
    except GainsFileError as exc:
        return _fail(str(exc))
    trajectory = None
    if args.trajectory is not None:
        try:
            trajectory = load_trajectory(
                args.trajectory, machine.control_period_s, machine=machine
            )
        except (TrajectoryError, OSError, ValueError) as exc:
            return _fail(f"--trajectory {args.trajectory}: {exc}")
    level = args.level or gains_file.level or "CCPM"
    certificate = certify(gains_file.applied(level), model, trajectory)
    print(f"{args.gains_file} at {level}" + (f", path {args.trajectory}" if trajectory else ""))
    print(certificate.summary())
    print()
    print(certificate.table())
    print()
    if certificate.proven:
        print(
            f"certified: spectral radius at most {certificate.worst_radius:.5f} per period, "
            f"gain margin {certificate.limits.gain_margin:g}, one step late"
        )
        return 0
    print(f"not certified: {certificate.refusal}")
    return 1


if __name__ == "__main__":
    sys.exit(main())
