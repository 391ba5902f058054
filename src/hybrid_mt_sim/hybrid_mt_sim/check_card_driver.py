"""`ros2 run hybrid_mt_sim check_card_driver`: the card-driver conformance kit's command line.

Runs every check of :mod:`hybrid_mt_sim.conformance_checks` (docs/card-driver-contract.md,
section 9) against a driver executable of any package, resolved as ``ros2 run`` resolves it::

    ros2 run hybrid_mt_sim check_card_driver --package my_pkg --executable my_driver \\
        --clock-mode realtime --machine-file my_machine.yaml

One line per check (PASS, FAIL or SKIP and the reason), then a summary. Exit status: 0 every
selected check passed (or was skipped), 1 a check failed, 2 bad arguments.

This module is the ROS-free shell: argument parsing, the executable's resolution and the choice
of ROS domains. rclpy, numpy and the message packages are imported only after the arguments
are checked, so ``--help`` and a misspelt package answer at once.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hybrid_mt_sim.conformance_common import (
    CLOCK_MODES,
    DEFAULT_NODE_NAME,
    DEFAULT_STARTUP_TIMEOUT_S,
    EXIT_PASSED,
    EXIT_USAGE,
    VALID_DOMAIN_RANGES,
    UsageError,
    valid_domain,
)


def parse_param(text: str) -> tuple[str, str]:
    """``NAME:=VALUE`` (as ``ros2 run ... -p``): VALUE is YAML text, '' for an empty string."""
    name, sep, value = text.partition(":=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"parameter {text!r}: expected NAME:=VALUE")
    return name.strip(), value if value != "" else "''"


def existing_file(text: str) -> str:
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r} is not a file")
    return str(path.resolve())


def domain_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not valid_domain(value):
        ranges = " or ".join(f"{lo}..{hi}" for lo, hi in VALID_DOMAIN_RANGES)
        raise argparse.ArgumentTypeError(f"{value} is outside the valid ROS domains {ranges}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="check_card_driver",
        description=(
            "Check a card driver executable against the card-driver contract "
            "(docs/card-driver-contract.md): start it as a process in an isolated ROS domain "
            "and talk to it over DDS. Prints one PASS/FAIL/SKIP line per check and a summary."
        ),
        epilog=(
            "exit status: 0 every selected check passed or was skipped, 1 a check failed, "
            "2 bad arguments (unknown package, executable, check or file)."
        ),
    )
    parser.add_argument("--package", help="the driver's package (required; no default)")
    parser.add_argument(
        "--executable",
        help="the driver's executable, <package prefix>/lib/<package>/<executable> as `ros2 "
        "run` finds it (required; no default)",
    )
    parser.add_argument(
        "--clock-mode",
        choices=sorted(CLOCK_MODES),
        default="both",
        help="which part of the contract to check: lockstep (a simulated driver that owns "
        "/clock), realtime (every driver; the only part for a hardware driver) or both "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--domain",
        type=domain_id,
        default=None,
        help="ROS domain id of every driver started, 0..101 or 215..232 (default: for each "
        "driver a free domain, tried from a place derived from the pid, never the one in "
        "ROS_DOMAIN_ID nor 0, locked against other checks and graph tests and with no other "
        "node seen in it)",
    )
    parser.add_argument(
        "--machine-file",
        type=existing_file,
        default=None,
        help="machine description (config/machine.yaml form) passed to the driver as the "
        "launch file does: as a --params-file and as the parameter machine_file (default: none, "
        "the driver's own defaults)",
    )
    parser.add_argument(
        "--params-file",
        type=existing_file,
        action="append",
        default=[],
        metavar="FILE",
        help="a ROS parameter file for the driver, after the machine file; repeatable "
        "(default: none)",
    )
    parser.add_argument(
        "-p",
        "--param",
        type=parse_param,
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="a driver parameter (VALUE is YAML, as ros2 run -p); repeatable; wins over the "
        "files. clock_mode is set by each check (default: none)",
    )
    parser.add_argument(
        "--node-name",
        default=DEFAULT_NODE_NAME,
        help="name the driver node is given (-r __node:=NAME), as the launch file names it "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--expect-card-cycle-s",
        type=float,
        default=None,
        metavar="S",
        help="also require the declared card_cycle_s to be S seconds (default: not checked)",
    )
    parser.add_argument(
        "--expect-start-mm",
        type=float,
        nargs=8,
        default=None,
        metavar="MM",
        help="simulated drivers: the 8 axis positions, mm (6 legs, base x, y), of the first "
        "lockstep readings (default: not checked, the check is skipped)",
    )
    parser.add_argument(
        "--startup-timeout-s",
        type=float,
        default=DEFAULT_STARTUP_TIMEOUT_S,
        metavar="S",
        help="wall time a driver has to publish its first readings (default: %(default)g)",
    )
    parser.add_argument(
        "--check",
        action="append",
        default=[],
        metavar="NAME",
        help="run only this check (NAME or MODE/NAME, see --list-checks); repeatable "
        "(default: every check of the selected clock modes)",
    )
    parser.add_argument(
        "--list-checks",
        action="store_true",
        help="list the checks with what each verifies, and exit (default: off)",
    )
    parser.add_argument(
        "--log-dir",
        default=None,
        help="directory for the drivers' output and parameter files (default: a new "
        "temporary directory, named in the summary)",
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="after a FAIL line, the whole failure message and the end of the driver's log "
        "(default: off)",
    )
    return parser


def resolve_executable(package: str, executable: str) -> Path:
    """``<package prefix>/lib/<package>/<executable>``, as ``ros2 run`` finds it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise UsageError(
            f"--package {package!r}: no such package in the ament index (AMENT_PREFIX_PATH); "
            "is its install sourced?"
        ) from None
    path = Path(prefix) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise UsageError(
            f"--executable {executable!r}: package {package!r} has no such executable ({path})"
        )
    return path


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list_checks:
        from hybrid_mt_sim import conformance_checks

        conformance_checks.list_checks()
        return EXIT_PASSED
    for option in ("package", "executable"):
        if not getattr(args, option):
            parser.error(f"the argument --{option} is required")
    try:
        path = resolve_executable(args.package, args.executable)
    except UsageError as error:
        print(f"check_card_driver: {error}", file=sys.stderr)
        return EXIT_USAGE
    # Only now the heavy part (rclpy, numpy, the messages): see the module docstring.
    from hybrid_mt_sim import conformance_runner

    try:
        return conformance_runner.run_from_arguments(args, path)
    except UsageError as error:
        print(f"check_card_driver: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("check_card_driver: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
