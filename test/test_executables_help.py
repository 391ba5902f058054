"""Every installed executable answers --help at once and starts nothing (#17).

Each file in install/<pkg>/lib/<pkg>/ of the four packages runs with --help (and the nodes with
-h too): exit 0 within 2 s, a usage line or the parameter list on stdout. It runs with
ROS_DOMAIN_ID set to a non-number, so a program that started ROS (rclpy.init) would fail, and in
an empty working directory, which must stay empty (no bag, no result written).
"""

import os
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hybrid_mt_control", "hybrid_mt_sim", "hybrid_mt_ga", "hybrid_mt_bringup")
NODES = {
    "trajectory_generator",
    "ccpm_controller",
    "ik_splitter",
    "mu_allocator",
    "gain_tuner",
    "pci8134_sim",
    "pci8134_sim_ideal",
    "recorder",
}
#: The issue's bound: 2 s on a loaded 2-core machine (about 0.2-0.4 s measured idle).
HELP_DEADLINE_S = 2.0


def _executables():
    found = []
    for package in PACKAGES:
        directory = ROOT / "install" / package / "lib" / package
        found += sorted(p for p in directory.iterdir() if p.is_file() and os.access(p, os.X_OK))
    return found


EXECUTABLES = _executables()


def test_the_install_has_every_node_executable():
    assert NODES <= {p.name for p in EXECUTABLES}


def _help(path: Path, flag: str, tmp_path: Path):
    env = dict(os.environ, ROS_DOMAIN_ID="not-a-domain")
    started = time.monotonic()
    result = subprocess.run(
        [str(path), flag],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=30,
    )
    return result, time.monotonic() - started


@pytest.mark.parametrize("path", EXECUTABLES, ids=lambda p: p.name)
def test_help_returns_at_once_and_starts_nothing(path, tmp_path):
    flags = ["--help", "-h"] if path.name in NODES else ["--help"]
    for flag in flags:
        # The fastest of up to three tries: a load spike on a shared machine (one try took
        # 2.4 s once) is not the executable's doing; a help that imports the node is 3-6 s.
        tries = []
        while len(tries) < 3 and (not tries or min(tries) >= HELP_DEADLINE_S):
            result, elapsed_s = _help(path, flag, tmp_path)
            tries.append(elapsed_s)
            assert result.returncode == 0, (flag, result.stderr[-2000:])
        assert min(tries) < HELP_DEADLINE_S, (flag, tries)
        assert "usage" in result.stdout.lower() or "parameters" in result.stdout, result.stdout
        assert "Traceback" not in result.stderr
        assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


@pytest.mark.parametrize("node", sorted(NODES))
def test_a_node_help_lists_every_parameter_of_its_table(node, tmp_path):
    from hybrid_mt_bringup.node_cli import RECORDER
    from hybrid_mt_control.node_cli import CCPM_CONTROLLER, IK_SPLITTER, TRAJECTORY_GENERATOR
    from hybrid_mt_ga.node_cli import GAIN_TUNER, MU_ALLOCATOR
    from hybrid_mt_sim.node_cli import PCI8134_SIM, PCI8134_SIM_IDEAL

    specs = {
        s.executable: s
        for s in (
            RECORDER,
            CCPM_CONTROLLER,
            IK_SPLITTER,
            TRAJECTORY_GENERATOR,
            GAIN_TUNER,
            MU_ALLOCATOR,
            PCI8134_SIM,
            PCI8134_SIM_IDEAL,
        )
    }
    package = specs[node].package
    result, _ = _help(ROOT / "install" / package / "lib" / package / node, "--help", tmp_path)
    listed = {
        line.split()[0]
        for line in result.stdout.splitlines()
        if line.startswith("  ") and "(" in line
    }
    assert {p.name for p in specs[node].params} <= listed
