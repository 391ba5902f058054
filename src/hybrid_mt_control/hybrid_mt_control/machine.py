"""The machine description, ROS-free: one ``MachineConfig`` read from ``config/machine.yaml``.

Every node takes its defaults and the upper bounds of its limit parameters from it, and the
offline simulator builds its machine from it, so the graph and the tuner run the same machine.
The file is a ROS 2 parameter file (the launch file passes it to the nodes as well); its
``hybrid_mt_machine`` section is read only here. docs/machine.md lists every field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hybrid_mt_control.allocation_split import ALLOCATION_INPUTS, SPLITS
from hybrid_mt_control.kinematics import PAIRINGS, PlatformGeometry
from hybrid_mt_control.parameter_choices import ALLOCATION_PROFILES

__all__ = ["MachineConfig", "MachineConfigError", "default_machine_file", "load_machine"]

#: Plant sets the simulator knows (hybrid_mt_sim.plants).
PLANT_SETS = ("paper",)


class MachineConfigError(ValueError):
    """A machine file that cannot be used; the message names the file, the field and why."""


def default_machine_file() -> Path:
    """The installed ``share/hybrid_mt_control/config/machine.yaml`` (the source tree's copy when
    the package is not installed)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            path = (
                Path(get_package_share_directory("hybrid_mt_control")) / "config" / "machine.yaml"
            )
            if path.is_file():
                return path
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[1] / "config" / "machine.yaml"


# (section, key, attribute, kind, lower bound, strictly above it): kind float, int, bool or str.
_FIELDS = (
    ("/**", "control_period_s", "control_period_s", float, 0.0, True),
    ("pci8134_sim", "card_cycle_s", "card_cycle_s", float, 0.0, True),
    ("pci8134_sim", "scale_resolution_mm", "scale_resolution_mm", float, 0.0, True),
    ("pci8134_sim", "max_command", "max_card_command", float, 0.0, True),
    ("pci8134_sim", "base_travel_mm", "base_travel_mm", float, 0.0, True),
    ("pci8134_sim", "soft_limit_margin_mm", "soft_limit_margin_mm", float, 0.0, False),
    ("pci8134_sim", "command_wait_s", "command_wait_s", float, 0.0, False),
    ("pci8134_sim", "command_timeout_s", "command_timeout_s", float, 0.0, False),
    ("ccpm_controller", "curvature_term", "curvature_term", bool, None, False),
    ("ccpm_controller", "max_following_error_mm", "max_following_error_mm", float, 0.0, True),
    ("ccpm_controller", "max_following_error_rad", "max_following_error_rad", float, 0.0, True),
    ("ccpm_controller", "feedback_timeout_periods", "feedback_timeout_periods", int, 0, True),
    ("ccpm_controller", "reference_timeout_periods", "reference_timeout_periods", int, 0, True),
    ("ik_splitter", "max_leg_command", "max_leg_command", float, 0.0, True),
    ("ik_splitter", "max_base_command", "max_base_command", float, 0.0, True),
    ("ik_splitter", "allocation_input", "allocation_input", str, None, False),
    ("ik_splitter", "split", "split", str, None, False),
    ("ik_splitter", "platform_xy_band_mm", "platform_xy_band_mm", float, 0.0, True),
    ("mu_allocator", "profile", "allocation_profile", str, None, False),
    ("hybrid_mt_machine", "base_radius_mm", "base_radius_mm", float, 0.0, True),
    ("hybrid_mt_machine", "platform_radius_mm", "platform_radius_mm", float, 0.0, True),
    ("hybrid_mt_machine", "joint_separation_deg", "joint_separation_deg", float, 0.0, True),
    ("hybrid_mt_machine", "stroke_min_mm", "stroke_min_mm", float, 0.0, True),
    ("hybrid_mt_machine", "stroke_max_mm", "stroke_max_mm", float, 0.0, True),
    ("hybrid_mt_machine", "max_condition_number", "max_condition_number", float, 1.0, True),
    ("hybrid_mt_machine", "pairing", "pairing", str, None, False),
    ("hybrid_mt_machine", "plants", "plants", str, None, False),
    ("hybrid_mt_part_program", "datum_x_mm", "program_datum_x_mm", float, None, False),
    ("hybrid_mt_part_program", "datum_y_mm", "program_datum_y_mm", float, None, False),
    ("hybrid_mt_part_program", "datum_z_mm", "program_datum_z_mm", float, None, False),
    ("hybrid_mt_part_program", "rapid_feed_mm_min", "rapid_feed_mm_min", float, 0.0, True),
    ("hybrid_mt_part_program", "leg_max_velocity_mm_s", "leg_max_velocity_mm_s", float, 0.0, True),
    (
        "hybrid_mt_part_program",
        "leg_max_acceleration_mm_s2",
        "leg_max_acceleration_mm_s2",
        float,
        0.0,
        True,
    ),
    ("hybrid_mt_part_program", "leg_max_jerk_mm_s3", "leg_max_jerk_mm_s3", float, 0.0, True),
    (
        "hybrid_mt_part_program",
        "base_max_velocity_mm_s",
        "base_max_velocity_mm_s",
        float,
        0.0,
        True,
    ),
    (
        "hybrid_mt_part_program",
        "base_max_acceleration_mm_s2",
        "base_max_acceleration_mm_s2",
        float,
        0.0,
        True,
    ),
    ("hybrid_mt_part_program", "base_max_jerk_mm_s3", "base_max_jerk_mm_s3", float, 0.0, True),
)


@dataclass(frozen=True)
class MachineConfig:
    """Periods (s), scales and limits (mm, rad, card units) of the machine; see machine.yaml."""

    control_period_s: float
    card_cycle_s: float
    scale_resolution_mm: float
    max_card_command: float
    base_travel_mm: float
    soft_limit_margin_mm: float
    command_wait_s: float
    command_timeout_s: float
    curvature_term: bool
    max_following_error_mm: float
    max_following_error_rad: float
    feedback_timeout_periods: int
    reference_timeout_periods: int
    max_leg_command: float
    max_base_command: float
    allocation_input: str
    split: str
    platform_xy_band_mm: float
    allocation_profile: str
    base_radius_mm: float
    platform_radius_mm: float
    joint_separation_deg: float
    stroke_min_mm: float
    stroke_max_mm: float
    max_condition_number: float
    pairing: str
    plants: str
    program_datum_x_mm: float
    program_datum_y_mm: float
    program_datum_z_mm: float
    rapid_feed_mm_min: float
    leg_max_velocity_mm_s: float
    leg_max_acceleration_mm_s2: float
    leg_max_jerk_mm_s3: float
    base_max_velocity_mm_s: float
    base_max_acceleration_mm_s2: float
    base_max_jerk_mm_s3: float
    source: str = field(default="", compare=False)

    @property
    def program_datum_mm(self) -> tuple[float, float, float]:
        """Where a part program's origin sits in the machine frame (x, y, z mm)."""
        return (self.program_datum_x_mm, self.program_datum_y_mm, self.program_datum_z_mm)

    @property
    def geometry(self) -> PlatformGeometry:
        return PlatformGeometry(
            base_radius_mm=self.base_radius_mm,
            platform_radius_mm=self.platform_radius_mm,
            joint_separation_deg=self.joint_separation_deg,
            stroke_min_mm=self.stroke_min_mm,
            stroke_max_mm=self.stroke_max_mm,
            max_condition_number=self.max_condition_number,
            pairing=self.pairing,
        )

    @classmethod
    def from_document(cls, document, source: str = "machine file") -> MachineConfig:
        """Build from a parsed machine.yaml; every field is required and checked."""
        if not isinstance(document, dict):
            raise MachineConfigError(
                f"{source}: expected a mapping of sections, got {type(document).__name__}"
            )
        values: dict = {}
        for section, key, attribute, kind, low, strict in _FIELDS:
            where = f"{source}: {section}.ros__parameters.{key}"
            params = (
                (document.get(section) or {}).get("ros__parameters")
                if isinstance(document.get(section), dict)
                else None
            )
            if not isinstance(params, dict) or key not in params:
                raise MachineConfigError(f"{where} is missing")
            values[attribute] = _checked(where, params[key], kind, low, strict)
        if values["pairing"] not in PAIRINGS:
            raise MachineConfigError(
                f"{source}: hybrid_mt_machine.ros__parameters.pairing must be one "
                f"of {sorted(PAIRINGS)}, got {values['pairing']!r}"
            )
        for section, key, attribute, choices in (
            ("ik_splitter", "allocation_input", "allocation_input", ALLOCATION_INPUTS),
            ("ik_splitter", "split", "split", SPLITS),
            ("mu_allocator", "profile", "allocation_profile", ALLOCATION_PROFILES),
        ):
            if values[attribute] not in choices:
                raise MachineConfigError(
                    f"{source}: {section}.ros__parameters.{key} must be one of "
                    f"{list(choices)}, got {values[attribute]!r}"
                )
        if values["plants"] not in PLANT_SETS:
            raise MachineConfigError(
                f"{source}: hybrid_mt_machine.ros__parameters.plants must be one "
                f"of {list(PLANT_SETS)}, got {values['plants']!r}"
            )
        if values["stroke_min_mm"] >= values["stroke_max_mm"]:
            raise MachineConfigError(
                f"{source}: hybrid_mt_machine stroke_min_mm "
                f"{values['stroke_min_mm']:g} must be below stroke_max_mm "
                f"{values['stroke_max_mm']:g}"
            )
        if values["command_wait_s"] >= values["control_period_s"]:
            raise MachineConfigError(
                f"{source}: pci8134_sim.ros__parameters.command_wait_s "
                f"{values['command_wait_s']:g} s must be shorter than the control "
                f"period {values['control_period_s']:g} s"
            )
        return cls(**values, source=source)

    @classmethod
    def load(cls, path: str | Path | None = None) -> MachineConfig:
        """Read ``path`` ('' or None: :func:`default_machine_file`)."""
        file = Path(path) if path else default_machine_file()
        try:
            document = yaml.safe_load(file.read_text())
        except OSError as error:
            raise MachineConfigError(
                f"machine file {file}: cannot be read ({error.strerror or error})"
            ) from None
        except yaml.YAMLError as error:
            raise MachineConfigError(f"machine file {file}: not YAML ({error})") from None
        return cls.from_document(document, str(file))


def _checked(where: str, value, kind, low, strict):
    if kind is bool:
        if not isinstance(value, bool):
            raise MachineConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str) or not value:
            raise MachineConfigError(f"{where} must be a non-empty string, got {value!r}")
        return value
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or (kind is int and not isinstance(value, int))
    ):
        raise MachineConfigError(
            f"{where} must be {'an integer' if kind is int else 'a number'}, got {value!r}"
        )
    if not math.isfinite(value):
        raise MachineConfigError(f"{where} must be finite, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        raise MachineConfigError(f"{where} = {value!r} must be {'>' if strict else '>='} {low}")
    return kind(value)


_LOADED: dict[str, MachineConfig] = {}


def load_machine(path: str | Path | None = None) -> MachineConfig:
    """:meth:`MachineConfig.load`, read once per path and process."""
    key = str(path or "")
    if key not in _LOADED:
        _LOADED[key] = MachineConfig.load(path)
    return _LOADED[key]
