"""The runner's preflight: every launch argument checked before any node starts.

A bad setting is refused with one line naming the argument, its value and the rule
(:class:`PreflightError`), so that nothing moves and nobody waits for a graph that cannot run.
The checks are the ones the nodes make at their own start-up, called here through the same
functions (trajectory_loading.load_checked_trajectory, machine.load_machine,
gains_file.read_gains_file), so the runner and the nodes cannot disagree. Cheap checks (choices,
numbers, files that exist) come first, so most mistakes are refused before numpy and numba load.
ROS-free apart from the ament index, which finds the driver executable as `ros2 run` does.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "LaunchArgument",
    "LaunchError",
    "PreflightError",
    "check_choice",
    "check_launch_arguments",
]


class LaunchError(ValueError):
    """A launch file or argument the runner cannot honour (runner re-exports it)."""


class PreflightError(ValueError):
    """A launch argument the graph cannot run with; its text is the one line to print."""


@dataclass(frozen=True)
class LaunchArgument:
    """An ``arg`` entry of the launch file: its default, description and ``choice`` values."""

    name: str
    default: str | None
    description: str
    choices: tuple[str, ...] = ()


def _refuse(name: str, value: str, rule: str) -> PreflightError:
    # One line, even for a loader's multi-line message (a YAML error points at the column).
    return PreflightError(f"{name}:={value!r}: {' '.join(rule.split())}")


def check_choice(argument: LaunchArgument, value: str) -> None:
    """The ``choice`` rule of the launch format (`ros2 launch` refuses the same values)."""
    if argument.choices and value not in argument.choices:
        raise _refuse(argument.name, value, f"must be one of {', '.join(argument.choices)}")


def _integer(variables: dict[str, str], name: str, low: int, high: int) -> None:
    value = variables[name]
    try:
        number = int(value.strip())
    except ValueError:
        raise _refuse(name, value, f"must be an integer in {low}..{high}") from None
    if not low <= number <= high:
        raise _refuse(name, value, f"must be an integer in {low}..{high}")


def _real(variables: dict[str, str], name: str, low: float, high: float) -> None:
    value = variables[name]
    try:
        number = float(value.strip())
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and low <= number <= high):
        raise _refuse(name, value, f"must be a number in {low:g}..{high:g}")


def _existing_file(variables: dict[str, str], name: str, what: str) -> Path:
    value = variables[name]
    path = Path(value)
    if not value.strip() or not path.is_file():
        raise _refuse(name, value, f"no such {what} file")
    return path


#: The values a launch condition (``if:``) takes, as launch's IfCondition reads them (any case).
CONDITION_TRUE, CONDITION_FALSE = ("true", "1"), ("false", "0")


def _condition(variables: dict[str, str], name: str) -> bool:
    value = variables.get(name, "false")
    if value.strip().lower() not in CONDITION_TRUE + CONDITION_FALSE:
        raise _refuse(name, value, "must be true or false (or 1 / 0, any case)")
    return value.strip().lower() in CONDITION_TRUE


def _bag_path_free(variables: dict[str, str]) -> None:
    value = variables.get("bag_path", "")
    if not _condition(variables, "record") or not value.strip():
        return
    path = Path(value)
    if path.exists():
        raise _refuse("bag_path", value, "already exists; a bag is never overwritten")
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise _refuse("bag_path", value, f"cannot be created: {existing} is not writable")


def _live_view_port_free(variables: dict[str, str]) -> None:
    """With live_view:=true, its port must be free: refused here, before any node starts (the
    node would refuse it too, once the graph is up)."""
    import socket

    if not _condition(variables, "live_view"):
        return
    port = variables.get("live_view_port", "8765")
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds
        try:
            probe.bind(("127.0.0.1", int(port)))
        except OSError as error:
            raise _refuse(
                "live_view_port", port, f"127.0.0.1:{port} is in use ({error.strerror})"
            ) from None


def _node_tables() -> dict:
    """(package, executable) -> the parameter table the node itself checks at start-up."""
    from hybrid_mt_bringup import node_cli as bringup
    from hybrid_mt_control import node_cli as control
    from hybrid_mt_ga import node_cli as ga
    from hybrid_mt_sim import node_cli as sim

    tables = (
        control.TRAJECTORY_GENERATOR,
        control.CCPM_CONTROLLER,
        control.IK_SPLITTER,
        ga.MU_ALLOCATOR,
        ga.GAIN_TUNER,
        sim.PCI8134_SIM,
        sim.PCI8134_SIM_IDEAL,
        bringup.RECORDER,
        bringup.LIVE_VIEW,
    )
    return {(t.package, t.executable): t for t in tables}


def _node_parameters(nodes, machine_path: Path) -> None:
    """Every name/value parameter the launch gives a node of this project, against the node's
    own table (type, range, choices, machine.yaml bounds): what the node would refuse at
    start-up, refused before any node starts. Another package's driver checks its own."""
    import yaml

    from hybrid_mt_control.node_parameters import node_parameters_refusal, read_machine_document

    tables = _node_tables()
    document = read_machine_document(machine_path)
    for name, where, given in _launched_values(nodes):
        table = tables.get(where)
        if table is None:
            continue
        # As runner.NodeSpec.command writes them into the node's parameter file (rcl reads a
        # composed graph's NODE:PARAM:=VALUE as YAML too).
        values = {key: yaml.safe_load(value) if value != "" else "" for key, value in given}
        why = node_parameters_refusal(table, values, document)
        if not why and table.executable == "mu_allocator":
            why = _allocation_profile_refusal(table, values, document)
        if why:
            raise PreflightError(f"{name}: {why}")


def _launched_values(nodes):
    """(node name, (package, executable), [(parameter, value text)]) of every node the launch
    starts: a composed_graph entry's hosted nodes each with their own values."""
    from hybrid_mt_bringup.composed import CompositionError, hosted_parameters

    for spec in nodes:
        if (spec.package, spec.executable) != ("hybrid_mt_bringup", "composed_graph"):
            yield spec.name, (spec.package, spec.executable), spec.params
            continue
        try:
            hosted = hosted_parameters(spec.arguments)
        except CompositionError as error:
            raise PreflightError(f"composed_graph: {error}") from None
        for name, (where, given) in hosted.items():
            yield name, where, list(given.items())


def _allocation_profile_refusal(table, values: dict, document: dict) -> str:
    """mu_allocator's profile with its warm_start and change_weight, through the node's own
    mapping (allocation.ga_options_for_profile): custom's options with another profile are
    refused, as the node refuses them."""
    from hybrid_mt_control.node_parameters import machine_document_value
    from hybrid_mt_ga.allocation import ga_options_for_profile

    def value(name: str):
        row = table.param(name)
        return values.get(name, machine_document_value(document, row.machine) or row.default)

    try:
        ga_options_for_profile(value("profile"), value("warm_start"), value("change_weight"))
    except ValueError as error:
        return f"parameter {error} (launch argument allocation_profile:=custom)"
    return ""


# The node parameters these arguments become declare the same ranges (mu_allocator.seed,
# process_niceness, realtime_priority, process_cpu, mu_allocator.change_weight).
_INTEGERS = {
    "allocation_seed": (0, 2**31 - 1),
    "process_niceness": (-20, 19),
    "realtime_priority": (0, 98),
    "process_cpu": (-1, 1023),
    "live_view_port": (1, 65535),
}
_REALS = {"allocation_change_weight": (0.0, 1e6)}


def check_launch_arguments(
    variables: dict[str, str],
    declared: dict[str, LaunchArgument],
    nodes=(),
) -> None:
    """Raise :class:`PreflightError` for the first launch argument the graph cannot run with.

    ``variables``: the resolved arguments (runner.parse_launch); ``declared``: the launch file's
    argument entries; ``nodes``: the runner's NodeSpecs, whose executables must be installed.
    """
    for name, argument in declared.items():
        if name in variables:
            check_choice(argument, variables[name])
    for name, (first, last) in _INTEGERS.items():
        if name in variables:
            _integer(variables, name, first, last)
    for name, (low, high) in _REALS.items():
        if name in variables:
            _real(variables, name, low, high)
    if (
        int(variables.get("realtime_priority", "0")) > 0
        and variables.get("clock_mode") != "realtime"
    ):
        raise _refuse(
            "realtime_priority",
            variables["realtime_priority"],
            "needs clock_mode:=realtime (a lockstep graph runs as fast as it can: at SCHED_FIFO "
            "it would starve the host)",
        )
    _bag_path_free(variables)
    _live_view_port_free(variables)
    for spec in nodes:
        try:
            spec.executable_path()
        except LaunchError as error:
            if spec.package == variables.get("driver_package"):
                name = "driver_package" if "not in the ament index" in str(error) else ""
                name = name or "driver_executable"
                raise _refuse(name, variables[name], str(error)) from None
            raise PreflightError(f"{error} (is the workspace built and sourced?)") from None
    trajectory = variables.get("trajectory", "")
    from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES

    if trajectory not in PAPER_TRAJECTORIES and not Path(trajectory).is_file():
        raise _refuse(
            "trajectory",
            trajectory,
            f"not one of {', '.join(PAPER_TRAJECTORIES)} and no such CSV file or part program",
        )
    machine_path = _existing_file(variables, "machine_file", "machine")
    # Given or the launch file's default (a paper trajectory's shipped file, else the general
    # set): certified on this run's path below either way.
    gains_path = variables.get("gains_file", "")
    if not Path(gains_path).is_file():
        raise _refuse("gains_file", gains_path, "no such gains file")
    _node_parameters(nodes, machine_path)
    # The files' contents: the loaders the nodes use.
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.trajectory_loading import load_checked_trajectory
    from hybrid_mt_ga.gains_file import read_gains_file

    try:
        machine = load_machine(machine_path)
    except (ValueError, OSError) as error:
        raise _refuse("machine_file", str(machine_path), str(error)) from None
    try:
        gains_file = read_gains_file(gains_path)
    except ValueError as error:
        raise _refuse("gains_file", gains_path, str(error)) from None
    try:
        path = load_checked_trajectory(
            trajectory,
            machine.control_period_s,
            geometry=machine.geometry,
            base_travel_mm=machine.base_travel_mm,
            machine=machine,
        )
    except ValueError as error:
        raise _refuse("trajectory", trajectory, str(error)) from None
    # The controller refuses gains without a stability certificate; so does the runner, first,
    # and on this path's tangents too (docs/stability.md).
    from hybrid_mt_control.stability import LoopModel, certify

    level = variables.get("control_level", "CCPM")
    certificate = certify(
        gains_file.applied(level), LoopModel.from_config(machine), path, with_margins=False
    )
    if not certificate.proven:
        raise _refuse(
            "gains_file", gains_path, f"no stability certificate at {level}: {certificate.refusal}"
        )
