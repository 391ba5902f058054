"""Identified axis plants of the hybrid machine tool (Chin & Chen 2007, Sec. 4.1), ROS-free:
the sim driver's plants (hybrid_mt_sim.plants re-exports them) and the stability certificate's.

Every drive axis is modelled by the paper's ARX-identified transfer function from the
motion-card command (dimensionless, velocity-like pulse-rate command) to the axis
displacement in millimetres:

* each of the six legs, Eq. 15::

      L(s) = (0.1479 s^2 + 3.161 s + 297.8) / (s^3 + 18.79 s^2 + 1142 s + 651.2)

* base X, Eq. 16::

      X(s) = (0.237 s^2 + 9.691 s + 462.2) / (s^3 + 12.79 s^2 + 2526 s + 43.27)

* base Y, Eq. 17::

      Y(s) = (0.2041 s^3 + 19.76 s^2 + 878.7 s + 18840)
             / (s^4 + 48.05 s^3 + 2865 s^2 + 110900 s + 9507)

The models are kept as plain coefficient data (:data:`PAPER_TRANSFER_FUNCTIONS`) so a machine
description can override them (:func:`axis_models_with_overrides`).

Discretisation is an exact zero-order hold (``control.c2d(..., method='zoh')``) at the
simulation step ``dt_s``: for a command held constant over ``[k dt, (k+1) dt)`` the discrete
model reproduces the continuous response at the sample instants up to rounding.

Realisation.  ``control.tf2ss`` returns a companion (controllable canonical) form whose
entries span up to five decades (Eq. 17: 1 ... 110900); its ZOH matrix has a condition number
of about 1e6.  Before discretising, the continuous ``A`` is balanced by a diagonal similarity
transform whose entries are powers of two (``scipy.linalg.matrix_balance``, no permutation).
Such scaling is exact in binary floating point, so the balanced model has exactly the same
transfer function, and the discrete ``A_d`` condition number drops to 1.2 - 2.3
(see ``docs/plants-and-card.md`` for the figures).

Batched simulation.  :class:`DiscretePlantBank` stacks all axes, padding lower-order axes with
zero rows/columns to a common state size, so the state array has shape
``[population, axis, state]``; the leading population axis lets a genetic algorithm (or a single
machine, population 1) be simulated with one call per step. The update itself is
:func:`plant_step`, compiled with numba and written for one machine, so the sim driver and the
closed-loop simulator run the same arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Sequence

import control
import numba
import numpy as np
import scipy.linalg

from hybrid_mt_control.allocation_split import BASE_X_TF, BASE_Y_TF, LEG_TF

__all__ = [
    "AXIS_NAMES",
    "LEG_AXIS_NAMES",
    "BASE_AXIS_NAMES",
    "LEG_TF",
    "BASE_X_TF",
    "BASE_Y_TF",
    "PAPER_TRANSFER_FUNCTIONS",
    "AxisTransferFunction",
    "paper_axis_models",
    "axis_models_with_overrides",
    "balanced_state_space",
    "discretise_zoh",
    "DiscretePlantBank",
    "plant_output",
    "plant_step",
]

LEG_AXIS_NAMES: tuple[str, ...] = ("leg_1", "leg_2", "leg_3", "leg_4", "leg_5", "leg_6")
BASE_AXIS_NAMES: tuple[str, ...] = ("base_x", "base_y")
#: The eight drive axes, in the order used by every array in this package.
AXIS_NAMES: tuple[str, ...] = LEG_AXIS_NAMES + BASE_AXIS_NAMES

# (numerator, denominator) coefficients in descending powers of s; command -> displacement [mm]:
# Eq. 15 (every leg), 16 (base X) and 17 (base Y, strictly proper). Kept with the splitter's
# policy, which converts commands with the same models' velocity gains.
#: Paper models per axis name (read-only mapping).
PAPER_TRANSFER_FUNCTIONS: Mapping[str, tuple[tuple[float, ...], tuple[float, ...]]] = (
    MappingProxyType(
        {**{name: LEG_TF for name in LEG_AXIS_NAMES}, "base_x": BASE_X_TF, "base_y": BASE_Y_TF}
    )
)


@dataclass(frozen=True)
class AxisTransferFunction:
    """Continuous transfer function of one axis, command -> displacement in mm.

    ``num`` and ``den`` are coefficient tuples in descending powers of ``s``.  The model must be
    proper (``len(num) <= len(den)``) so it has a state-space realisation.
    """

    name: str
    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self) -> None:
        num = tuple(float(c) for c in self.num)
        den = tuple(float(c) for c in self.den)
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        if not den or den[0] == 0.0:
            raise ValueError(
                f"axis {self.name!r}: den must be non-empty with a nonzero leading coefficient"
            )
        if not num:
            raise ValueError(f"axis {self.name!r}: num must be non-empty")
        if not all(math.isfinite(c) for c in num + den):
            raise ValueError(f"axis {self.name!r}: num/den coefficients must be finite")
        if len(num) > len(den):
            raise ValueError(
                f"axis {self.name!r}: improper model (num degree {len(num) - 1} > "
                f"den degree {len(den) - 1})"
            )

    @property
    def order(self) -> int:
        """Number of states of a minimal-size realisation (denominator degree)."""
        return len(self.den) - 1

    def dc_gain(self) -> float:
        """Static gain num(0)/den(0) in mm per unit command (``inf`` for a pure integrator)."""
        if self.den[-1] == 0.0:
            return math.copysign(math.inf, self.num[-1]) if self.num[-1] else math.nan
        return self.num[-1] / self.den[-1]

    def to_control_tf(self) -> control.TransferFunction:
        """The model as a continuous ``control.TransferFunction``."""
        return control.tf(list(self.num), list(self.den))


def paper_axis_models() -> tuple[AxisTransferFunction, ...]:
    """The paper's eight axis models (Eq. 15 x6, Eq. 16, Eq. 17) in :data:`AXIS_NAMES` order."""
    return tuple(
        AxisTransferFunction(name, *PAPER_TRANSFER_FUNCTIONS[name]) for name in AXIS_NAMES
    )


def axis_models_with_overrides(
    overrides: Mapping[str, Mapping[str, Sequence[float]]] | None = None,
    base: Sequence[AxisTransferFunction] | None = None,
) -> tuple[AxisTransferFunction, ...]:
    """Axis models with some axes replaced, e.g. from a machine YAML.

    ``overrides`` maps an axis name to ``{"num": [...], "den": [...]}`` (descending powers of s).
    Axes not mentioned keep the model from ``base`` (default: :func:`paper_axis_models`).
    Unknown axis names or missing/extra keys raise ``ValueError``.
    """
    models = list(paper_axis_models() if base is None else base)
    names = [m.name for m in models]
    for axis, spec in (overrides or {}).items():
        if axis not in names:
            raise ValueError(f"override for unknown axis {axis!r}; known axes: {names}")
        keys = set(spec)
        if keys != {"num", "den"}:
            raise ValueError(
                f"override for axis {axis!r} must have exactly keys 'num' and 'den', got "
                f"{sorted(keys)}"
            )
        models[names.index(axis)] = AxisTransferFunction(
            axis, tuple(spec["num"]), tuple(spec["den"])
        )
    return tuple(models)


def balanced_state_space(model: AxisTransferFunction) -> control.StateSpace:
    """Continuous, diagonally balanced state-space realisation of ``model``.

    Starts from ``control.tf2ss`` (companion form) and applies the similarity transform
    ``T = diag(s)`` returned by ``scipy.linalg.matrix_balance(A, permute=False)``: ``A' = T^-1 A
    T``,
    ``B' = T^-1 B``, ``C' = C T``.  The entries of ``s`` are powers of two, so the transform is
    exact in floating point and the transfer function is unchanged bit for bit up to the
    rounding already present in the companion form.
    """
    ss = control.tf2ss(model.to_control_tf())
    a = np.asarray(ss.A, dtype=float)
    b = np.asarray(ss.B, dtype=float)
    c = np.asarray(ss.C, dtype=float)
    d = np.asarray(ss.D, dtype=float)
    if a.size:
        _, (scale, _perm) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
        a = a / scale[:, None] * scale[None, :]
        b = b / scale[:, None]
        c = c * scale[None, :]
    return control.ss(a, b, c, d)


def discretise_zoh(model: AxisTransferFunction, dt_s: float) -> control.StateSpace:
    """Zero-order-hold discretisation of ``model`` at step ``dt_s`` seconds (balanced
    realisation)."""
    if not (dt_s > 0.0 and math.isfinite(dt_s)):
        raise ValueError(f"dt_s must be a positive finite number of seconds, got {dt_s!r}")
    return control.c2d(balanced_state_space(model), dt_s, method="zoh")


@numba.njit(cache=True)
def plant_output(cd, dd, state, command, displacement_mm):
    """y = C_d x + D_d u for every axis of one machine: state [A, N], command [A] -> [A] (mm)."""
    for a in range(state.shape[0]):
        acc = 0.0
        for j in range(state.shape[1]):
            acc += cd[a, j] * state[a, j]
        displacement_mm[a] = acc + dd[a] * command[a]


@numba.njit(cache=True)
def plant_step(ad, bd, cd, dd, state, command, displacement_mm):
    """One ZOH step of every axis of one machine, in place: x <- A_d x + B_d u, then
    y = C_d x + D_d u into ``displacement_mm`` [A]. The one implementation of the plant update,
    used by :class:`DiscretePlantBank` (the sim driver) and by the closed-loop simulator."""
    n = state.shape[1]
    new = np.empty(n)
    for a in range(state.shape[0]):
        u = command[a]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += ad[a, i, j] * state[a, j]
            new[i] = acc + bd[a, i] * u
        acc = 0.0
        for i in range(n):
            state[a, i] = new[i]
            acc += cd[a, i] * new[i]
        displacement_mm[a] = acc + dd[a] * u


@numba.njit(cache=True)
def _output_batch(cd, dd, states, commands, out):
    for p in range(states.shape[0]):
        plant_output(cd, dd, states[p], commands[p], out[p])


@numba.njit(cache=True)
def _step_batch(ad, bd, cd, dd, states, commands, out):
    for p in range(states.shape[0]):
        plant_step(ad, bd, cd, dd, states[p], commands[p], out[p])


class DiscretePlantBank:
    """All axis plants, ZOH-discretised at ``dt_s``, simulated as one batched linear system.

    Shapes (``P`` = population, ``A`` = number of axes, ``N`` = padded state size = max order):

    * state: ``[P, A, N]`` (float64); the padding states of a lower-order axis stay exactly zero,
    * command: ``[P, A]``, held constant over one step of ``dt_s`` seconds (zero-order hold),
    * displacement: ``[P, A]`` in mm.

    Update per step ``k -> k+1`` (all axes and members in one compiled call, :func:`plant_step`)::

        x[k+1] = A_d x[k] + B_d u[k]
        y[k+1] = C_d x[k+1] + D_d u[k]      # output at t_{k+1}, command u[k] still held

    For the paper's models ``D_d = 0`` (all strictly proper), so ``y[k+1]`` depends on the state
    only.  The matrices are read-only attributes ``ad [A,N,N]``, ``bd [A,N]``, ``cd [A,N]``,
    ``dd [A]``.
    """

    def __init__(
        self, axis_models: Sequence[AxisTransferFunction] | None = None, dt_s: float = 0.01
    ):
        models = tuple(paper_axis_models() if axis_models is None else axis_models)
        if not models:
            raise ValueError("axis_models must contain at least one axis")
        names = tuple(m.name for m in models)
        if len(set(names)) != len(names):
            raise ValueError(f"axis names must be unique, got {names}")
        self.axis_models: tuple[AxisTransferFunction, ...] = models
        self.axis_names: tuple[str, ...] = names
        self.dt_s: float = float(dt_s)
        self.continuous: tuple[control.StateSpace, ...] = tuple(
            balanced_state_space(m) for m in models
        )
        self.discrete: tuple[control.StateSpace, ...] = tuple(
            discretise_zoh(m, self.dt_s) for m in models
        )
        self.orders: tuple[int, ...] = tuple(int(sd.nstates) for sd in self.discrete)
        self.state_size: int = max(max(self.orders), 1)

        n_axes, n = len(models), self.state_size
        ad = np.zeros((n_axes, n, n))
        bd = np.zeros((n_axes, n))
        cd = np.zeros((n_axes, n))
        dd = np.zeros(n_axes)
        for i, sd in enumerate(self.discrete):
            k = self.orders[i]
            ad[i, :k, :k] = sd.A
            bd[i, :k] = np.asarray(sd.B)[:, 0]
            cd[i, :k] = np.asarray(sd.C)[0, :]
            dd[i] = np.asarray(sd.D)[0, 0]
        for arr in (ad, bd, cd, dd):
            arr.setflags(write=False)
        self.ad, self.bd, self.cd, self.dd = ad, bd, cd, dd

    @classmethod
    def from_paper(cls, dt_s: float = 0.01) -> "DiscretePlantBank":
        """Bank of the paper's eight models (Eq. 15-17) in :data:`AXIS_NAMES` order."""
        return cls(paper_axis_models(), dt_s)

    @property
    def n_axes(self) -> int:
        return len(self.axis_names)

    def initial_state(self, population: int = 1) -> np.ndarray:
        """Zero (rest) state, shape ``[population, n_axes, state_size]``."""
        if int(population) != population or population < 1:
            raise ValueError(f"population must be a positive integer, got {population!r}")
        return np.zeros((int(population), self.n_axes, self.state_size))

    def _check(self, state: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(state, dtype=float)
        command = np.asarray(command, dtype=float)
        if state.ndim != 3 or state.shape[1:] != (self.n_axes, self.state_size):
            raise ValueError(
                f"state must have shape [population, {self.n_axes}, {self.state_size}], got "
                f"{state.shape}"
            )
        if command.shape != state.shape[:2]:
            raise ValueError(
                f"command must have shape {state.shape[:2]} [population, axis], got "
                f"{command.shape}"
            )
        return state, command

    def output(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Displacement in mm, ``y = C_d x + D_d u``, shape ``[P, A]``."""
        state, command = self._check(state, command)
        out = np.empty(command.shape)
        _output_batch(
            self.cd, self.dd, np.ascontiguousarray(state), np.ascontiguousarray(command), out
        )
        return out

    def step(self, state: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance one step of ``dt_s`` with ``command`` held (ZOH).

        Returns ``(new_state [P,A,N], displacement_mm [P,A])`` where the displacement is the
        output at the end of the step (``C_d x[k+1] + D_d u[k]``).  Inputs are not modified.
        """
        state, command = self._check(state, command)
        new_state = np.array(state, dtype=float, order="C")  # copy: step in place on it
        displacement_mm = np.empty(command.shape)
        _step_batch(
            self.ad,
            self.bd,
            self.cd,
            self.dd,
            new_state,
            np.ascontiguousarray(command),
            displacement_mm,
        )
        return new_state, displacement_mm

    def run(self, state: np.ndarray, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``commands [P, K, A]`` over ``K`` consecutive steps.

        Returns ``(final_state, displacement_mm [P, K, A])`` where ``displacement_mm[:, k]`` is the
        output at the end of step ``k`` (time ``(k+1) dt_s``).
        """
        commands = np.asarray(commands, dtype=float)
        if commands.ndim != 3:
            raise ValueError(
                f"commands must have shape [population, steps, axis], got {commands.shape}"
            )
        out = np.empty_like(commands)
        for k in range(commands.shape[1]):
            state, out[:, k] = self.step(state, commands[:, k])
        return state, out

    def dc_gain(self) -> np.ndarray:
        """Continuous static gains num(0)/den(0) per axis in mm per unit command, shape ``[A]``."""
        return np.array([m.dc_gain() for m in self.axis_models])

    def discrete_dc_gain(self) -> np.ndarray:
        """Static gains of the discrete models, ``C_d (I - A_d)^-1 B_d + D_d``, shape ``[A]``."""
        return np.array([float(np.real(control.dcgain(sd))) for sd in self.discrete])
