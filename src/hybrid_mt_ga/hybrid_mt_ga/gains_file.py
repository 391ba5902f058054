"""The gains file: a ROS parameter YAML for the ccpm_controller node, read and written here only.

    ccpm_controller:
      ros__parameters:
        control_level: CCPM       # optional: without it the launch argument decides
        kc: [6 numbers]           # ordered x, y, z, alpha, beta, gamma
        ke: [6 numbers]
        kv: [6 numbers]
        kp: [6 numbers]           # optional: without it zeros, the paper's law

tune_offline and the tune_gains action write it, the launch file passes it to the controller
(``gains_file:=``), and compare_allocation, the recorder and the report read it. Other
parameters of the node may sit beside these and are ignored here. ROS-free (PyYAML only).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from hybrid_mt_control.gains import GAIN_AXES, LEVEL_NAMES, LEVELS, Gains

__all__ = [
    "CONTROLLER_NODE",
    "GainsFile",
    "GainsFileError",
    "gain_lists",
    "gains_from_parameters",
    "read_gains_file",
    "write_gains_file",
]

CONTROLLER_NODE = "ccpm_controller"
#: Families every gains file holds; kp (our departure from the paper) is written always, read
#: when present, zeros when absent (a file without it is the paper's law).
GAIN_FAMILIES = ("kc", "ke", "kv")
OPTIONAL_FAMILIES = ("kp",)


class GainsFileError(ValueError):
    """A gains file that cannot be used; the message names the file and the field."""


class GainsFile(NamedTuple):
    """What a gains file holds: the gains as written (not masked to the level) and the level
    name, or None when the file leaves the level to the launch argument."""

    gains: Gains
    level: str | None

    def applied(self, default_level: str = "CCPM") -> Gains:
        """The gains the controller runs with: those of the level (the file's, else
        ``default_level``, the controller's default), the others zero (Table 1)."""
        return self.gains.at_level(LEVELS[self.level or default_level])

    def parameters(self) -> dict:
        """control_level (if set) and kc/ke/kv/kp as lists of floats, in the file's order."""
        out = {"control_level": self.level} if self.level is not None else {}
        return {**out, **gain_lists(self.gains)}


def gain_lists(gains: Gains) -> dict:
    """{"kc": [6 floats], "ke": [...], "kv": [...], "kp": [...]}: the gains as the file and a bag
    hold them."""
    return {
        family: [float(v) for v in getattr(gains, family)]
        for family in GAIN_FAMILIES + OPTIONAL_FAMILIES
    }


def read_gains_file(path: str | Path) -> GainsFile:
    """The gains and level of the gains file ``path``; :class:`GainsFileError` names the file
    and the missing or bad field."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise GainsFileError(f"gains file {path}: cannot be read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise GainsFileError(f"gains file {path}: not valid YAML: {exc}") from None
    where = f"{CONTROLLER_NODE}.ros__parameters"
    try:
        params = document[CONTROLLER_NODE]["ros__parameters"]
    except (KeyError, TypeError):
        raise GainsFileError(f"gains file {path}: no {where} section") from None
    return gains_from_parameters(params, f"gains file {path}: {where}")


def gains_from_parameters(params, where: str) -> GainsFile:
    """The gains and level of a ccpm_controller parameter mapping: a gains file's
    ``ros__parameters``, or the copy of it a recorded bag carries (custom_data ``hmt.gains``).
    ``where`` names the mapping in the :class:`GainsFileError` of a missing or bad field."""
    if not isinstance(params, dict):
        raise GainsFileError(f"{where} is not a mapping")
    arrays = {}
    for family in GAIN_FAMILIES + OPTIONAL_FAMILIES:
        if family not in params:
            if family in OPTIONAL_FAMILIES:
                continue  # zeros: the paper's law
            raise GainsFileError(f"{where}.{family} is missing")
        value = params[family]
        try:
            # bool is an int to numpy: a YAML "yes" in a gain list is a typo, not 1.0.
            if not isinstance(value, list) or any(isinstance(v, bool) for v in value):
                raise TypeError
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise GainsFileError(
                f"{where}.{family} must be a list of {len(GAIN_AXES)} numbers, got {value!r}"
            ) from None
        if arr.shape != (len(GAIN_AXES),):
            raise GainsFileError(
                f"{where}.{family} must have {len(GAIN_AXES)} values "
                f"({', '.join(GAIN_AXES)}), got {arr.size}"
            )
        bad = [GAIN_AXES[i] for i in np.flatnonzero(~np.isfinite(arr))]
        if bad:
            raise GainsFileError(f"{where}.{family} is not finite for {', '.join(bad)}")
        arrays[family] = arr
    level = params.get("control_level")
    if level is not None and level not in LEVELS:
        raise GainsFileError(
            f"{where}.control_level must be one of {', '.join(LEVELS)}, got {level!r}"
        )
    return GainsFile(Gains(**arrays), level)


def write_gains_file(path: str | Path, gains: Gains, level: int | str, comment: str = "") -> Path:
    """Write ``gains`` with ``control_level`` ``level`` (a Table 1 level or its name) to
    ``path``, each line of ``comment`` as a ``#`` line on top; returns the path."""
    name = level if isinstance(level, str) else LEVEL_NAMES.get(int(level))
    if name not in LEVELS:
        raise ValueError(f"unknown control level {level!r}; expected one of {', '.join(LEVELS)}")
    params = {"control_level": name, **gain_lists(gains)}
    document = {CONTROLLER_NODE: {"ros__parameters": params}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(header + yaml.safe_dump(document, sort_keys=False))
    return path
