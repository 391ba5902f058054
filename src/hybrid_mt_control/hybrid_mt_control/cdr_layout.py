"""A message published without being built: its serialized form (CDR) once, and the byte offsets
of the fields that change each period, found by serializing the message with each field changed
in turn. ``pack`` writes the period's values into a copy of the template and returns what
``Publisher.publish`` takes as a serialized message. Strings and sequences keep the template's
values (a node builds a new layout, or the message, when one of them changes)."""

from __future__ import annotations

import copy
import struct
from collections.abc import Sequence

from rclpy.serialization import serialize_message

#: Scalar field types and their struct codes; a value whose every byte differs from zero.
_CODES = {
    "double": ("d", struct.unpack("<d", bytes(range(0x11, 0x19)))[0]),
    "float": ("f", struct.unpack("<f", bytes(range(0x11, 0x15)))[0]),
    "int32": ("i", 0x11223344),
    "uint32": ("I", 0x11223344),
    "int64": ("q", 0x1122334455667788),
    "uint64": ("Q", 0x1122334455667788),
    "uint8": ("B", 0x11),
    "boolean": ("?", True),
}


def _leaves(msg, path: str) -> list[tuple[str, str, int | None]]:
    """(path, scalar type, array length or None) of every scalar or fixed array under ``path``
    of ``msg``, in field order."""
    value = msg
    for name in path.split(".") if path else ():
        value = getattr(value, name)
    if hasattr(value, "get_fields_and_field_types"):
        out = []
        for name in value.get_fields_and_field_types():
            out += _leaves(msg, f"{path}.{name}" if path else name)
        return out
    parent = msg
    *head, last = path.split(".")
    for name in head:
        parent = getattr(parent, name)
    kind = parent.get_fields_and_field_types()[last]
    base, _, size = kind.partition("[")
    if base not in _CODES or (size and not size.rstrip("]").isdigit()):
        raise ValueError(f"{path}: {kind} has no fixed layout (strings and sequences do not)")
    return [(path, base, int(size.rstrip("]")) if size else None)]


def _assign(msg, path: str, value) -> None:
    *head, last = path.split(".")
    for name in head:
        msg = getattr(msg, name)
    setattr(msg, last, value)


class CdrLayout:
    """The fields ``paths`` (dotted; a nested message stands for all its scalars, a fixed array
    for its elements) of the serialized ``template``, written in place by :meth:`pack`."""

    def __init__(self, template, paths: Sequence[str]) -> None:
        leaves = [leaf for p in paths for leaf in _leaves(template, p)]
        base_msg = copy.deepcopy(template)
        for path, kind, length in leaves:
            zero = {"boolean": False, "double": 0.0, "float": 0.0}.get(kind, 0)
            _assign(base_msg, path, zero if length is None else [zero] * length)
        # Each leaf's bytes: where the message serialized with that leaf changed differs.
        self.template = serialize_message(base_msg)
        self.count = len(self.template)
        order = "<" if self.template[1] & 1 else ">"
        runs: list[tuple[int, str]] = []
        for path, kind, length in leaves:
            code, marker = _CODES[kind]
            count = 1 if length is None else length
            probe = copy.deepcopy(base_msg)
            _assign(probe, path, marker if length is None else [marker] * length)
            raw = serialize_message(probe)
            if len(raw) != self.count:
                raise ValueError(f"{path}: changing it changes the message's length")
            changed = [k for k in range(self.count) if raw[k] != self.template[k]]
            size = struct.calcsize(order + code) * count
            if not changed or changed[-1] - changed[0] + 1 != size:
                raise ValueError(f"{path}: not found as {count} x {kind} in the serialized form")
            at = changed[0]
            if runs and runs[-1][0] + struct.calcsize(order + runs[-1][1]) == at:
                runs[-1] = (runs[-1][0], runs[-1][1] + code * count)
            elif runs and at < runs[-1][0]:
                raise ValueError(f"{path}: the paths must be given in the message's field order")
            else:
                runs.append((at, code * count))
        self._runs = [(at, struct.Struct(order + codes)) for at, codes in runs]
        self._slices = []
        start = 0
        for _at, packer in self._runs:
            n = len(packer.unpack(bytes(packer.size)))
            self._slices.append((start, start + n))
            start += n
        self.values = start

    def pack(self, values: Sequence) -> bytes:
        """The serialized message with ``values`` (one per scalar, in field order)."""
        if len(values) != self.values:
            raise ValueError(f"expected {self.values} values, got {len(values)}")
        buf = bytearray(self.template)
        for (at, packer), (a, b) in zip(self._runs, self._slices):
            packer.pack_into(buf, at, *values[a:b])
        return bytes(buf)
