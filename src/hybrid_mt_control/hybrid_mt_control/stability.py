"""The stability certificate of a gains set on this machine, ROS-free (docs/stability.md).

The closed loop of the graph is linear but for the scales' 1 um rounding, the limits and the
kinematics. Linearised about a pose (the leg Jacobian J frozen there), one period n is

    e(n)  = -(J^-1 l(n) + base(n))                 task error of a deviation from the reference
    E(n)  = E(n-1) + e(n)
    Dp    = Kc E(n) + (Kp + Ke (I - t t^T)) e(n)   t: the path's unit tangent (0: standing still)
    U     = base (mu Dx, mu Dy), legs J Dp_PS      split, Eq. 24-26 (differential IK)

and the card latches the newest U at its boundaries while the plants (Eq. 15-17, ZOH) run with
it held, at the simulation step (10 ms for 20 ms / 50 ms), the command reaching the card on
time or ``delay_steps`` late. The six legs share one model L(s), so J^-1 L(s) J = L(s): the
linearised loop does not depend on the pose, and each task coordinate moves through L(s) (x
and y through mu X(s) or Y(s) plus (1 - mu) L(s)). The contour term couples the coordinates of
a block (position, orientation) through t t^T; the blocks are independent.

The card makes the loop periodic, not time-invariant: its period is the least common multiple
of the control period and the card cycle (100 ms, five control periods). The loop is stable
exactly when the monodromy matrix over that period (the product of the step matrices) has
spectral radius below 1. A frozen tangent is one such loop; the certificate covers standing
still, straight motion along each axis and along diagonals (where Ke leaves the coordinate
along t with integral action alone), and the tangents of a given path. A tangent that turns
makes the loop time-varying, which frozen configurations do not prove: the long-run
simulations of the tests cover it.

Beside the exact radius, :func:`axis_margins` gives each axis's classical margins (gain, phase,
delay) with python-control, on the loop's time-invariant approximation: the controller at the
control period with its hold, the card replaced by its phase average (a moving average over one
card cycle), the late step a pure delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import control
import numpy as np

from hybrid_mt_control.allocation_split import xy_leg_scale
from hybrid_mt_control.gains import GAIN_AXES, Gains
from hybrid_mt_control.plant_models import DiscretePlantBank, paper_axis_models

__all__ = [
    "AxisMargin",
    "Certificate",
    "CertificateLimits",
    "Configuration",
    "LoopModel",
    "axis_margins",
    "certify",
    "configurations",
    "dominant_axis",
    "proven",
    "spectral_radii",
]

_NS_PER_S = 1_000_000_000
#: Unit tangents of straight motion the certificate always covers, per block: along each axis
#: and along the diagonals of a plane and of space (where Ke damps no axis fully).
_S2, _S3 = 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(3.0)
STRAIGHT_TANGENTS = (
    ("still", (0.0, 0.0, 0.0)),
    ("axis 1", (1.0, 0.0, 0.0)),
    ("axis 2", (0.0, 1.0, 0.0)),
    ("axis 3", (0.0, 0.0, 1.0)),
    ("diagonal 12", (_S2, _S2, 0.0)),
    ("diagonal 13", (_S2, 0.0, _S2)),
    ("diagonal 23", (0.0, _S2, _S2)),
    ("diagonal 123", (_S3, _S3, _S3)),
)
#: The allocations covered (mu_x = mu_y): base only, half, platform only.
MU_CASES = (1.0, 0.5, 0.0)


def _ns(value_s: float) -> int:
    return int(round(float(value_s) * _NS_PER_S))


@dataclass(frozen=True)
class LoopModel:
    """The linearised machine: plants at the simulation step, card timing, split."""

    plants: DiscretePlantBank
    control_period_s: float = 0.02
    card_cycle_s: float = 0.05
    split: str = "plant_normalised"
    #: The first card boundary after t = 0 (the simulator's CardTiming.card_phase_s).
    card_phase_s: float = 0.0
    steps_per_period: int = field(init=False)
    steps_per_card_cycle: int = field(init=False)
    card_phase_steps: int = field(init=False)

    def __post_init__(self) -> None:
        period, cycle, step, phase = (
            _ns(self.control_period_s),
            _ns(self.card_cycle_s),
            _ns(self.plants.dt_s),
            _ns(self.card_phase_s),
        )
        if period % step or cycle % step or phase % step or not 0 <= phase < cycle:
            raise ValueError(
                f"the plants' step {self.plants.dt_s} s must divide the control period "
                f"{self.control_period_s} s, the card cycle {self.card_cycle_s} s and the card "
                f"phase {self.card_phase_s} s (below the cycle)"
            )
        object.__setattr__(self, "steps_per_period", period // step)
        object.__setattr__(self, "steps_per_card_cycle", cycle // step)
        object.__setattr__(self, "card_phase_steps", phase // step)
        xy_leg_scale(self.split)  # refuses an unknown split, naming it
        legs = {(m.num, m.den) for m in self.plants.axis_models[:6]}
        if len(legs) != 1:
            raise ValueError("the certificate needs the six legs to share one plant model")
        open_loop = max(float(np.max(np.abs(np.linalg.eigvals(a)))) for a in self.plants.ad)
        if not open_loop < 1.0:
            raise ValueError(
                f"an axis plant is not stable open loop (radius {open_loop:.6f} per step): the "
                "certificate leaves undriven channels out, which needs them stable"
            )

    @classmethod
    def from_config(cls, config) -> LoopModel:
        """The loop of a machine file (``machine.MachineConfig``); the simulation step is the
        greatest common divisor of the control period and the card cycle, as the simulator's."""
        step_ns = math.gcd(_ns(config.control_period_s), _ns(config.card_cycle_s))
        if config.plants != "paper":
            raise ValueError(f"plants {config.plants!r}: the certificate knows 'paper' only")
        return cls(
            plants=DiscretePlantBank(paper_axis_models(), step_ns / _NS_PER_S),
            control_period_s=config.control_period_s,
            card_cycle_s=config.card_cycle_s,
            split=config.split,
        )

    @property
    def step_s(self) -> float:
        return self.plants.dt_s

    @property
    def steps_per_lift(self) -> int:
        """Simulation steps in one period of the card-controller schedule (100 ms for 20/50)."""
        return math.lcm(self.steps_per_period, self.steps_per_card_cycle)


class Configuration(NamedTuple):
    """One frozen operating point: the path's unit tangents of position and orientation [3]
    (zero: standing still), mu (x, y), the command's delay in simulation steps, and a factor on
    every feedback gain (2: the gain-margin check). No pose: the loop does not depend on it
    (module docstring)."""

    name: str
    position_tangent: np.ndarray
    orientation_tangent: np.ndarray
    mu: tuple[float, float]
    delay_steps: int
    gain_scale: float = 1.0


def configurations(
    model: LoopModel,
    trajectory=None,
    path_samples: int = 6,
    gain_margin: float = 2.0,
    late_steps: Sequence[int] = (0, 1),
) -> list[Configuration]:
    """The configurations a certificate covers (module docstring): every straight tangent of
    :data:`STRAIGHT_TANGENTS` and ``path_samples`` samples of ``trajectory``'s tangents; each
    under every mu of :data:`MU_CASES` and delay of ``late_steps``, and on time with every gain
    times ``gain_margin``."""
    points: list[tuple[str, np.ndarray, np.ndarray]] = []
    for name, tangent in STRAIGHT_TANGENTS:
        t = np.asarray(tangent, dtype=float)
        points.append((name, t, t))
    if trajectory is not None and path_samples > 0:
        tp, _np, _kp = trajectory.position_frame()
        to, _no, _ko = trajectory.orientation_frame()
        for n in np.unique(np.linspace(0, trajectory.n_samples - 1, path_samples).astype(int)):
            points.append((f"path t={trajectory.time_s[n]:.2f} s", tp[n], to[n]))
    # A card that latches every period has one simulation step a period: late is not a step.
    late_steps = [d for d in late_steps if d < model.steps_per_period]
    configs = []
    for name, tp_n, to_n in points:
        for mu in MU_CASES:
            for delay in late_steps:
                configs.append(Configuration(name, tp_n, to_n, (mu, mu), int(delay)))
            if gain_margin != 1.0:
                configs.append(Configuration(name, tp_n, to_n, (mu, mu), 0, gain_margin))
    return configs


#: Plant channels of each block: (bank axis, coordinate in the block, through the base).
#: x and y move through the base (mu) and the legs (1 - mu); the rest through the legs.
_POSITION_CHANNELS = ((6, 0, True), (0, 0, False), (7, 1, True), (0, 1, False), (0, 2, False))
_ORIENTATION_CHANNELS = ((0, 0, False), (0, 1, False), (0, 2, False))


def _distinct_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, inverse) of the distinct rows of ``keys`` [N, K]: ``keys[first][inverse]`` is
    ``keys``, ``first`` each row's first occurrence. np.unique(axis=0) sorts the rows as bytes,
    ten times slower on the tuner's few thousand rows; a stable lexsort of the columns is not."""
    order = np.lexsort(keys.T[::-1])
    ordered = keys[order]
    starts = np.ones(order.size, dtype=bool)
    starts[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    inverse = np.empty(order.size, dtype=np.intp)
    inverse[order] = np.cumsum(starts) - 1
    return order[starts], inverse


def _block_loops(
    gains: Gains, model: LoopModel, configs: Sequence[Configuration], orientation: bool
) -> tuple[np.ndarray, np.ndarray]:
    """One block's distinct closed loops over one schedule period, [U, n, n], and for each
    (gains set, configuration) pair of a batch [P] (or one set, P = 1) and ``configs`` [B] the
    index [P, B] of its loop. State: the channels' plant states, E [3], the card's latched,
    pending and late command [3 each].

    Pairs with the same loop parameters share one loop: at US (no Ke) the tangent does not
    enter, at CCPM (Kv is feedforward) no member differs, and the orientation block never
    depends on mu."""
    plants = model.plants
    channels = _ORIENTATION_CHANNELS if orientation else _POSITION_CHANNELS
    part = slice(3, 6) if orientation else slice(0, 3)
    orders = [plants.orders[axis] for axis, _q, _b in channels]
    starts = np.concatenate([[0], np.cumsum(orders)])
    n_plant = int(starts[-1])
    ie = slice(n_plant, n_plant + 3)
    il, ip, ib = (slice(ie.stop + 3 * i, ie.stop + 3 * (i + 1)) for i in range(3))
    n = ib.stop
    count = len(configs)
    mu = np.array([cfg.mu for cfg in configs], dtype=float)  # [B, 2]
    shares = np.zeros((count, len(channels)))  # how much of its coordinate's command a channel
    c_out = np.zeros((3, n_plant))  # the coordinates' tool displacement
    scale = xy_leg_scale(model.split)
    for c, (axis, q, through_base) in enumerate(channels):
        block = slice(int(starts[c]), int(starts[c + 1]))
        c_out[q, block] = plants.cd[axis, : orders[c]]
        if orientation or q == 2:
            shares[:, c] = 1.0
        elif through_base:
            shares[:, c] = mu[:, q]
        else:
            shares[:, c] = (1.0 - mu[:, q]) * float(scale[0, q])
    tangents = np.array(
        [cfg.orientation_tangent if orientation else cfg.position_tangent for cfg in configs],
        dtype=float,
    )
    projector = np.eye(3)[None] - tangents[:, :, None] * tangents[:, None, :]  # [B, 3, 3]
    gain_scale = np.array([cfg.gain_scale for cfg in configs], dtype=float)
    kc_p = np.atleast_2d(gains.kc)[:, part]
    ke_p = np.atleast_2d(gains.ke)[:, part]
    kp_all = getattr(gains, "kp", None)
    kp_p = np.zeros_like(kc_p) if kp_all is None else np.atleast_2d(kp_all)[:, part]
    members = kc_p.shape[0]
    kc = kc_p[:, None, :] * gain_scale[None, :, None]  # [P, B, 3]
    prop = (
        kp_p[:, None, :, None] * np.eye(3)[None, None] + ke_p[:, None, :, None] * projector[None]
    ) * gain_scale[None, :, None, None]  # [P, B, 3, 3]
    delays = np.array([cfg.delay_steps for cfg in configs])
    if np.any(delays < 0) or np.any(delays >= model.steps_per_period):
        raise ValueError(
            f"delay_steps must be in [0, {model.steps_per_period}), got {sorted(set(delays))}"
        )
    # A channel no command reaches (the base at mu 0, the legs' x-y share at mu 1, a coordinate
    # without any feedback gain) is the open-loop plant, stable (LoopModel checks it) and
    # outside the loop: left out.
    fed = (kc_p != 0.0) | (kp_p != 0.0) | (ke_p != 0.0)  # [P, 3]
    share = shares[None] * fed[:, None, [q for _a, q, _b in channels]]  # [P, B, channels]
    keys = np.concatenate(
        [
            kc.reshape(members * count, 3),
            prop.reshape(members * count, 9),
            share.reshape(members * count, len(channels)),
            np.broadcast_to(delays[None], (members, count)).reshape(-1, 1).astype(float),
        ],
        axis=1,
    )
    first, inverse = _distinct_rows(keys)
    kc, prop = kc.reshape(-1, 3)[first], prop.reshape(-1, 3, 3)[first]
    share, delays = share.reshape(-1, len(channels))[first], np.tile(delays, members)[first]
    total = first.size
    b_in = np.zeros((total, n_plant, 3))  # latched coordinate command -> plant inputs
    a_d = np.zeros((total, n_plant, n_plant))
    for c, (axis, q, _b) in enumerate(channels):
        block = slice(int(starts[c]), int(starts[c + 1]))
        k = orders[c]
        b_in[:, block, q] = plants.bd[axis, :k][None, :] * share[:, c, None]
        a_d[:, block, block] = plants.ad[axis, :k, :k] * (share[:, c] != 0.0)[:, None, None]
    integrating = (kc != 0.0)[:, :, None]  # without Kc, E acts on nothing: keep it at 0
    on_time = delays == 0
    phi = np.broadcast_to(np.eye(n), (total, n, n)).copy()
    spc, cycle = model.steps_per_period, model.steps_per_card_cycle
    for k in range(model.steps_per_lift):
        if k % spc == 0:  # control instant: scales -> e -> E -> Dp
            error = -(c_out @ phi[:, :n_plant])
            accumulated = np.where(integrating, phi[:, ie] + error, 0.0)
            command = kc[:, :, None] * accumulated + prop @ error
            phi[:, ie] = accumulated
            phi[on_time, ip] = command[on_time]
            phi[~on_time, ib] = command[~on_time]
            phi[on_time, ib] = 0.0  # unused on time: no mode of its own
        arriving = (delays > 0) & (k % spc == delays)
        phi[arriving, ip] = phi[arriving, ib]
        if (k - model.card_phase_steps) % cycle == 0:  # the card latches the newest command
            phi[:, il] = phi[:, ip]
        phi[:, :n_plant] = a_d @ phi[:, :n_plant] + b_in @ phi[:, il]
    return phi, inverse.reshape(members, count)


def _block_monodromy(
    gains: Gains, model: LoopModel, configs: Sequence[Configuration], orientation: bool
) -> np.ndarray:
    """[P, B, n, n]: one block's closed loop over one schedule period, per gains set of a batch
    [P] (or one, P = 1) and configuration (:func:`_block_loops`)."""
    loops, index = _block_loops(gains, model, configs, orientation)
    return loops[index]


def spectral_radii(gains: Gains, model: LoopModel, configs: Sequence[Configuration]) -> np.ndarray:
    """[B, 2] for one gains set, [P, B, 2] for a batch [P]: each configuration's spectral radius
    per control period, of the position block (x, y, z) and of the orientation block (alpha,
    beta, gamma)."""
    if len(gains.batch_shape) > 1:
        raise ValueError(f"gains must be one set or a batch [P], got {gains.batch_shape}")
    periods = model.steps_per_lift // model.steps_per_period
    members = gains.batch_shape[0] if gains.batch_shape else 1
    out = np.empty((members, len(configs), 2))
    for column, orientation in enumerate((False, True)):
        loops, index = _block_loops(gains, model, configs, orientation)
        radius = np.max(np.abs(np.linalg.eigvals(loops)), axis=-1) ** (1.0 / periods)
        out[..., column] = radius[index]
    return out if gains.batch_shape else out[0]


def dominant_axis(gains: Gains, model: LoopModel, config: Configuration, orientation: bool) -> str:
    """The axis whose tool error the slowest (or growing) mode of ``config`` moves most."""
    phi = _block_monodromy(gains, model, [config], orientation)[0, 0]
    eig, vectors = np.linalg.eig(phi)
    k = int(np.argmax(np.abs(eig)))
    channels = _ORIENTATION_CHANNELS if orientation else _POSITION_CHANNELS
    orders = [model.plants.orders[axis] for axis, _q, _b in channels]
    starts = np.concatenate([[0], np.cumsum(orders)]).astype(int)
    displacement = np.zeros(3, dtype=complex)
    for c, (axis, q, _b) in enumerate(channels):
        block = slice(starts[c], starts[c + 1])
        displacement[q] += model.plants.cd[axis, : orders[c]] @ vectors[block, k]
    return GAIN_AXES[(3 if orientation else 0) + int(np.argmax(np.abs(displacement)))]


class AxisMargin(NamedTuple):
    """Classical margins of one axis's loop (python-control, time-invariant approximation):
    gain margin (inf: no phase crossover), phase margin (deg), delay margin (s), the crossover
    (rad/s), for mu, the delay (steps) and the contour case: ``along`` (the axis along the
    path: Ke does not act) or ``across`` (still or across the path: Ke acts)."""

    axis: str
    mu: float
    delay_steps: int
    case: str
    gain_margin: float
    phase_margin_deg: float
    delay_margin_s: float
    crossover_rad_s: float


def _axis_plant(model: LoopModel, axis: int, mu: float) -> control.TransferFunction:
    """Command of task coordinate ``axis`` -> its tool displacement, continuous (decoupled:
    J^-1 L(s) J = L(s) for identical legs): x and y through base (mu) and legs (1 - mu)."""
    models = model.plants.axis_models
    leg = models[0].to_control_tf()
    if axis >= 2:
        return leg
    base = models[6 + axis].to_control_tf()
    share = float(xy_leg_scale(model.split)[0, axis])
    return mu * base + (1.0 - mu) * share * leg


def _frequencies(model: LoopModel) -> np.ndarray:
    nyquist = math.pi / model.control_period_s
    return np.geomspace(1e-4, nyquist * 0.999, 600)


_RESPONSES: dict[tuple, np.ndarray] = {}


def _plant_response(model: LoopModel, axis: int, mu: float, omega: np.ndarray) -> np.ndarray:
    """The axis plant at the control period with its hold (ZOH), at ``omega``; kept by what it
    depends on (the models' coefficients, period, split, mu, the grid), since every gains set
    asks for the same few."""
    models = model.plants.axis_models
    key = (
        models[0].num,
        models[0].den,
        (models[6 + axis].num, models[6 + axis].den) if axis < 2 else None,
        model.control_period_s,
        model.split,
        axis if axis < 2 else 2,
        mu if axis < 2 else 1.0,
        omega.size,
        float(omega[0]),
        float(omega[-1]),
    )
    if key not in _RESPONSES:
        plant = control.c2d(_axis_plant(model, axis, mu), model.control_period_s, method="zoh")
        _RESPONSES[key] = np.asarray(plant(np.exp(1j * omega * model.control_period_s))).reshape(
            -1
        )
    return _RESPONSES[key]


def axis_margins(
    gains: Gains, model: LoopModel, late_steps: Sequence[int] = (0, 1)
) -> list[AxisMargin]:
    """Every axis x mu x delay x contour case (:class:`AxisMargin`)."""
    period, cycle = model.control_period_s, model.card_cycle_s
    omega = _frequencies(model)
    z = np.exp(1j * omega * period)
    # The card's phase average: the held command is the staircase's mean over one card cycle.
    half = omega * cycle / 2.0
    card = np.exp(-1j * half) * np.sinc(half / math.pi)
    kp = getattr(gains, "kp", None)
    kp = np.zeros(6) if kp is None else np.asarray(kp, dtype=float)
    out = []
    for axis, name in enumerate(GAIN_AXES):
        done: dict[tuple[int, str], AxisMargin] = {}
        for mu in MU_CASES:
            response = _plant_response(model, axis, mu, omega)
            for delay in late_steps:
                lag = np.exp(-1j * omega * delay * model.step_s)
                for case, ke in (("along", 0.0), ("across", float(gains.ke[axis]))):
                    if axis >= 2 and (delay, case) in done:  # mu moves x and y only
                        out.append(done[(delay, case)]._replace(mu=mu))
                        continue
                    controller = gains.kc[axis] / (1.0 - 1.0 / z) + kp[axis] + ke
                    loop = control.frd(controller * response * card * lag, omega, dt=period)
                    gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(loop)
                    pm = float(pm) if np.isfinite(pm) else math.inf
                    dm = (
                        math.radians(pm) / float(wgc) if np.isfinite(wgc) and wgc > 0 else math.inf
                    )
                    margin = AxisMargin(
                        name,
                        mu,
                        int(delay),
                        case,
                        float(gm) if gm is not None else math.inf,
                        pm,
                        dm,
                        float(wgc) if np.isfinite(wgc) else math.nan,
                    )
                    done[(delay, case)] = margin
                    out.append(margin)
    return out


@dataclass(frozen=True)
class CertificateLimits:
    """What a certificate asks (docs/stability.md), all on the exact periodic loop: every mode the
    controller closes decays with a time constant of at most ``settling_time_constant_s`` (a
    spectral radius per control period of at most exp(-T / that)) in every configuration, on
    time and one simulation step late (a delay margin of one step); and the loop stays stable
    (radius below 1) with every feedback gain times ``gain_margin`` (a gain margin).
    ``min_phase_margin_deg`` above 0 also asks the classical margins (gain and phase,
    python-control's approximation) of every axis."""

    settling_time_constant_s: float = 10.0
    gain_margin: float = 2.0
    min_phase_margin_deg: float = 0.0

    def max_radius(self, period_s: float, gain_scale: float = 1.0) -> float:
        """The radius a configuration must stay below: settling, or 1 for the gain margin."""
        if gain_scale != 1.0 or math.isinf(self.settling_time_constant_s):
            return 1.0
        return math.exp(-period_s / self.settling_time_constant_s)


@dataclass
class Certificate:
    """The outcome: every configuration's radius, every axis's margins, and ``refusal``: ''
    when proven, else one line naming the worst failure (axis, margin, mu, delay)."""

    radii: list[tuple[Configuration, float]]
    margins: list[AxisMargin]
    limits: CertificateLimits
    refusal: str
    #: The radius each configuration must stay below (settling, or 1 with the gains scaled).
    bounds: list[float] = field(default_factory=list)

    @property
    def proven(self) -> bool:
        return not self.refusal

    @property
    def worst_radius(self) -> float:
        """The highest radius of the configurations judged for settling (gains as they are)."""
        return max(r for c, r in self.radii if c.gain_scale == 1.0)

    def summary(self) -> str:
        """The worst spectral radius per configuration, on time, late and with the gains
        scaled (the gain-margin check)."""
        groups: dict[str, dict[str, float]] = {}
        bound_of: dict[str, float] = {}
        for (cfg, radius), bound in zip(self.radii, self.bounds):
            column = (
                f"gains x{cfg.gain_scale:g}"
                if cfg.gain_scale != 1.0
                else ("on time" if cfg.delay_steps == 0 else f"{cfg.delay_steps} step late")
            )
            row = groups.setdefault(cfg.name, {})
            row[column] = max(row.get(column, 0.0), radius)
            bound_of[column] = bound
        columns = list(dict.fromkeys(c for row in groups.values() for c in row))
        lines = [
            "spectral radius per period, worst over mu 1, 0.5, 0 (!: at or above its bound: "
            + ", ".join(f"{c} {bound_of[c]:.5f}" for c in columns)
            + ")",
            f"{'configuration':<22}" + "".join(f"{c:>13}" for c in columns),
        ]
        for name, row in groups.items():
            cells = "".join(
                f"{row[c]:>12.5f}{'!' if row[c] >= bound_of[c] else ' '}" for c in columns
            )
            lines.append(f"{name:<22}" + cells)
        return "\n".join(lines)

    def table(self) -> str:
        """The margins as a table: axis x mu x delay (the worse contour case)."""
        lines = [
            "axis    mu   late  gain margin  phase margin  delay margin  crossover",
            "                        (x)        (deg)          (ms)        (rad/s)",
        ]
        worst: dict[tuple[str, float, int], AxisMargin] = {}
        for m in self.margins:
            key = (m.axis, m.mu, m.delay_steps)
            if key not in worst or m.phase_margin_deg < worst[key].phase_margin_deg:
                worst[key] = m
        for (axis, mu, delay), m in worst.items():
            lines.append(
                f"{axis:<7} {mu:3.1f}  {delay:>4}  {m.gain_margin:11.2f}  "
                f"{m.phase_margin_deg:12.1f}  {1e3 * m.delay_margin_s:12.1f}  "
                f"{m.crossover_rad_s:9.2f}"
            )
        return "\n".join(lines)


def _margin_refusal(margins: Sequence[AxisMargin], limits: CertificateLimits) -> str:
    for m in margins:
        where = f"mu {m.mu:g}, {m.delay_steps} step(s) late, {m.case} the path"
        if m.gain_margin < limits.gain_margin:
            return (
                f"axis {m.axis}: gain margin {m.gain_margin:.2f} below {limits.gain_margin:g} "
                f"({where})"
            )
        if m.phase_margin_deg < limits.min_phase_margin_deg:
            return (
                f"axis {m.axis}: phase margin {m.phase_margin_deg:.1f} deg below "
                f"{limits.min_phase_margin_deg:g} deg ({where})"
            )
    return ""


def _bounds(model: LoopModel, configs: Sequence[Configuration], limits: CertificateLimits):
    """[B]: the radius each configuration must stay below."""
    return np.array([limits.max_radius(model.control_period_s, c.gain_scale) for c in configs])


def proven(
    gains: Gains,
    model: LoopModel,
    configs: Sequence[Configuration],
    limits: CertificateLimits = CertificateLimits(),
) -> np.ndarray:
    """[P] (or a scalar for one set): whether each gains set of a batch passes the certificate's
    radius checks over ``configs`` (``configurations(model, trajectory, gain_margin=...)``), the
    whole certificate unless ``limits`` asks a phase margin. The tuner's batched form of
    :func:`certify`."""
    bounds = _bounds(model, configs, limits)
    if not gains.batch_shape:
        return np.all(spectral_radii(gains, model, configs) < bounds[:, None], axis=(-2, -1))
    # The gain-margin configurations first, as they fail most; the rest for those that pass.
    stages = [
        [i for i, c in enumerate(configs) if (c.gain_scale != 1.0) == margin]
        for margin in (True, False)
    ]
    passed = np.ones(gains.batch_shape[0], dtype=bool)
    for stage in (s for s in stages if s):
        alive = np.flatnonzero(passed)
        if alive.size == 0:
            break
        radii = spectral_radii(gains.member(alive), model, [configs[i] for i in stage])
        passed[alive] = np.all(radii < bounds[stage][:, None], axis=(-2, -1))
    return passed


def _radius_refusal(gains, model, cfg: Configuration, orientation: bool, radius: float) -> str:
    axis = dominant_axis(gains, model, cfg, orientation)
    late = f", {cfg.delay_steps * model.step_s * 1e3:g} ms late" if cfg.delay_steps else ""
    where = f"({cfg.name}, mu {cfg.mu[0]:g}{late})"
    if cfg.gain_scale != 1.0:
        return (
            f"axis {axis}: gain margin below {cfg.gain_scale:g}: with the gains x"
            f"{cfg.gain_scale:g} spectral radius {radius:.5f} per period {where}"
        )
    if radius >= 1.0:
        return f"axis {axis}: unstable: spectral radius {radius:.5f} per period {where}"
    tau = -model.control_period_s / math.log(radius) if radius > 0.0 else 0.0
    return (
        f"axis {axis}: settles too slowly: spectral radius {radius:.5f} per period, time "
        f"constant {tau:.1f} s {where}"
    )


def certify(
    gains: Gains,
    model: LoopModel,
    trajectory=None,
    limits: CertificateLimits = CertificateLimits(),
    with_margins: bool = True,
) -> Certificate:
    """The certificate of one gains set (module docstring); ``trajectory`` adds its path's
    tangents to the configurations. ``with_margins=False`` skips the classical margins (the
    tuner's use: they are not part of the proof unless ``limits`` asks a phase margin). The
    refusal names the worst configuration (the highest radius against its bound)."""
    configs = configurations(model, trajectory, gain_margin=limits.gain_margin)
    radii = spectral_radii(gains, model, configs)
    bounds = _bounds(model, configs, limits)
    margins = axis_margins(gains, model) if with_margins else []
    excess = radii / bounds[:, None]
    # The gains as they are on time first, then late, then the gain margin: the worst of the
    # first kind that fails.
    kind = np.array([2 if c.gain_scale != 1.0 else int(c.delay_steps > 0) for c in configs])
    failing = np.any(excess >= 1.0, axis=1)
    refusal = ""
    if failing.any():
        first = kind[failing].min()
        ranked = np.where((kind == first)[:, None], excess, -np.inf)
        b, orientation = np.unravel_index(int(np.argmax(ranked)), excess.shape)
        refusal = _radius_refusal(
            gains, model, configs[b], bool(orientation), float(radii[b, orientation])
        )
    if not refusal and with_margins and limits.min_phase_margin_deg > 0.0:
        refusal = _margin_refusal(margins, limits)
    return Certificate(
        [(cfg, float(max(pair))) for cfg, pair in zip(configs, radii)],
        margins,
        limits,
        refusal,
        [float(x) for x in bounds],
    )
