"""Compile every numba kernel of the stack once and store it in numba's cache, so that no node
and no test pays the compilation (2-10 s per kernel family) at its first control period.

Run by ``make build`` after colcon (``python -m hybrid_mt_ga.warm_kernels``); harmless to rerun:
cached kernels load in milliseconds.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from hybrid_mt_control.contour import (
    contour_error_estimate,
    path_distance,
    windowed_path_distance,
)
from hybrid_mt_control.control_law import Gains, compile_kernels
from hybrid_mt_control.kinematics import (
    PARALLEL_FK_BATCH,
    PlatformGeometry,
    forward_kinematics,
    leg_jacobian,
)
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga import allocation
from hybrid_mt_ga.closed_loop import MachineModel, simulate
from hybrid_mt_sim.card import CardTiming
from hybrid_mt_sim.driver_policy import SoftLimits
from hybrid_mt_sim.plants import DiscretePlantBank
from hybrid_mt_sim.scales import quantise_mm


def warm() -> float:
    """Call each kernel with the argument types the nodes and the tuner use; returns seconds."""
    started = time.perf_counter()
    geometry = PlatformGeometry()
    compile_kernels(geometry)
    leg_jacobian(geometry.home_pose(), geometry)
    forward_kinematics(np.full((PARALLEL_FK_BATCH, 6), 283.0), geometry)  # the multi-core batch
    path_distance(np.zeros(3), np.zeros((2, 3)))
    windowed_path_distance(np.zeros((1, 2, 3)), np.zeros((2, 3)), 1)  # the tuner's peak term
    contour_error_estimate(np.zeros(3), np.ones((2, 3)), np.array([1.0, 0.0, 0.0]))
    bank = DiscretePlantBank.from_paper()
    bank.output(*bank.step(bank.initial_state(2), np.ones((2, bank.n_axes))))
    quantise_mm(np.ones(3))
    limits = SoftLimits(bank, CardTiming(), np.zeros(bank.n_axes), (258.0, 308.0), 100.0, 0.5)
    limits.apply(np.ones((1, bank.n_axes)), bank.initial_state(1), np.zeros((1, bank.n_axes)), 0)
    allocation.compile_kernels(geometry)
    machine = MachineModel()
    trajectory = paper_trajectory("three", duration_s=0.2)
    gains = Gains(np.full((2, 6), 0.5), np.zeros((2, 6)), np.zeros((2, 6)))
    simulate(trajectory, gains, machine)  # the whole-run kernel (fixed allocation)
    simulate(
        trajectory, gains, machine, lambda n, inc, pose: np.ones((pose.shape[0], 2))
    )  # per step
    return time.perf_counter() - started


def main() -> int:
    seconds = warm()
    print(f"numba kernels ready ({seconds:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
