"""The machine description: one file, every field checked, the paper's machine by default."""

import copy

import pytest
import yaml

from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_control.machine import MachineConfig, MachineConfigError, default_machine_file


def _document():
    return yaml.safe_load(default_machine_file().read_text())


def test_the_shipped_machine_is_the_papers():
    machine = MachineConfig.load()
    assert machine.geometry == PlatformGeometry()  # Sec. 4.1: radii, joint separation, stroke
    assert (machine.control_period_s, machine.card_cycle_s, machine.scale_resolution_mm) == (
        0.02,
        0.05,
        0.001,
    )
    assert (machine.max_leg_command, machine.max_base_command, machine.max_card_command) == (
        300.0,
        600.0,
        1000.0,
    )
    assert machine.plants == "paper"


def test_the_shipped_machine_runs_the_recommended_allocation_ga():
    # Not the paper's Table 8 GA: the options measured to do less harm (docs/allocation.md).
    assert MachineConfig.load().allocation_profile == "recommended"


@pytest.mark.parametrize(
    "section, key, value, words",
    [
        (
            "ik_splitter",
            "max_leg_command",
            None,
            "ik_splitter.ros__parameters.max_leg_command is missing",
        ),
        ("ik_splitter", "max_leg_command", "fast", "must be a number, got 'fast'"),
        ("ik_splitter", "max_leg_command", -3.0, "max_leg_command = -3.0 must be > 0.0"),
        ("pci8134_sim", "max_command", float("nan"), "max_command must be finite"),
        ("ccpm_controller", "feedback_timeout_periods", 2.5, "must be an integer"),
        ("ccpm_controller", "curvature_term", "yes", "must be true or false"),
        ("hybrid_mt_machine", "pairing", "odd", "pairing must be one of"),
        ("hybrid_mt_machine", "plants", "mine", "plants must be one of"),
        ("ik_splitter", "split", "normalised", "ik_splitter.ros__parameters.split must be one of"),
        ("ik_splitter", "allocation_input", "plan", "allocation_input must be one of"),
        ("mu_allocator", "profile", "best", "mu_allocator.ros__parameters.profile must be one of"),
        ("mu_allocator", "profile", None, "mu_allocator.ros__parameters.profile is missing"),
        (
            "hybrid_mt_machine",
            "stroke_min_mm",
            400.0,
            "stroke_min_mm 400 must be below stroke_max_mm 308",
        ),
        ("pci8134_sim", "command_wait_s", 0.05, "must be shorter than the control period"),
    ],
)
def test_a_bad_field_is_refused_naming_the_file_the_field_and_the_limit(
    section, key, value, words
):
    document = copy.deepcopy(_document())
    if value is None:
        del document[section]["ros__parameters"][key]
    else:
        document[section]["ros__parameters"][key] = value
    with pytest.raises(MachineConfigError) as caught:
        MachineConfig.from_document(document, "mine.yaml")
    message = str(caught.value)
    assert message.startswith("mine.yaml: ") and words in message, message


def test_a_missing_or_broken_file_is_refused_in_one_line(tmp_path):
    with pytest.raises(MachineConfigError, match="cannot be read"):
        MachineConfig.load(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("a: [1, 2\n")
    with pytest.raises(MachineConfigError, match="not YAML"):
        MachineConfig.load(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(MachineConfigError, match="expected a mapping"):
        MachineConfig.load(tmp_path / "list.yaml")


def test_another_machine_file_gives_another_machine(tmp_path):
    document = _document()
    document["hybrid_mt_machine"]["ros__parameters"]["stroke_max_mm"] = 320.0
    document["ik_splitter"]["ros__parameters"]["max_leg_command"] = 200.0
    path = tmp_path / "machine.yaml"
    path.write_text(yaml.safe_dump(document))
    machine = MachineConfig.load(path)
    assert machine.geometry.stroke_max_mm == 320.0 and machine.max_leg_command == 200.0
    assert machine.source == str(path)
