"""Each node's ROS parameters as one table, ROS-free: what the node declares, what ``--help``
prints and what a launch preflight checks, from the same rows.

A node's table (:class:`NodeSpec`) lives in its package's light ``node_cli`` module, which is
also the console-script entry point: ``<exe> --help`` (or ``-h``, before any ``--ros-args``)
prints the table and exits without importing the node's module (numba kernels, scipy: 1-2 s)
or touching ROS; otherwise the node's module is imported and run. The node's ``__init__``
declares its parameters with :func:`declare_parameters`, so the help cannot drift from the
declarations.

Checks are policies, ROS-free: :func:`parameter_refusal` (one value against its row) and
:func:`node_parameters_refusal` (a node's settings, as a launch file gives them) return '' or
one sentence naming the parameter, the value and the rule.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

#: Parameter kinds (ROS parameter types) and how the help names them.
KINDS = {
    "bool": "bool",
    "int": "integer",
    "double": "double",
    "string": "string",
    "double[]": "double array",
    "string[]": "string array",
}
#: ``low``/``high`` may name the machine file's value of the row instead of a number.
MACHINE = "machine"


@dataclass(frozen=True)
class Param:
    """One ROS parameter of a node.

    ``default`` is the value when ``machine`` (a ``section.key`` of config/machine.yaml) is
    empty, else the machine file's value is. ``low`` / ``high``: inclusive range of a number
    (or of each item of a double array); :data:`MACHINE` there means the machine file's value
    (a limit that may be tightened, never loosened). ``length``: the exact size of an array.
    ``default_note`` replaces the default in the help when the node computes it at start-up.
    """

    name: str
    kind: str
    description: str
    default: object = None
    machine: str = ""
    low: float | str | None = None
    high: float | str | None = None
    choices: tuple = ()
    length: int | None = None
    read_only: bool = True
    default_note: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name}: kind {self.kind!r} not one of {list(KINDS)}")


@dataclass(frozen=True)
class NodeSpec:
    """A node executable: what it does, its interfaces (brief) and its parameter table."""

    executable: str
    package: str
    summary: str
    params: tuple[Param, ...]
    topics: tuple[str, ...] = ()
    notes: str = ""
    module: str = field(default="", compare=False)  # "package.module:main" run when not help

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)


# -- values -------------------------------------------------------------------------------------


def _kind_refusal(param: Param, value) -> str:
    kind, name = param.kind, param.name
    shown = _show(value)
    if kind == "bool":
        ok = isinstance(value, bool)
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "double":
        # ROS keeps integer and double apart; 1 for a double is refused by rclpy too.
        ok = isinstance(value, float)
    elif kind == "string":
        ok = isinstance(value, str)
    else:
        item = float if kind == "double[]" else str
        ok = isinstance(value, (list, tuple)) and all(
            isinstance(v, item) and not isinstance(v, bool) for v in value
        )
    if ok:
        return ""
    hint = ""
    if kind == "double" and isinstance(value, int) and not isinstance(value, bool):
        hint = f" (write {value}.0)"
    return f"parameter {name} = {shown}: must be {_article(KINDS[kind])}{hint}"


def _article(kind_name: str) -> str:
    return ("an " if kind_name[0] in "aeiou" else "a ") + kind_name


def _show(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"  # as a launch argument or YAML writes it
    text = repr(list(value) if isinstance(value, tuple) else value)
    return text if len(text) <= 80 else text[:77] + "..."


def resolved_range(param: Param, machine_value=None) -> tuple[float | None, float | None]:
    """(low, high) of ``param`` with :data:`MACHINE` replaced by ``machine_value``; a low above
    a machine high comes down to it (a machine file may set a limit of 0)."""

    def bound(value) -> float | None:
        value = machine_value if value == MACHINE else value
        return None if value is None else float(value)

    low, high = bound(param.low), bound(param.high)
    if low is not None and high is not None and param.high == MACHINE and low > high:
        low = high
    return low, high


def parameter_refusal(param: Param, value, machine_value=None) -> str:
    """'' if ``value`` is acceptable for ``param``, else one sentence naming the parameter, the
    value and the rule (type, array length, finiteness, range, choices). ``machine_value``: the
    machine file's value of ``param.machine`` (for a :data:`MACHINE` bound). Never raises."""
    try:
        why = _kind_refusal(param, value)
        if why:
            return why
        shown = _show(value)
        items = list(value) if param.kind.endswith("[]") else [value]
        if param.length is not None and len(items) != param.length:
            return (
                f"parameter {param.name} = {shown}: must have {param.length} values, "
                f"got {len(items)}"
            )
        if param.kind in ("double", "double[]", "int"):
            low, high = resolved_range(param, machine_value)
            for v in items:
                if not math.isfinite(v):
                    return f"parameter {param.name} = {shown}: must be finite"
                if (low is not None and v < low) or (high is not None and v > high):
                    return f"parameter {param.name} = {shown}: must be in {_range_text(low, high)}"
        if param.choices and value not in param.choices:
            choices = ", ".join(repr(c) for c in param.choices)
            return f"parameter {param.name} = {shown}: must be one of {choices}"
        return ""
    except Exception as error:  # noqa: BLE001 - a check never raises, whatever it is fed
        return f"parameter {param.name} = {value!r}: cannot be checked ({error})"


def _range_text(low, high) -> str:
    if low is None:
        return f"(-inf, {high:g}]"
    if high is None:
        return f"[{low:g}, inf)"
    return f"[{low:g}, {high:g}]"


def node_parameters_refusal(spec: NodeSpec, values: dict, machine_document=None) -> str:
    """'' if every parameter of ``spec`` named in ``values`` (name -> value, as a launch file
    or a parameter file sets them; others are ignored) is acceptable, else the first refusal.
    ``machine_document``: the parsed machine.yaml whose values are the :data:`MACHINE` bounds
    (None: the installed one)."""
    document = machine_document if machine_document is not None else read_machine_document()
    for param in spec.params:
        if param.name in values:
            why = parameter_refusal(
                param, values[param.name], machine_document_value(document, param.machine)
            )
            if why:
                return why
    return ""


# -- the machine file, read light (for the help and the preflight) -----------------------------


def installed_machine_file() -> Path:
    """share/hybrid_mt_control/config/machine.yaml of the first prefix on AMENT_PREFIX_PATH
    that has it, else the source tree's (what machine.default_machine_file finds, without
    importing the ament index)."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = Path(prefix) / "share" / "hybrid_mt_control" / "config" / "machine.yaml"
        if prefix and path.is_file():
            return path
    return Path(__file__).resolve().parents[1] / "config" / "machine.yaml"


def read_machine_document(path: str | Path | None = None) -> dict:
    """The parsed machine file ({} if it cannot be read: the help then says so per row)."""
    import yaml

    try:
        document = yaml.safe_load(Path(path or installed_machine_file()).read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return document if isinstance(document, dict) else {}


def machine_document_value(document: dict, key: str):
    """The value of ``section.key`` in a parsed machine file, or None."""
    if not key:
        return None
    section, _, name = key.rpartition(".")
    params = (document.get(section) or {}).get("ros__parameters") or {}
    return params.get(name) if isinstance(params, dict) else None


# -- help ---------------------------------------------------------------------------------------


def help_text(spec: NodeSpec, machine_document: dict | None = None) -> str:
    """The ``--help`` of a node: usage, what it does, its interfaces, every parameter with its
    type, default, description and range or choices."""
    document = machine_document if machine_document is not None else read_machine_document()
    lines = [
        f"usage: {spec.executable} [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]",
        "",
        *_wrap(spec.summary.strip(), ""),
    ]
    if spec.topics:
        lines += ["", "interfaces:"] + [f"  {t}" for t in spec.topics]
    lines += ["", "parameters (type, default; read-only unless marked 'settable at run time'):"]
    for p in spec.params:
        machine_value = machine_document_value(document, p.machine)
        if p.default_note:
            default = p.default_note
        elif p.machine:
            shown = "?" if machine_value is None else _show(machine_value)
            default = f"{shown} (machine.yaml {p.machine})"
        else:
            default = _show(p.default)
        lines.append(f"  {p.name} ({p.kind}, default {default})")
        rules = []
        if p.length is not None:
            rules.append(f"{p.length} values")
        if p.low is not None or p.high is not None:
            low, high = resolved_range(p, machine_value)
            if (p.low == MACHINE and low is None) or (p.high == MACHINE and high is None):
                rules.append("range bounded by the machine file's value")
            else:
                rules.append(f"range {_range_text(low, high)}")
        if p.choices:
            rules.append("one of " + ", ".join(repr(c) for c in p.choices))
        if not p.read_only:
            rules.append("settable at run time")
        text = p.description + (f" [{'; '.join(rules)}]" if rules else "")
        lines += _wrap(text, "      ")
    if spec.notes:
        lines += [""] + _wrap(spec.notes.strip(), "")
    lines += [
        "",
        "A bad value stops the node before it publishes anything: one line on stderr, exit 2.",
    ]
    return "\n".join(lines) + "\n"


def _wrap(text: str, indent: str, width: int = 96) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=indent) or [indent]


def wants_help(argv) -> bool:
    """-h or --help among the program's own arguments (before any --ros-args)."""
    for arg in list(argv)[1:]:
        if arg == "--ros-args":
            return False
        if arg in ("-h", "--help"):
            return True
    return False


def launch(spec: NodeSpec, argv=None) -> None:
    """Console-script body: the help (exit 0) without importing the node, else the node's main
    (``spec.module``, "package.module:function") with ROS's arguments."""
    argv = sys.argv if argv is None else argv
    if wants_help(argv):
        sys.stdout.write(help_text(spec))
        sys.stdout.flush()
        raise SystemExit(0)
    import importlib

    module_name, _, function = spec.module.partition(":")
    main = getattr(importlib.import_module(module_name), function or "main")
    status = main()
    raise SystemExit(status or 0)


# -- declaring (the ROS side; rclpy is imported only here) ---------------------------------------


def declare_parameters(node, spec: NodeSpec, machine=None, defaults: dict | None = None) -> dict:
    """Declare every parameter of ``spec`` on ``node`` and return name -> value.

    ``machine``: the :class:`~hybrid_mt_control.machine.MachineConfig` giving the defaults and
    limits of rows with a machine key (None: the one the ``machine_file`` row names, declared
    first; the node gets the same object from ``machine.load_machine``). ``defaults``:
    values the node computes at start-up (rows with a ``default_note``). A wrong type, a value
    out of range or not a choice raises ValueError with one sentence naming the parameter.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterAlreadyDeclaredException,
    )

    defaults = defaults or {}
    values = {}
    rows = list(spec.params)
    if machine is None and any(p.machine for p in rows):
        # machine_file first: the machine it names gives the other rows' defaults and limits.
        from hybrid_mt_control.machine import load_machine

        machine = load_machine(declared_machine_file(node, spec))
    machine_values = machine_config_values(machine) if machine is not None else {}
    for p in rows:
        machine_value = machine_values.get(p.machine) if p.machine else None
        if p.name in defaults:
            default = defaults[p.name]
        elif p.machine:
            default = machine_value
        else:
            default = p.default
        if p.kind == "double" and isinstance(default, int) and not isinstance(default, bool):
            default = float(default)
        descriptor = ParameterDescriptor(description=p.description, read_only=p.read_only)
        low, high = resolved_range(p, machine_value)
        if p.kind in ("int", "double") and (low is not None or high is not None):
            if p.kind == "int":
                descriptor.integer_range = [
                    IntegerRange(
                        from_value=int(low if low is not None else -(2**63)),
                        to_value=int(high if high is not None else 2**63 - 1),
                        step=1,
                    )
                ]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(low if low is not None else -math.inf),
                        to_value=float(high if high is not None else math.inf),
                        step=0.0,
                    )
                ]
        try:
            if node.has_parameter(p.name):  # declared from overrides (the recorder's way)
                value = node.get_parameter(p.name).value
                if value is None:
                    value = default
            else:
                value = node.declare_parameter(p.name, default, descriptor).value
        except InvalidParameterTypeException as error:
            given = _override(node, p.name)
            raise ValueError(
                _kind_refusal(p, given) or f"parameter {p.name}: {error.args[0]}"
            ) from None
        except InvalidParameterValueException:
            given = _override(node, p.name)
            raise ValueError(
                parameter_refusal(p, given, machine_value) or f"parameter {p.name} = {given!r}"
            ) from None
        except ParameterAlreadyDeclaredException:
            value = node.get_parameter(p.name).value
        why = parameter_refusal(p, value, machine_value)
        if why:
            raise ValueError(why)
        values[p.name] = value
    return values


def declared_machine_file(node, spec: NodeSpec) -> str:
    """Declare the ``machine_file`` row of ``spec`` (alone, checked) and return its value: the
    node loads that machine before the rows whose defaults and limits come from it."""
    rows = tuple(p for p in spec.params if p.name == "machine_file")
    if not rows:
        return ""
    only = NodeSpec(spec.executable, spec.package, spec.summary, rows)
    return declare_parameters(node, only)["machine_file"]


def _override(node, name: str):
    """The value given for ``name`` (launch argument or parameter file), as ROS parsed it."""
    override = getattr(node, "_parameter_overrides", {}).get(name)
    return None if override is None else override.value


def machine_config_values(machine) -> dict:
    """``section.key`` -> value of a MachineConfig (the keys the tables use)."""
    from hybrid_mt_control.machine import _FIELDS

    return {f"{section}.{key}": getattr(machine, attr) for section, key, attr, *_ in _FIELDS}
