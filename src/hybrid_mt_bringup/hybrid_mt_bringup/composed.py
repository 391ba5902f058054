"""The composed graph: the loop's nodes in one process, spun by one executor (docs/graph.md).

Each node is the same rclpy Node class its own executable runs, with the same name, so the
parameter files keyed by node name reach it unchanged. The launch arguments each node gets as
name/value parameters come as ``NODE:PARAM:=VALUE`` (or ``PARAM:=VALUE`` for every hosted node)
and become rcl's node-keyed ``-p NODE:PARAM:=VALUE`` rules, placed after every parameter file:
they win over a file's value, as the launch file's values do in the graph of five processes.

    composed_graph [--driver-package PKG] [--driver EXE] [--exclude NODES]
                   [NODE:PARAM:=VALUE ...] [--ros-args ...]

This module is light (no ROS) up to :func:`main`; the preflight reads a composed launch entry
with :func:`hosted_parameters`.
"""

from __future__ import annotations

import argparse
import re
import sys

#: Node name -> (package, executable, "module:Class"), in the order the nodes are built: the
#: consumers before the producers, so that the first reading and reference find their readers.
LOOP_NODES = {
    "mu_allocator": ("hybrid_mt_ga", "mu_allocator", "hybrid_mt_ga.mu_allocator_node:MuAllocator"),
    "ik_splitter": (
        "hybrid_mt_control",
        "ik_splitter",
        "hybrid_mt_control.ik_splitter_node:IkSplitter",
    ),
    "ccpm_controller": (
        "hybrid_mt_control",
        "ccpm_controller",
        "hybrid_mt_control.ccpm_controller_node:CcpmController",
    ),
    "trajectory_generator": (
        "hybrid_mt_control",
        "trajectory_generator",
        "hybrid_mt_control.trajectory_generator_node:TrajectoryGenerator",
    ),
}
#: The card drivers this process can host (the sim package's); any other runs in its own.
DRIVER_NODE = "pci8134_sim"
SIM_PACKAGE = "hybrid_mt_sim"
SIM_DRIVERS = {
    "pci8134_sim": "hybrid_mt_sim.pci8134_sim_node:Pci8134Sim",
    "pci8134_sim_ideal": "hybrid_mt_sim.ideal_card_node:IdealCardSim",
}
NODE_NAMES = (DRIVER_NODE, *LOOP_NODES)

_ASSIGNMENT = re.compile(
    r"^(?:(?P<node>[A-Za-z_]\w*):)?(?P<param>[A-Za-z_][\w.]*):=(?P<value>.*)$"
)


class CompositionError(ValueError):
    """A composed-graph command line this process cannot run with (one sentence)."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="composed_graph",
        description="The hybrid machine tool's loop nodes (trajectory_generator, ccpm_controller, "
        "ik_splitter, mu_allocator and the sim card driver) in one process with one executor: "
        "no process switch and no inter-process delivery inside a control period. Each node "
        "keeps its name, parameters, topics and /diagnostics; `ros2 run <pkg> <node> --help` "
        "lists a node's parameters. The launch file runs it with composed:=true.",
        epilog="Parameters: NODE:PARAM:=VALUE sets one node's parameter, PARAM:=VALUE every "
        "hosted node's; both win over a --params-file value, as a launch argument does. "
        "Parameter files (--ros-args --params-file FILE) are keyed by node name as for the "
        "separate executables. Exit 2 with one line if a node refuses its settings.",
    )
    parser.add_argument(
        "--driver-package",
        default=SIM_PACKAGE,
        help="package of the card driver: hosted here only if it is hybrid_mt_sim, else the "
        "driver runs in its own process (started by the launch file)",
    )
    parser.add_argument(
        "--driver",
        default="pci8134_sim",
        help=f"card driver executable ({', '.join(SIM_DRIVERS)} are hosted)",
    )
    parser.add_argument(
        "--exclude",
        default="",
        help="comma-separated node names left to their own processes (e.g. mu_allocator, so "
        "the allocation service can be stopped and restarted alone)",
    )
    parser.add_argument(
        "parameters", nargs="*", metavar="[NODE:]PARAM:=VALUE", help="parameter values"
    )
    return parser


def hosted_nodes(driver_package: str, driver: str, exclude: str) -> dict[str, str]:
    """Node name -> "module:Class" of every node this process hosts, in build order."""
    excluded = {name.strip() for name in exclude.split(",") if name.strip()}
    unknown = excluded - set(NODE_NAMES)
    if unknown:
        raise CompositionError(
            f"--exclude {exclude!r}: {', '.join(sorted(unknown))} is not a node of the graph "
            f"({', '.join(NODE_NAMES)})"
        )
    nodes = {name: row[2] for name, row in LOOP_NODES.items() if name not in excluded}
    if driver_package == SIM_PACKAGE and DRIVER_NODE not in excluded:
        if driver not in SIM_DRIVERS:
            raise CompositionError(
                f"--driver {driver!r}: {SIM_PACKAGE} has no such driver ({', '.join(SIM_DRIVERS)})"
            )
        nodes[DRIVER_NODE] = SIM_DRIVERS[driver]
    if not nodes:
        raise CompositionError("every node is excluded: nothing to run")
    return nodes


def node_package_executable(name: str, driver: str) -> tuple[str, str]:
    """(package, executable) whose parameter table a hosted node ``name`` checks."""
    if name == DRIVER_NODE:
        return SIM_PACKAGE, driver
    package, executable, _ = LOOP_NODES[name]
    return package, executable


def node_class_path(name: str, driver: str) -> str:
    """ "module:Class" of a hosted node ``name``."""
    return SIM_DRIVERS[driver] if name == DRIVER_NODE else LOOP_NODES[name][2]


def parse_command_line(arguments) -> tuple[argparse.Namespace, dict[str, dict[str, str]]]:
    """(options, node -> {parameter: value text}) of the arguments before ``--ros-args``."""
    options = _parser().parse_args(list(arguments))
    hosted = hosted_nodes(options.driver_package, options.driver, options.exclude)
    values: dict[str, dict[str, str]] = {name: {} for name in hosted}
    for item in options.parameters:
        match = _ASSIGNMENT.match(item)
        if match is None:
            raise CompositionError(f"{item!r}: parameters are [NODE:]PARAM:=VALUE")
        node, param, value = match.group("node", "param", "value")
        if node is not None and node not in NODE_NAMES:
            raise CompositionError(
                f"{item!r}: {node} is not a node of the graph ({', '.join(NODE_NAMES)})"
            )
        # A node that runs in its own process (excluded, or another package's driver) gets its
        # values there: they are not this process's.
        for name in [node] if node else hosted:
            if name in hosted:
                values[name][param] = value
    return options, values


def hosted_parameters(arguments) -> dict[str, tuple[tuple[str, str], dict[str, str]]]:
    """Node name -> ((package, executable), {parameter: value text}) for a composed entry's
    arguments, as the preflight checks each node's values against its own table."""
    options, values = parse_command_line(arguments)
    return {
        name: (node_package_executable(name, options.driver), given)
        for name, given in values.items()
    }


def ros_arguments(values: dict[str, dict[str, str]]) -> list[str]:
    """rcl's node-keyed parameter rules for ``values``, in one --ros-args section."""
    rules = ["--ros-args"]
    for node, given in values.items():
        for param, value in given.items():
            rules += ["-p", f"{node}:{param}:={value}"]
    return rules


def _split_argv(argv: list[str]) -> tuple[list[str], list[str]]:
    """(this program's arguments, the ROS arguments from the first --ros-args on)."""
    if "--ros-args" in argv:
        at = argv.index("--ros-args")
        return argv[:at], argv[at:]
    return argv, []


def main(argv=None) -> int:
    import importlib

    argv = list(sys.argv if argv is None else argv)
    own, ros = _split_argv(argv[1:])
    try:
        options, values = parse_command_line(own)
    except CompositionError as error:
        print(f"composed_graph: error: {error}", file=sys.stderr)
        return 2
    named_classes = []
    for name in values:  # the hosted nodes, in build order
        module, _, cls = node_class_path(name, options.driver).partition(":")
        named_classes.append((name, getattr(importlib.import_module(module), cls)))
    from hybrid_mt_control.graph_interface import run_nodes

    run_nodes(named_classes, [argv[0], *ros, *ros_arguments(values)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
