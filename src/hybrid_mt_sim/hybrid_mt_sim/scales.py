"""Optical scales with 1 um resolution (Chin & Chen 2007, Sec. 4.1).

Quantisation rule (exact):

* ``count = rint(position_mm / resolution_mm)``: round to the nearest count, with exact ties
  (as decided on the floating-point quotient) going to the even count ("banker's rounding",
  ``numpy.rint``).  The rule is odd-symmetric: ``count(-x) == -count(x)``.
* the reading is ``count * resolution_mm``, computed as one float multiplication of the integral
  count by the resolution.  Hence ``rint(reading / resolution_mm) == count`` and
  ``reading == count * resolution_mm`` exactly (for ``|count| < 2**50``), and
  ``|reading - position| <= resolution_mm / 2`` up to one rounding of the float operations.

Note that a reading such as ``0.003`` mm is ``3 * 0.001`` in floating point, which is the same
double as the literal ``0.003`` only by luck; compare readings through their integer counts
(:func:`quantise_counts`) when exactness matters.

:class:`OpticalScales` turns plant displacements (which start at 0 at rest) into absolute scale
readings: ``reading = quantise(zero_offset + displacement)``, i.e. an absolute scale quantising
the absolute axis position (leg length for a leg, base position for X/Y).  If the zero offsets
are themselves whole multiples of the resolution (e.g. a home leg length of 283.000 mm) this is the
same as quantising the displacement and adding the offset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numba
import numpy as np

from .plants import AXIS_NAMES

__all__ = ["SCALE_RESOLUTION_MM", "quantise_counts", "quantise_mm", "OpticalScales"]

#: Resolution of the machine's optical scales: 1 um.
SCALE_RESOLUTION_MM: float = 0.001


def _check_resolution(resolution_mm: float) -> float:
    res = float(resolution_mm)
    if not (res > 0.0 and math.isfinite(res)):
        raise ValueError(
            f"resolution_mm must be a positive finite length in mm, got {resolution_mm!r}"
        )
    return res


def quantise_counts(position_mm, resolution_mm: float = SCALE_RESOLUTION_MM) -> np.ndarray:
    """Scale counts (int64) nearest to ``position_mm``; ties to even.  Non-finite input raises."""
    res = _check_resolution(resolution_mm)
    counts = np.rint(np.asarray(position_mm, dtype=float) / res)
    if not np.all(np.isfinite(counts)):
        raise ValueError("position_mm must be finite to be converted to scale counts")
    if np.any(np.abs(counts) >= 2.0**50):
        raise ValueError("position_mm out of range for exact scale counts")
    return counts.astype(np.int64)


def quantise_mm(position_mm, resolution_mm: float = SCALE_RESOLUTION_MM):
    """Position rounded to the nearest multiple of ``resolution_mm`` (mm), as ``count *
    resolution_mm``.

    Same shape as the input (a NumPy float for a scalar).  NaN/inf propagate unchanged.
    """
    res = _check_resolution(resolution_mm)
    return quantised_reading_mm(np.asarray(position_mm, dtype=float), res)


@numba.vectorize(["float64(float64, float64)"], cache=True)
def quantised_reading_mm(position_mm, resolution_mm):
    """``rint(position / resolution) * resolution``: the reading of one scale (mm). A numpy ufunc
    that compiled code (the closed-loop simulator) calls on scalars: one implementation."""
    return np.rint(position_mm / resolution_mm) * resolution_mm


@dataclass(frozen=True)
class OpticalScales:
    """One absolute scale per axis: zero offsets (mm) plus quantisation to ``resolution_mm``.

    ``zero_offsets_mm[a]`` is the axis position when the plant displacement is zero: the leg
    length at home for ``leg_1..leg_6``, the base zero (usually 0) for ``base_x``/``base_y``.
    """

    zero_offsets_mm: np.ndarray
    resolution_mm: float = SCALE_RESOLUTION_MM
    axis_names: tuple[str, ...] = field(default=AXIS_NAMES)

    def __post_init__(self) -> None:
        offsets = np.array(self.zero_offsets_mm, dtype=float)
        if offsets.shape != (len(self.axis_names),):
            raise ValueError(
                f"zero_offsets_mm must have shape ({len(self.axis_names)},) for axes "
                f"{self.axis_names}, "
                f"got {offsets.shape}"
            )
        if not np.all(np.isfinite(offsets)):
            raise ValueError("zero_offsets_mm must be finite")
        offsets.setflags(write=False)
        object.__setattr__(self, "zero_offsets_mm", offsets)
        object.__setattr__(self, "resolution_mm", _check_resolution(self.resolution_mm))
        object.__setattr__(self, "axis_names", tuple(self.axis_names))

    @classmethod
    def for_machine(
        cls,
        leg_home_lengths_mm: Sequence[float],
        base_home_mm: Sequence[float] = (0.0, 0.0),
        resolution_mm: float = SCALE_RESOLUTION_MM,
    ) -> "OpticalScales":
        """Scales for the 8 axes of :data:`plants.AXIS_NAMES` from 6 home leg lengths and the base
        zero."""
        legs = np.asarray(leg_home_lengths_mm, dtype=float)
        base = np.asarray(base_home_mm, dtype=float)
        if legs.shape != (6,) or base.shape != (2,):
            raise ValueError(
                f"need 6 leg home lengths and 2 base zeros, got shapes {legs.shape} and "
                f"{base.shape}"
            )
        return cls(np.concatenate([legs, base]), resolution_mm, AXIS_NAMES)

    def _absolute(self, displacement_mm) -> np.ndarray:
        disp = np.asarray(displacement_mm, dtype=float)
        if disp.shape[-1:] != self.zero_offsets_mm.shape:
            raise ValueError(
                f"displacement_mm must end with the axis dimension {len(self.axis_names)}, got "
                f"{disp.shape}"
            )
        return disp + self.zero_offsets_mm

    def read_counts(self, displacement_mm) -> np.ndarray:
        """Absolute scale counts (int64), shape of ``displacement_mm`` (``[..., axis]``)."""
        return quantise_counts(self._absolute(displacement_mm), self.resolution_mm)

    def read_mm(self, displacement_mm) -> np.ndarray:
        """Absolute readings in mm, ``count * resolution_mm``, shape of ``displacement_mm``."""
        return quantise_mm(self._absolute(displacement_mm), self.resolution_mm)
