"""run_graph.sh (nodes started one by one with `ros2 run`) starts the same graph as the launch
file: the same node names and, on every node, the same parameters with the same values and types.

There is no `ros2` command here, so a stand-in written to tmp_path does what ros2run does: the
package prefix from the ament index, then lib/<package>/<executable> run as its child, waiting
through a SIGINT for the child to end (so the script must signal the child as well). The script
runs in one isolated ROS domain, the runner (which executes the launch file) with the same
arguments in another; an observer in each domain reads every node's parameters over the
rcl_interfaces services, as `ros2 param dump` does.
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from hybrid_mt_bringup.runner import default_launch_file, parse_launch

PROGRAMS = Path(__file__).parent / "programs"

pytestmark = pytest.mark.graph

SHARE = Path(get_package_share_directory("hybrid_mt_bringup"))
SCRIPT = SHARE / "scripts" / "run_graph.sh"
OBSERVER = "hmt_parameter_observer"


class Observer:
    """A plain rclpy node in one domain that reads the graph's node names and parameters."""

    def __init__(self, domain_id: int):
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = Node(f"{OBSERVER}_{domain_id}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def node_names(self) -> set[str]:
        return {
            f"{ns.rstrip('/')}/{name}"
            for name, ns in self.node.get_node_names_and_namespaces()
            if not name.startswith(OBSERVER)
        }

    def call(self, service: str, kind, request, timeout_s: float = 30.0):
        client = self.node.create_client(kind, service)
        try:
            assert client.wait_for_service(timeout_sec=timeout_s), f"{service} not available"
            # Retried: Fast DDS can match the request path before the response path and drop
            # the first answer (as test_graph_lockstep's parameter probe notes).
            for _ in range(6):
                future = client.call_async(request)
                self.executor.spin_until_future_complete(future, timeout_sec=5.0)
                if future.done():
                    return future.result()
            raise AssertionError(f"{service}: no answer")
        finally:
            self.node.destroy_client(client)

    def parameters(self, node: str) -> dict:
        """name -> (ParameterType, value) of every parameter of ``node``."""
        listed = self.call(
            f"{node}/list_parameters", ListParameters, ListParameters.Request(depth=0)
        )
        names = sorted(listed.result.names)
        got = self.call(
            f"{node}/get_parameters", GetParameters, GetParameters.Request(names=names)
        )
        out = {}
        for name, value in zip(names, got.values):
            python = parameter_value_to_python(value)
            if not isinstance(python, (str, bool, int, float, type(None))):
                python = list(python)  # an array
            out[name] = (value.type, python)
        return out

    def snapshot(self, expected_nodes: set[str], timeout_s: float) -> tuple[set[str], dict]:
        """(node names, {node: parameters}) once every expected node is seen and a second
        reading of all parameters a second later is the same (parameter services come up
        before a node has declared all its parameters)."""
        deadline = time.monotonic() + timeout_s
        while not expected_nodes <= self.node_names():
            assert time.monotonic() < deadline, f"nodes seen: {sorted(self.node_names())}"
            self.executor.spin_once(timeout_sec=0.2)
        previous = None
        while True:
            names = self.node_names()
            current = {node: self.parameters(node) for node in sorted(names)}
            if current == previous:
                return names, current
            assert time.monotonic() < deadline, "parameters still changing"
            previous = current
            self.executor.spin_once(timeout_sec=1.0)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop(process: subprocess.Popen, timeout_s: float = 30.0) -> int | str:
    """SIGINT, then the exit code; a process group still running after ``timeout_s`` is
    killed and reported as such."""
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        return f"still running {timeout_s} s after SIGINT"


def logs(tmp_path: Path) -> str:
    """The ends of both graphs' logs, for a failure message."""
    files = [tmp_path / "script.log", tmp_path / "runner.log"]
    files += sorted((tmp_path / "runner_logs").glob("*.log"))
    return "\n".join(f"--- {f.name}\n{f.read_text()[-1500:]}" for f in files if f.exists())


def leftover(session: int) -> list[str]:
    """Processes still in a session (the script's nodes and their `ros2 run`), killed: a
    failing test leaves none behind."""
    out = subprocess.run(["pgrep", "-a", "-s", str(session)], capture_output=True, text=True)
    lines = out.stdout.splitlines()
    for line in lines:
        try:
            os.kill(int(line.split()[0]), signal.SIGKILL)
        except ProcessLookupError:
            pass
    return lines


@pytest.mark.parametrize(
    "arguments, script_only",
    [
        ({}, {}),
        (
            {
                "trajectory": "one",
                "allocation_strategy": "exact",
                "clock_mode": "realtime",
                "allocation_seed": "7",
                "record": "true",
            },
            {},
        ),
        # The script composes the loop (the allocation service in its own process), the runner
        # does not: every node has the same parameters either way.
        (
            {"control_level": "CCS", "allocation_seed": "5", "realtime_priority": "0"},
            {"composed": "true", "composed_exclude": "mu_allocator"},
        ),
    ],
    ids=["defaults", "realtime-recorded", "script-composed"],
)
def test_script_starts_the_launch_files_graph(
    arguments, script_only, ros_env, second_domain, tmp_path
):
    script_bag, runner_bag = tmp_path / "bag_script", tmp_path / "bag_runner"
    recorded = arguments.get("record") == "true"

    def items(bag: Path, extra: dict) -> list[str]:
        if recorded:
            extra = {**extra, "bag_path": str(bag)}
        both = {**arguments, **extra, "lockstep_autostart": "false"}
        return [f"{k}:={v}" for k, v in both.items()]

    script_env = dict(ros_env, PATH=f"{PROGRAMS / 'bin'}{os.pathsep}{ros_env['PATH']}")
    runner_env = dict(ros_env, ROS_DOMAIN_ID=str(second_domain))
    _, specs = parse_launch(default_launch_file(), {**arguments, "lockstep_autostart": "false"})
    expected = {f"/{spec.name}" for spec in specs}
    assert ("/recorder" in expected) == recorded  # the launch file's record condition

    script_log = open(tmp_path / "script.log", "w")
    runner_log = open(tmp_path / "runner.log", "w")
    script = subprocess.Popen(
        ["bash", str(SCRIPT), *items(script_bag, script_only)],
        env=script_env,
        stdout=script_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    runner = subprocess.Popen(
        [sys.executable, "-m", "hybrid_mt_bringup.runner", *items(runner_bag, {})]
        + ["--log-dir", str(tmp_path / "runner_logs")],
        env=runner_env,
        stdout=runner_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    observers = []
    try:
        observers = [Observer(int(ros_env["ROS_DOMAIN_ID"])), Observer(second_domain)]
        (script_nodes, script_params), (runner_nodes, runner_params) = (
            observer.snapshot(expected, timeout_s=60.0) for observer in observers
        )
        assert script.poll() is None and runner.poll() is None, logs(tmp_path)
    except AssertionError as error:
        raise AssertionError(f"{error}\n{logs(tmp_path)}") from None
    finally:
        for observer in observers:
            observer.close()
        codes = {"script": stop(script), "runner": stop(runner)}
    # SIGINT to the script stopped every node it started, and `ros2 run` too.
    left = leftover(script.pid) + leftover(runner.pid)
    assert not left, "\n".join(left)
    assert codes == {"script": 0, "runner": 0}, f"{codes}\n{logs(tmp_path)}"

    assert script_nodes == runner_nodes == expected
    if script_only.get("composed") == "true":  # the composed process and the excluded service
        assert "run_graph: started 2 processes" in (tmp_path / "script.log").read_text()
    if recorded:  # each graph writes its own bag (a bag path must not exist)
        assert script_params["/recorder"].pop("output")[1] == str(script_bag)
        assert runner_params["/recorder"].pop("output")[1] == str(runner_bag)
        assert script_bag.is_dir() and runner_bag.is_dir()
    for node in sorted(expected):
        script_node, runner_node = script_params[node], runner_params[node]
        differ = {
            name: (script_node.get(name, "missing"), runner_node.get(name, "missing"))
            for name in sorted(set(script_node) | set(runner_node))
            if script_node.get(name) != runner_node.get(name)
        }
        assert not differ, f"{node}: (script, launch file) {differ}"
    machine = str(Path(get_package_share_directory("hybrid_mt_control")) / "config/machine.yaml")
    for node in expected - {"/recorder"}:
        assert script_params[node]["machine_file"][1] == machine, node


def launch_arguments() -> list[dict]:
    document = yaml.safe_load(default_launch_file().read_text())
    return [entry["arg"] for entry in document["launch"] if "arg" in entry]


def test_help_lists_the_launch_files_arguments_and_defaults():
    started = time.monotonic()
    done = subprocess.run(["bash", str(SCRIPT), "--help"], capture_output=True, text=True)
    elapsed_s = time.monotonic() - started
    assert done.returncode == 0 and elapsed_s < 1.0, (done, elapsed_s)
    listed = re.findall(r"^  (\w+):=(.*)$", done.stdout, re.MULTILINE)
    assert listed == [(a["name"], str(a.get("default", ""))) for a in launch_arguments()]


@pytest.mark.parametrize(
    "items, names",
    [
        (["colour:=red"], "colour"),
        (["three"], "three"),
        (["gains_file:=/nonexistent/gains.yaml"], "gains_file"),
        (["machine_file:=/nonexistent/machine.yaml"], "machine_file"),
        (["trajectory:=/nonexistent/path.csv"], "trajectory"),
        (["driver_executable:=no_such_driver"], "no_such_driver"),
    ],
)
def test_a_bad_argument_is_refused_in_one_line(items, names, tmp_path):
    done = subprocess.run(["bash", str(SCRIPT), *items], capture_output=True, text=True)
    assert done.returncode == 2, done
    assert len(done.stderr.splitlines()) == 1 and names in done.stderr, done.stderr


def test_a_csv_trajectory_without_gains_file_takes_the_general_set(tmp_path):
    csv = tmp_path / "path.csv"
    csv.write_text("t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n0,0,0,0,0,0,0\n")
    # Not refused for its gains: the next check (the machine file, here missing) is the one.
    done = subprocess.run(
        ["bash", str(SCRIPT), f"trajectory:={csv}", "machine_file:=/nonexistent/machine.yaml"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2, done
    assert len(done.stderr.splitlines()) == 1 and "machine_file:=" in done.stderr, done.stderr
    # Where the general set is missing, its path is what the refusal names.
    share = tmp_path / "prefix" / "share"
    (share / "ament_index/resource_index/packages").mkdir(parents=True)
    (share / "ament_index/resource_index/packages/hybrid_mt_bringup").write_text("")
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{tmp_path / 'prefix'}")
    machine = Path(get_package_share_directory("hybrid_mt_control")) / "config/machine.yaml"
    done = subprocess.run(
        ["bash", str(SCRIPT), f"trajectory:={csv}", f"machine_file:={machine}"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert done.returncode == 2, done
    general = share / "hybrid_mt_bringup/config/gains_general.yaml"
    assert f"gains_file:='{general}': no such gains file" in done.stderr, done.stderr


def test_a_value_outside_the_launch_files_choices_is_refused():
    with_choices = [a for a in launch_arguments() if a.get("choice")]
    assert with_choices  # control_level, allocation_strategy, clock_mode, the booleans
    for argument in with_choices:
        done = subprocess.run(
            ["bash", str(SCRIPT), f"{argument['name']}:=bogus"], capture_output=True, text=True
        )
        assert done.returncode == 2 and argument["name"] in done.stderr, (argument, done)
