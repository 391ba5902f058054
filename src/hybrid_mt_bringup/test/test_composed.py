"""The composed graph's command line, and the launch file's split of the nodes between it and
their own processes (no ROS graph started)."""

import itertools

import pytest

from hybrid_mt_bringup.composed import (
    NODE_NAMES,
    CompositionError,
    hosted_nodes,
    hosted_parameters,
    parse_command_line,
    ros_arguments,
)
from hybrid_mt_bringup.preflight import PreflightError, check_launch_arguments
from hybrid_mt_bringup.runner import declared_arguments, default_launch_file, parse_launch


def test_every_loop_node_and_the_sim_driver_are_hosted_by_default_consumers_first():
    hosted = hosted_nodes("hybrid_mt_sim", "pci8134_sim", "")
    assert list(hosted) == [
        "mu_allocator",
        "ik_splitter",
        "ccpm_controller",
        "trajectory_generator",
        "pci8134_sim",
    ]
    assert hosted["pci8134_sim"].endswith(":Pci8134Sim")
    assert hosted_nodes("hybrid_mt_sim", "pci8134_sim_ideal", "")["pci8134_sim"].endswith(
        ":IdealCardSim"
    )


def test_another_packages_driver_and_excluded_nodes_stay_in_their_own_processes():
    assert "pci8134_sim" not in hosted_nodes("acme_card", "pci8134_real", "")
    assert list(hosted_nodes("hybrid_mt_sim", "pci8134_sim", "mu_allocator, pci8134_sim")) == [
        "ik_splitter",
        "ccpm_controller",
        "trajectory_generator",
    ]


@pytest.mark.parametrize(
    "arguments, words",
    [
        (["--exclude", "mu_alocator"], "mu_alocator is not a node"),
        (["--driver", "pci9999"], "no such driver"),
        (["--exclude", ",".join(NODE_NAMES)], "nothing to run"),
        (["ccpm_controller:control_level=US"], "[NODE:]PARAM:=VALUE"),
        (["controler:control_level:=US"], "controler is not a node of the graph"),
    ],
)
def test_a_bad_command_line_is_refused_in_one_sentence(arguments, words):
    with pytest.raises(CompositionError, match=words.replace("[", r"\[").replace("]", r"\]")):
        parse_command_line(arguments)


def test_values_go_to_their_node_and_unprefixed_ones_to_every_hosted_node():
    _, values = parse_command_line(
        [
            "--exclude=mu_allocator",
            "clock_mode:=realtime",
            "ccpm_controller:control_level:=US",
            "mu_allocator:seed:=3",
            "trajectory_generator:trajectory:=/a b/c.ngc",
        ]
    )
    assert set(values) == {"ik_splitter", "ccpm_controller", "trajectory_generator", "pci8134_sim"}
    assert all(v["clock_mode"] == "realtime" for v in values.values())
    assert values["ccpm_controller"]["control_level"] == "US"
    assert values["trajectory_generator"]["trajectory"] == "/a b/c.ngc"
    assert not any("seed" in v for v in values.values())  # mu_allocator runs elsewhere
    rules = ros_arguments(values)
    assert rules[0] == "--ros-args"
    assert ["-p", "ccpm_controller:control_level:=US"] == rules[
        rules.index("ccpm_controller:control_level:=US") - 1 : rules.index(
            "ccpm_controller:control_level:=US"
        )
        + 1
    ]
    assert hosted_parameters(["--driver", "pci8134_sim_ideal"])["pci8134_sim"][0] == (
        "hybrid_mt_sim",
        "pci8134_sim_ideal",
    )


def _started(arguments: dict) -> tuple[list[str], dict]:
    """Node names started by the launch file: processes of their own, then composed ones."""
    _, nodes = parse_launch(default_launch_file(), arguments)
    own = [spec.name for spec in nodes if spec.executable != "composed_graph"]
    composed = [spec for spec in nodes if spec.executable == "composed_graph"]
    hosted = hosted_parameters(composed[0].arguments) if composed else {}
    assert len(composed) <= 1
    return own + list(hosted), hosted


@pytest.mark.parametrize(
    "composed, exclude, driver_package",
    list(
        itertools.product(
            ["true", "false"],
            ["", "mu_allocator", "pci8134_sim,ik_splitter"],
            ["hybrid_mt_sim", "hybrid_mt_ga"],
        )
    ),
)
def test_the_launch_file_starts_every_node_once_whether_composed_or_not(
    composed, exclude, driver_package
):
    names, hosted = _started(
        {"composed": composed, "composed_exclude": exclude, "driver_package": driver_package}
    )
    assert sorted(names) == sorted(NODE_NAMES)
    if composed == "false":
        assert not hosted
    else:
        excluded = set(filter(None, exclude.split(",")))
        if driver_package != "hybrid_mt_sim":
            excluded.add("pci8134_sim")
        assert set(hosted) == set(NODE_NAMES) - excluded


def test_a_composed_node_gets_the_same_launch_values_as_its_own_process():
    arguments = {
        "trajectory": "one",
        "control_level": "CCS",
        "clock_mode": "realtime",
        "allocation_seed": "7",
        "process_niceness": "3",
        "realtime_priority": "5",
    }
    _, separate = parse_launch(default_launch_file(), arguments)
    _, hosted = _started({**arguments, "composed": "true"})
    for spec in separate:
        given = dict(spec.params)
        assert hosted[spec.name][1] == given, spec.name


def test_the_preflight_checks_a_composed_nodes_values_and_refuses_a_priority_in_lockstep():
    launch = default_launch_file()
    declared = declared_arguments(launch)
    for arguments, words in (
        (
            {"composed": "true", "allocation_profile": "paper", "allocation_change_weight": "5.0"},
            "mu_allocator: parameter",
        ),
        ({"composed": "true", "composed_exclude": "splitter"}, "splitter is not a node"),
        ({"realtime_priority": "10"}, "realtime_priority:='10': needs clock_mode:=realtime"),
        ({"process_cpu": "-2", "clock_mode": "realtime"}, "process_cpu"),
    ):
        variables, nodes = parse_launch(launch, arguments)
        with pytest.raises(PreflightError, match=words):
            check_launch_arguments(variables, declared, nodes)


def test_the_preflight_refuses_a_live_view_port_in_use():
    import socket

    launch = default_launch_file()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        variables, nodes = parse_launch(launch, {"live_view": "true", "live_view_port": port})
        with pytest.raises(
            PreflightError, match=f"live_view_port:='{port}': 127.0.0.1:{port} is in use"
        ):
            check_launch_arguments(variables, declared_arguments(launch), nodes)
    variables, nodes = parse_launch(launch, {"live_view": "true", "live_view_port": port})
    check_launch_arguments(variables, declared_arguments(launch), nodes)  # free again
