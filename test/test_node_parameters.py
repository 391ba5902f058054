"""The nodes' parameter tables, their checks and their help (ROS-free; #17)."""

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_bringup.node_cli import RECORDER, recorder_refusal
from hybrid_mt_control.node_cli import CCPM_CONTROLLER, IK_SPLITTER, TRAJECTORY_GENERATOR
from hybrid_mt_control.node_parameters import (
    MACHINE,
    Param,
    help_text,
    machine_document_value,
    node_parameters_refusal,
    parameter_refusal,
    read_machine_document,
    wants_help,
)
from hybrid_mt_control.parameter_choices import (
    ALLOCATION_INPUTS,
    ALLOCATION_PROFILES,
    ALLOCATION_STRATEGIES,
    CONTROL_LEVELS,
    SPLITS,
)
from hybrid_mt_ga.node_cli import GAIN_TUNER, MU_ALLOCATOR
from hybrid_mt_sim.node_cli import PCI8134_SIM, PCI8134_SIM_IDEAL

SPECS = (
    TRAJECTORY_GENERATOR,
    CCPM_CONTROLLER,
    IK_SPLITTER,
    MU_ALLOCATOR,
    GAIN_TUNER,
    PCI8134_SIM,
    PCI8134_SIM_IDEAL,
    RECORDER,
)
SRC = Path(__file__).resolve().parents[1] / "src"
NODE_MODULES = (
    "hybrid_mt_control/hybrid_mt_control/trajectory_generator_node.py",
    "hybrid_mt_control/hybrid_mt_control/ccpm_controller_node.py",
    "hybrid_mt_control/hybrid_mt_control/ik_splitter_node.py",
    "hybrid_mt_ga/hybrid_mt_ga/mu_allocator_node.py",
    "hybrid_mt_ga/hybrid_mt_ga/gain_tuner_node.py",
    "hybrid_mt_sim/hybrid_mt_sim/pci8134_sim_node.py",
    "hybrid_mt_bringup/hybrid_mt_bringup/recorder_node.py",
)
DOCUMENT = read_machine_document(SRC / "hybrid_mt_control" / "config" / "machine.yaml")


def test_the_repeated_choices_are_the_codes_own():
    from hybrid_mt_control import allocation_split, control_law
    from hybrid_mt_ga import allocation

    assert CONTROL_LEVELS == tuple(control_law.LEVELS)
    assert SPLITS == allocation_split.SPLITS
    assert ALLOCATION_INPUTS == allocation_split.ALLOCATION_INPUTS
    assert ALLOCATION_STRATEGIES == allocation.STRATEGIES
    assert ALLOCATION_PROFILES == allocation.PROFILES


@pytest.mark.parametrize("module", NODE_MODULES)
def test_a_node_declares_its_parameters_from_its_table_only(module):
    text = (SRC / module).read_text()
    assert re.search(r"declare_parameters\(\s*self", text)
    # A declaration outside the table would be missing from --help and from the preflight.
    assert not re.search(r"\.declare_parameter\(|\bp\(|declare_limit\(|declare_machine\(", text)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.executable)
def test_every_machine_key_of_a_table_is_in_the_machine_file(spec):
    for p in spec.params:
        if p.machine:
            assert machine_document_value(DOCUMENT, p.machine) is not None, (spec, p.name)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.executable)
def test_the_defaults_pass_their_own_checks(spec):
    for p in spec.params:
        if p.default_note:
            continue
        value = machine_document_value(DOCUMENT, p.machine) if p.machine else p.default
        assert parameter_refusal(p, value, value if p.machine else None) == "", p.name


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.executable)
def test_the_help_documents_every_parameter(spec):
    text = help_text(spec, DOCUMENT)
    assert text.startswith(f"usage: {spec.executable} ")
    for p in spec.params:
        assert re.search(rf"^  {re.escape(p.name)} \({re.escape(p.kind)}, default ", text, re.M)
        for choice in p.choices:
            assert repr(choice) in text


def test_the_help_shows_the_machine_files_value_and_the_limits_range():
    text = help_text(IK_SPLITTER, DOCUMENT)
    assert (
        "max_leg_command (double, default 300.0 (machine.yaml ik_splitter.max_leg_command))"
        in (text)
    )
    assert "range [0, 300]" in text
    assert "one of 'command', 'reference'" in text


def test_the_allocators_profile_defaults_to_the_machine_files_recommended():
    assert MU_ALLOCATOR.param("profile").machine == "mu_allocator.profile"
    assert machine_document_value(DOCUMENT, "mu_allocator.profile") == "recommended"
    assert "profile (string, default 'recommended' (machine.yaml mu_allocator.profile))" in (
        help_text(MU_ALLOCATOR, DOCUMENT)
    )


def test_help_is_asked_before_the_ros_arguments_only():
    assert wants_help(["exe", "--help"])
    assert wants_help(["exe", "-h", "--ros-args", "-p", "a:=1"])
    assert not wants_help(["exe"])
    assert not wants_help(["exe", "--ros-args", "-p", "x:=-h"])
    assert not wants_help(["exe", "--ros-args", "--help"])


SEED = MU_ALLOCATOR.param("seed")


@pytest.mark.parametrize(
    "param, value, words",
    [
        (SEED, "abc", ["seed = 'abc'", "an integer"]),
        (SEED, 1.0, ["seed = 1.0", "an integer"]),
        (SEED, True, ["seed = true", "an integer"]),
        (SEED, -1, ["seed = -1", "[0, 2.14748e+09]"]),
        (MU_ALLOCATOR.param("change_weight"), 5, ["change_weight = 5", "a double (write 5.0)"]),
        (MU_ALLOCATOR.param("change_weight"), float("nan"), ["finite"]),
        (MU_ALLOCATOR.param("fixed_mu"), [1.0], ["fixed_mu = [1.0]", "2 values, got 1"]),
        (MU_ALLOCATOR.param("fixed_mu"), [1.0, 1.5], ["[0, 1]"]),
        (MU_ALLOCATOR.param("fixed_mu"), [1, 1], ["a double array"]),
        (MU_ALLOCATOR.param("profile"), "best", ["'best'", "'recommended', 'paper', 'custom'"]),
        (IK_SPLITTER.param("allocation_strategy"), "best", ["'best'", "one of '', 'ga'"]),
        (CCPM_CONTROLLER.param("control_level"), "XYZ", ["'XYZ'", "'US', 'CCS', 'CCPM'"]),
        (RECORDER.param("topics"), ["/a", 3], ["a string array"]),
        (TRAJECTORY_GENERATOR.param("trajectory"), 4, ["trajectory = 4", "a string"]),
    ],
)
def test_a_bad_value_is_refused_with_the_name_the_value_and_the_rule(param, value, words):
    why = parameter_refusal(param, value)
    assert why.startswith(f"parameter {param.name} = ")
    for word in words:
        assert word in why, why


def test_a_limit_may_be_tightened_never_loosened():
    row = IK_SPLITTER.param("max_leg_command")
    assert parameter_refusal(row, 150.0, 300.0) == ""
    assert parameter_refusal(row, 300.0, 300.0) == ""
    assert "[0, 300]" in parameter_refusal(row, 300.5, 300.0)
    # A machine limit of 0 brings a positive low bound down to it.
    timeout = PCI8134_SIM.param("command_timeout_s")
    assert parameter_refusal(timeout, 0.0, 0.0) == ""
    assert parameter_refusal(timeout, 0.0, 0.2) != ""
    margin = PCI8134_SIM.param("soft_limit_margin_mm")
    assert margin.low == MACHINE
    assert parameter_refusal(margin, 0.4, 0.5) != ""
    assert parameter_refusal(margin, 1.0, 0.5) == ""


def test_a_launch_preflight_checks_a_nodes_settings_with_the_same_rows():
    assert node_parameters_refusal(MU_ALLOCATOR, {"seed": 1, "other": "x"}, DOCUMENT) == ""
    assert "seed = 'abc'" in node_parameters_refusal(MU_ALLOCATOR, {"seed": "abc"}, DOCUMENT)
    why = node_parameters_refusal(IK_SPLITTER, {"max_leg_command": 400.0}, DOCUMENT)
    assert "[0, 300]" in why


@settings(deadline=None, database=None)
@given(st.one_of(st.none(), st.integers(), st.floats(), st.text(), st.lists(st.floats())))
def test_a_check_never_raises(value):
    for spec in SPECS:
        for p in spec.params:
            assert isinstance(parameter_refusal(p, value, 1.0), str)


def test_a_row_of_an_unknown_kind_is_refused_when_written():
    with pytest.raises(ValueError, match="kind"):
        Param("x", "float", "?")


def test_the_recorder_refuses_an_existing_bag_and_a_relative_topic(tmp_path):
    assert recorder_refusal("") == ""
    assert recorder_refusal(str(tmp_path / "new_bag"), ["/hmt/reference"]) == ""
    why = recorder_refusal(str(tmp_path))
    assert why.startswith(f"parameter output = '{tmp_path}'") and "exists already" in why
    (tmp_path / "file").write_text("")
    assert "is not a directory" in recorder_refusal(str(tmp_path / "file" / "bag"))
    assert "topics" in recorder_refusal("", ["hmt/reference"])
