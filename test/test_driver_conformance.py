"""The card-driver contract (docs/card-driver-contract.md) checked against the drivers we ship.

* ``hybrid_mt_sim/pci8134_sim``: the simulated PCI-8134 (50 ms card cycle);
* ``hybrid_mt_sim/pci8134_sim_ideal``: the same node with an ideal card (cycle = control period),
  selected the same way, which is what the launch file's ``driver_executable`` argument swaps.

Each driver runs the lockstep and the realtime part of the suite in test/driver_conformance.py.
"""

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from driver_conformance import (  # noqa: E402
    DriverSpec,
    LockstepConformance,
    RealtimeConformance,
    open_isolated_probe,
)

from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch  # noqa: E402
from hybrid_mt_control.kinematics import PlatformGeometry  # noqa: E402
from hybrid_mt_sim.pci8134_sim_node import start_axes  # noqa: E402

pytestmark = pytest.mark.graph


def _start_mm(trajectory: str, pose=None, base_xy=(0.0, 0.0)) -> tuple:
    geometry = PlatformGeometry()
    legs, base = start_axes(
        trajectory, geometry.home_pose() if pose is None else pose, base_xy, geometry
    )
    return tuple(np.concatenate([legs, base]))


SIM = DriverSpec(
    "hybrid_mt_sim",
    "pci8134_sim",
    {"start_trajectory": "one"},
    expect_card_cycle_s=0.05,
    expect_start_mm=_start_mm("one"),
)
# The ideal card, started from a pose instead of a trajectory, and given the 50 ms card cycle
# that machine.yaml gives: the driver must replace it by the control period.
IDEAL = DriverSpec(
    "hybrid_mt_sim",
    "pci8134_sim_ideal",
    {"start_trajectory": "", "initial_base_xy_mm": [1.5, -2.0], "card_cycle_s": 0.05},
    expect_card_cycle_s=0.02,
    expect_start_mm=_start_mm("", None, (1.5, -2.0)),
)


class TestSimLockstep(LockstepConformance):
    SPEC = SIM


class TestSimRealtime(RealtimeConformance):
    SPEC = DriverSpec("hybrid_mt_sim", "pci8134_sim", expect_card_cycle_s=0.05)


class TestIdealCardLockstep(LockstepConformance):
    SPEC = IDEAL


class TestIdealCardRealtime(RealtimeConformance):
    SPEC = DriverSpec("hybrid_mt_sim", "pci8134_sim_ideal", expect_card_cycle_s=0.02)


def test_launch_argument_driver_executable_swaps_the_driver(tmp_path):
    _, default_nodes = parse_launch(default_launch_file(), {})
    _, nodes = parse_launch(default_launch_file(), {"driver_executable": "pci8134_sim_ideal"})
    (default_driver,) = [n for n in default_nodes if n.name == "pci8134_sim"]
    (driver,) = [n for n in nodes if n.name == "pci8134_sim"]
    assert (default_driver.package, default_driver.executable) == ("hybrid_mt_sim", "pci8134_sim")
    assert (driver.package, driver.executable) == ("hybrid_mt_sim", "pci8134_sim_ideal")
    path = driver.executable_path()  # <prefix>/lib/<pkg>/<exe>, as ros2 run resolves it
    assert path.is_file() and os.access(path, os.X_OK)
    assert path.parent == default_driver.executable_path().parent
    assert path.name == "pci8134_sim_ideal"
    # Only the driver changed: same parameters, same other nodes.
    assert (driver.params_files, driver.params) == (
        default_driver.params_files,
        default_driver.params,
    )
    assert [(n.package, n.executable) for n in nodes if n is not driver] == [
        (n.package, n.executable) for n in default_nodes if n is not default_driver
    ]

    probe = open_isolated_probe()  # its own domain; discovery settings from os.environ, as ours
    env = dict(os.environ, ROS_DOMAIN_ID=str(probe.domain_id), PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    graph = Graph([driver], env=env, log_dir=tmp_path)
    try:
        graph.start()
        assert (
            probe.spin_until(lambda: probe.readings or graph.dead(), 30.0) and not graph.dead()
        ), f"{graph.dead()}: {(tmp_path / 'pci8134_sim.log').read_text()[-2000:]}"
        params = probe.get_parameters(
            "pci8134_sim", ["card_cycle_s", "control_period_s", "clock_mode"]
        )
    finally:
        codes = graph.stop()
        probe.close()
    assert codes == {"pci8134_sim": 0}
    # machine.yaml (passed by the launch file) says card_cycle_s 0.05; the ideal card runs 0.02.
    assert params == {"card_cycle_s": 0.02, "control_period_s": 0.02, "clock_mode": "lockstep"}
    assert probe.readings[0].stamp_ns == 0
    assert all(r.names == probe.readings[0].names for r in probe.readings)
    assert len(probe.readings[0].positions) == 8
