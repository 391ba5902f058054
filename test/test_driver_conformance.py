"""The card-driver conformance kit (docs/card-driver-contract.md, section 9), run as users run it.

``check_card_driver`` is started as the installed executable (``<prefix of hybrid_mt_sim>/lib/
hybrid_mt_sim/check_card_driver``, what ``ros2 run hybrid_mt_sim check_card_driver`` starts) on

* ``hybrid_mt_sim/pci8134_sim``, the simulated PCI-8134 (50 ms card cycle), every check;
* an external driver package built here with colcon into a temporary install, ``ext_pkg``:
  ``ext_driver``, a thin driver on hybrid_mt_sim's public classes (the ideal card, so this also
  checks the card latency with card cycle = control period), must pass every check;
  ``ext_broken``, the simulated card with its ``max_command`` limit ignored, must fail the
  rejection check, with exit status 1.

The kit's argument handling (exit status 2, ``--help``) and its choice of ROS domains are
checked without DDS. The launch file's ``driver_executable`` argument, which swaps the driver,
is checked last.
"""

from __future__ import annotations

import os
import subprocess
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix

from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_sim.check_card_driver import build_parser
from hybrid_mt_sim.conformance import lock_domain, open_isolated_probe
from hybrid_mt_sim.conformance_checks import CHECKS
from hybrid_mt_sim.conformance_common import (
    VALID_DOMAIN_RANGES,
    candidate_domains,
    user_domain,
    valid_domain,
)
from hybrid_mt_sim.pci8134_sim_node import start_axes

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
KIT = Path(get_package_prefix("hybrid_mt_sim")) / "lib" / "hybrid_mt_sim" / "check_card_driver"
REJECTION_CHECK = "lockstep/rejects_bad_commands_and_ignores_old_ones_without_advancing"


def run_kit(*args, prefix_command=(), timeout_s: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*prefix_command, str(KIT), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        stdin=subprocess.DEVNULL,
    )


def check_lines(stdout: str) -> dict[str, str]:
    """check label -> its PASS/FAIL/SKIP line."""
    lines = {}
    for line in stdout.splitlines():
        status, _, rest = line.partition(" ")
        if status in ("PASS", "FAIL", "SKIP"):
            label = rest.split(":")[0].split(" ")[0]
            assert label not in lines, f"two lines for {label}"
            lines[label] = line
    return lines


def assert_every_check_passed(result: subprocess.CompletedProcess) -> None:
    report = f"stdout:\n{result.stdout}\nstderr:\n{result.stderr[-3000:]}"
    lines = check_lines(result.stdout)
    assert sorted(lines) == sorted(c.label for c in CHECKS), report
    assert all(line.startswith("PASS ") for line in lines.values()), report
    assert result.returncode == 0, report
    assert result.stdout.splitlines()[-1].startswith("PASSED "), report


# -- ROS domains and arguments (no DDS) -----------------------------------------------------------
def test_candidate_domains_are_valid_spread_by_pid_and_avoid_the_users_domain():
    n_valid = sum(hi - lo + 1 for lo, hi in VALID_DOMAIN_RANGES)
    for avoid in (0, 7, 230):
        domains = candidate_domains(4242, avoid)
        assert all(valid_domain(d) for d in domains)
        assert avoid not in domains and 0 not in domains
        assert len(set(domains)) == len(domains) == n_valid - (1 if avoid == 0 else 2)
        assert any(d >= 215 for d in domains)  # the upper range is used too
    firsts = {candidate_domains(pid, 0)[0] for pid in range(1000, 1020)}
    assert len(firsts) == 20, "parallel checks must start at different domains"
    # Successive sessions of one check start elsewhere, and every one is still a candidate.
    assert candidate_domains(4242, 0, 1)[0] != candidate_domains(4242, 0, 0)[0]
    assert sorted(candidate_domains(4242, 0, 1)) == sorted(candidate_domains(4242, 0, 0))
    assert not valid_domain(102) and not valid_domain(233) and valid_domain(215)
    assert user_domain({"ROS_DOMAIN_ID": "42"}) == 42 and user_domain({}) == 0


def test_help_returns_at_once_and_documents_every_option_with_its_default():
    seconds = []
    for _ in range(3):  # the fastest of three: the machine may be busy with other work
        t0 = time.monotonic()
        result = run_kit("--help", timeout_s=30.0)
        seconds.append(time.monotonic() - t0)
        assert result.returncode == 0, result.stderr
    assert min(seconds) < 1.0, f"--help took {seconds} s"
    help_text = " ".join(result.stdout.split())
    options = [a for a in build_parser()._actions if a.option_strings != ["-h", "--help"]]
    assert len(options) >= 15
    for action in options:
        assert action.option_strings[-1] in help_text
        assert "default" in action.help, f"{action.option_strings[-1]}: no default in its help"
    assert "exit status: 0" in help_text and "1 a check failed" in help_text
    assert "2 bad arguments" in help_text


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (("--package", "no_such_pkg", "--executable", "x"), "'no_such_pkg'"),
        (("--package", "hybrid_mt_sim", "--executable", "no_such_exe"), "'no_such_exe'"),
        (("--package", "hybrid_mt_sim", "--executable", "pci8134_sim", "--check", "nope"), "nope"),
    ],
)
def test_a_missing_package_executable_or_check_is_one_line_and_exit_status_2(args, named):
    result = run_kit(*args, timeout_s=60.0)
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_bad_option_values_are_exit_status_2():
    exe = ("--package", "hybrid_mt_sim", "--executable", "pci8134_sim")
    for extra, named in [
        (("--domain", "150"), "150"),
        (("--machine-file", "/no/such/machine.yaml"), "/no/such/machine.yaml"),
        (("-p", "max_command"), "NAME:=VALUE"),
    ]:
        result = run_kit(*exe, *extra, timeout_s=30.0)
        assert result.returncode == 2, result
        assert named in result.stderr.strip().splitlines()[-1], result.stderr
    result = run_kit("--executable", "pci8134_sim", timeout_s=30.0)
    assert result.returncode == 2 and "--package" in result.stderr


def test_a_domain_held_by_another_check_is_refused():
    domain = lock = None
    for domain in candidate_domains(os.getpid(), user_domain(), 7):
        lock = lock_domain(domain)
        if lock is not None:
            break
    assert lock is not None
    try:
        result = run_kit(
            "--package", "hybrid_mt_sim", "--executable", "pci8134_sim", "--domain", domain,
            timeout_s=60.0,
        )  # fmt: skip
    finally:
        lock.close()
    assert result.returncode == 2, result
    assert f"--domain {domain}" in result.stderr.strip().splitlines()[-1], result.stderr


# -- the shipped driver ---------------------------------------------------------------------------
def _start_mm(trajectory: str) -> list[float]:
    geometry = PlatformGeometry()
    legs, base = start_axes(trajectory, geometry.home_pose(), (0.0, 0.0), geometry)
    return [float(v) for v in np.concatenate([legs, base])]


@pytest.mark.graph
def test_the_sim_driver_passes_every_check(tmp_path):
    result = run_kit(
        "--package", "hybrid_mt_sim", "--executable", "pci8134_sim",
        "-p", "start_trajectory:=one", "--expect-card-cycle-s", "0.05",
        "--expect-start-mm", *map(repr, _start_mm("one")), "--log-dir", tmp_path,
    )  # fmt: skip
    assert_every_check_passed(result)


# -- an external driver package -------------------------------------------------------------------
EXT_DRIVER = '''\
"""An external card driver: hybrid_mt_sim's simulated card with an ideal card (IdealCardSim),
under a package of its own, as a third party would build on the public driver classes."""

from hybrid_mt_control.graph_interface import run_node
from hybrid_mt_sim.ideal_card_node import IdealCardSim


class ExtDriver(IdealCardSim):
    pass


def main(args=None):
    run_node(ExtDriver, args)
'''

EXT_BROKEN = '''\
"""A broken card driver: the simulated card, but it takes any finite command, however far
beyond max_command (the contract: rejected as a whole)."""

import math

from hybrid_mt_control.graph_interface import run_node
from hybrid_mt_control.validation import validate_axis_command
from hybrid_mt_sim.pci8134_sim_node import Pci8134Sim


class IgnoresMaxCommand(Pci8134Sim):
    def validate(self, msg):
        return validate_axis_command(msg.leg_command, msg.base_command, math.inf)


def main(args=None):
    run_node(IgnoresMaxCommand, args)
'''


def write_external_package(src: Path) -> None:
    pkg = src / "ext_pkg"
    (pkg / "ext_pkg").mkdir(parents=True)
    (pkg / "resource").mkdir()
    (pkg / "resource" / "ext_pkg").write_text("")
    (pkg / "ext_pkg" / "__init__.py").write_text("")
    (pkg / "ext_pkg" / "ext_driver.py").write_text(EXT_DRIVER)
    (pkg / "ext_pkg" / "ext_broken.py").write_text(EXT_BROKEN)
    (pkg / "package.xml").write_text(
        textwrap.dedent(
            """\
            <?xml version="1.0"?>
            <package format="3">
              <name>ext_pkg</name>
              <version>0.0.1</version>
              <description>An external card driver (conformance kit test)</description>
              <maintainer email="nobody@example.invalid">nobody</maintainer>
              <license>Apache-2.0</license>
              <exec_depend>rclpy</exec_depend>
              <exec_depend>hybrid_mt_control</exec_depend>
              <exec_depend>hybrid_mt_sim</exec_depend>
              <export>
                <build_type>ament_python</build_type>
              </export>
            </package>
            """
        )
    )
    (pkg / "setup.cfg").write_text(
        "[develop]\nscript_dir=$base/lib/ext_pkg\n[install]\ninstall_scripts=$base/lib/ext_pkg\n"
    )
    (pkg / "setup.py").write_text(
        textwrap.dedent(
            """\
            from setuptools import setup

            setup(
                name="ext_pkg",
                version="0.0.1",
                packages=["ext_pkg"],
                data_files=[
                    ("share/ament_index/resource_index/packages", ["resource/ext_pkg"]),
                    ("share/ext_pkg", ["package.xml"]),
                ],
                install_requires=["setuptools"],
                entry_points={
                    "console_scripts": [
                        "ext_driver = ext_pkg.ext_driver:main",
                        "ext_broken = ext_pkg.ext_broken:main",
                    ]
                },
            )
            """
        )
    )


@pytest.fixture(scope="module")
def external_install(tmp_path_factory) -> Path:
    """ext_pkg built with colcon into a temporary install, in tools/build_workspace.sh's
    environment; shared by the tests of this module (one build)."""
    ws = tmp_path_factory.mktemp("ext_ws")
    write_external_package(ws / "src")
    env = dict(os.environ)
    env.update(
        PATH=f"{VENV / 'bin'}:{env['PATH']}",
        CMAKE_PREFIX_PATH=str(VENV),
        AMENT_PREFIX_PATH=str(VENV),
    )
    env.pop("COLCON_PREFIX_PATH", None)
    build = subprocess.run(
        [
            str(VENV / "bin" / "colcon"),
            "--log-base", str(ws / "log"),
            "build",
            "--base-paths", str(ws / "src"),
            "--build-base", str(ws / "build"),
            "--install-base", str(ws / "install"),
            "--event-handlers", "console_direct-",
        ],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, f"{build.stdout}\n{build.stderr}"
    for exe in ("ext_driver", "ext_broken"):
        assert os.access(ws / "install" / "ext_pkg" / "lib" / "ext_pkg" / exe, os.X_OK)
    return ws / "install"


def sourced(install: Path) -> tuple[str, ...]:
    """A command prefix that runs the rest in a shell that sourced ``install`` (as a user would
    before ``ros2 run``)."""
    return ("bash", "-c", 'source "$0/local_setup.bash" && exec "$@"', str(install))


def test_without_its_install_sourced_the_external_package_is_unknown(external_install):
    result = run_kit("--package", "ext_pkg", "--executable", "ext_driver", timeout_s=60.0)
    assert result.returncode == 2 and "'ext_pkg'" in result.stderr, result


@pytest.mark.graph
def test_an_external_driver_package_passes_every_check(external_install, tmp_path):
    result = run_kit(
        "--package", "ext_pkg", "--executable", "ext_driver",
        "--expect-card-cycle-s", "0.02",  # the ideal card: card cycle = control period
        "--expect-start-mm", *map(repr, _start_mm("three")),  # the sim's default start
        "--log-dir", tmp_path,
        prefix_command=sourced(external_install),
    )  # fmt: skip
    assert f"ext_pkg/ext_driver ({external_install}" in result.stdout.splitlines()[0], result
    assert_every_check_passed(result)


@pytest.mark.graph
def test_a_driver_that_ignores_max_command_fails_the_rejection_check(external_install, tmp_path):
    # An explicit --domain: a free one found as the kit finds them (held only while looking).
    for domain in candidate_domains(os.getpid(), user_domain(), 11):
        lock = lock_domain(domain)
        if lock is not None:
            lock.close()
            break
    result = run_kit(
        "--package", "ext_pkg", "--executable", "ext_broken", "--clock-mode", "lockstep",
        "--domain", domain, "--log-dir", tmp_path,
        prefix_command=sourced(external_install),
    )  # fmt: skip
    report = f"stdout:\n{result.stdout}\nstderr:\n{result.stderr[-3000:]}"
    assert result.returncode == 1, report
    lines = check_lines(result.stdout)
    assert sorted(lines) == sorted(c.label for c in CHECKS if c.mode == "lockstep"), report
    line = lines[REJECTION_CHECK]
    assert line.startswith(f"FAIL {REJECTION_CHECK}: the driver advanced"), report
    # The first command the driver should have refused and took: leg_6 over max_command.
    assert "on a command with leg_6 = " in line and "to be rejected" in line, report
    assert lines["lockstep/declares_the_contract_parameters"].startswith("PASS"), report
    assert f"lockstep driver: ROS domain {domain}," in result.stdout, report
    assert result.stdout.splitlines()[-1].startswith("FAILED ext_pkg/ext_broken:"), report


# -- selecting the driver by launch argument ------------------------------------------------------
@pytest.mark.graph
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
