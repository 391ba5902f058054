"""Fixtures for tests that start real ROS 2 processes talking over Fast DDS.

Each test gets its own ROS_DOMAIN_ID and localhost-only discovery, so parallel runs and
other sessions on the machine never see each other's traffic.
"""

import fcntl
import itertools
import json
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest

PROGRAMS = Path(__file__).parent / "programs"
_domain_counter = itertools.count()


def _lock_free_domain():
    """(domain id, lock handle): a ROS domain in 1..100 that no other test process holds.

    Two graphs in one domain hear each other, so a domain is taken with an exclusive lock file
    (the same files hybrid_mt_sim.check_card_driver uses) for as long as the test runs; the search
    starts at a pid-dependent place so parallel pytest sessions spread out.
    """
    first = os.getpid() * 7 + next(_domain_counter)
    for k in range(100):
        domain_id = 1 + (first + k) % 100
        handle = open(f"/tmp/hmt-ros-domain-{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain_id, handle
        except OSError:
            handle.close()
    raise RuntimeError("no free ROS domain in 1..100")


def _isolated_env():
    """(environment for child processes: the current one plus an isolated ROS domain, lock)."""
    domain_id, lock = _lock_free_domain()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.pop("ROS_STATIC_PEERS", None)
    return env, lock


@pytest.fixture
def ros_env():
    """Environment for child processes: the current one plus an isolated ROS domain."""
    env, lock = _isolated_env()
    yield env
    lock.close()


@pytest.fixture(scope="module")
def module_ros_env():
    """As ros_env, one domain for a whole test module (its tests must not start graphs that
    outlive them)."""
    env, lock = _isolated_env()
    yield env
    lock.close()


@pytest.fixture
def second_domain(ros_env):
    """Another isolated ROS domain id, beside ros_env's, for a second graph in the same test."""
    domain_id, lock = _lock_free_domain()
    yield domain_id
    lock.close()


@pytest.fixture
def isolated_domain(ros_env, monkeypatch):
    """The test process joins the same isolated domain as the processes it starts."""
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    return ros_env


class Peer:
    """A test program in its own process; its stdout carries one JSON object per line."""

    def __init__(self, program: str, args, env):
        self.process = subprocess.Popen(
            [sys.executable, str(PROGRAMS / program), *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )

    def finish(self, timeout_s: float = 60.0):
        """Wait for the program to exit and return (returncode, [json records], stderr)."""
        try:
            out, err = self.process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, err = self.process.communicate()
            raise AssertionError(f"peer timed out; stderr:\n{err}")
        records = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
        return self.process.returncode, records, err

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.communicate()


class StreamObserver:
    """test/programs/startup_observer.py in its own process: counts what reaches the graph's
    streams since it started (``counts()`` asks; closing its stdin ends it)."""

    def __init__(self, env):
        self.process = subprocess.Popen(
            [sys.executable, str(PROGRAMS / "startup_observer.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert json.loads(self._line()) == {"ready": True}

    def _line(self) -> str:
        ready, _, _ = select.select([self.process.stdout], [], [], 60.0)
        assert ready and self.process.poll() is None, "the observer did not answer"
        return self.process.stdout.readline()

    def counts(self) -> dict:
        """topic -> messages received so far (after a short wait for any still in flight)."""
        self.process.stdin.write("count\n")
        self.process.stdin.flush()
        return json.loads(self._line())["counts"]

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.communicate()


@pytest.fixture(scope="module")
def module_observer(module_ros_env):
    """A StreamObserver in module_ros_env's domain, for a whole test module."""
    watcher = StreamObserver(module_ros_env)
    yield watcher
    watcher.kill()


@pytest.fixture
def observer(ros_env):
    """An independent observer of the graph's streams in ros_env's domain (StreamObserver)."""
    watcher = StreamObserver(ros_env)
    yield watcher
    watcher.kill()


@pytest.fixture
def start_peer(ros_env):
    peers = []

    def start(program: str, *args):
        peer = Peer(program, args, ros_env)
        peers.append(peer)
        return peer

    yield start
    for peer in peers:
        peer.kill()


@pytest.fixture
def machine_variant(tmp_path):
    """``machine_variant(*(old, new))``: the default machine file with each text replaced,
    written under tmp_path; returns (the file to give the graph, its MachineConfig for the
    simulator)."""
    from hybrid_mt_control.machine import MachineConfig

    def write(*replacements):
        text = Path(MachineConfig.load().source).read_text()
        for old, new in replacements:
            assert old in text, old  # a replacement that misses would test the default machine
            text = text.replace(old, new)
        path = tmp_path / "machine.yaml"
        path.write_text(text)
        return path, MachineConfig.load(path)

    return write
