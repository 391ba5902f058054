"""Every node started with no parameters at all enforces exactly the limits of machine.yaml, and
no parameter can loosen them: a looser value is refused at start (one line, exit 2) and at run
time. The nodes are real processes, started as `ros2 run` starts them; the observer is plain
rclpy parameter clients."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from ament_index_python.packages import get_package_prefix
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from hybrid_mt_control.machine import MachineConfig

UNCERTIFIED = Path(__file__).parent / "fixtures" / "gains_three_2884bd6.yaml"

pytestmark = pytest.mark.graph
MACHINE = MachineConfig.load()

#: node -> (package, {parameter: (machine value, tighter value, looser value)})
LIMITS = {
    "ik_splitter": (
        "hybrid_mt_control",
        {
            "max_leg_command": (MACHINE.max_leg_command, 150.0, MACHINE.max_leg_command * 1.5),
            "max_base_command": (MACHINE.max_base_command, 300.0, MACHINE.max_base_command * 1.5),
        },
    ),
    "pci8134_sim": (
        "hybrid_mt_sim",
        {
            "max_command": (MACHINE.max_card_command, 500.0, MACHINE.max_card_command * 10),
            "base_travel_mm": (MACHINE.base_travel_mm, 50.0, MACHINE.base_travel_mm + 1.0),
            "soft_limit_margin_mm": (
                MACHINE.soft_limit_margin_mm,
                1.0,
                MACHINE.soft_limit_margin_mm / 2,
            ),
            "command_timeout_s": (MACHINE.command_timeout_s, 0.1, 0.0),
        },
    ),
    "ccpm_controller": (
        "hybrid_mt_control",
        {
            "max_following_error_mm": (
                MACHINE.max_following_error_mm,
                5.0,
                MACHINE.max_following_error_mm * 5,
            ),
            "max_following_error_rad": (MACHINE.max_following_error_rad, 0.05, 0.0),
            "feedback_timeout_periods": (MACHINE.feedback_timeout_periods, 2, 10),
            "reference_timeout_periods": (MACHINE.reference_timeout_periods, 2, 10),
        },
    ),
}
#: Values every node must take from the machine file as well (not limits).
SHARED = {
    "pci8134_sim": {
        "control_period_s": MACHINE.control_period_s,
        "card_cycle_s": MACHINE.card_cycle_s,
        "scale_resolution_mm": MACHINE.scale_resolution_mm,
        "command_wait_s": MACHINE.command_wait_s,
    },
    "ccpm_controller": {
        "control_period_s": MACHINE.control_period_s,
        "scale_resolution_mm": MACHINE.scale_resolution_mm,
    },
    "trajectory_generator": {"control_period_s": MACHINE.control_period_s},
}
PACKAGES = {
    "ik_splitter": "hybrid_mt_control",
    "pci8134_sim": "hybrid_mt_sim",
    "ccpm_controller": "hybrid_mt_control",
    "trajectory_generator": "hybrid_mt_control",
    "mu_allocator": "hybrid_mt_ga",
}


def executable(node: str) -> Path:
    package = PACKAGES[node]
    return Path(get_package_prefix(package)) / "lib" / package / node


def ros_run(node: str, env, *parameters: str) -> subprocess.Popen:
    """`ros2 run <package> <node> [--ros-args -p ...]`: no parameter file."""
    args = [sys.executable, str(executable(node))]
    if parameters:
        args += ["--ros-args"] + [a for p in parameters for a in ("-p", p)]
    return subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _value(v) -> ParameterValue:
    if isinstance(v, list):
        return ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(x) for x in v]
        )
    if isinstance(v, int) and not isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v))


class ParameterProbe(Node):
    def __init__(self):
        super().__init__("hmt_machine_limits_probe")

    def call(self, node: str, service, kind, request, timeout_s: float = 20.0):
        client = self.create_client(kind, f"/{node}/{service}")
        try:
            assert client.wait_for_service(timeout_sec=timeout_s), (
                f"/{node}/{service} not available"
            )
            for _ in range(
                3
            ):  # Fast DDS can drop the first answer while the response path matches
                future = client.call_async(request)
                rclpy.spin_until_future_complete(self, future, timeout_sec=timeout_s / 3)
                if future.done():
                    return future.result()
            raise AssertionError(f"/{node}/{service} did not answer")
        finally:
            self.destroy_client(client)

    def get(self, node: str, names) -> dict:
        result = self.call(
            node, "get_parameters", GetParameters, GetParameters.Request(names=list(names))
        )
        return {n: parameter_value_to_python(v) for n, v in zip(names, result.values)}

    def set(self, node: str, name: str, value) -> bool:
        return self.set_result(node, name, value).successful

    def set_atomically(self, node: str, values: dict):
        request = SetParametersAtomically.Request(
            parameters=[ParameterMsg(name=n, value=_value(v)) for n, v in values.items()]
        )
        return self.call(
            node, "set_parameters_atomically", SetParametersAtomically, request
        ).result

    def set_result(self, node: str, name: str, value):
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=_value(value))])
        return self.call(node, "set_parameters", SetParameters, request).results[0]


@pytest.fixture
def probe(isolated_domain):
    rclpy.init(args=[])
    node = ParameterProbe()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def _stop(processes) -> None:
    for process in processes:
        process.terminate()
    for process in processes:
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def test_every_node_started_with_no_parameters_enforces_the_machine_limits(isolated_domain, probe):
    processes = [ros_run(node, isolated_domain) for node in PACKAGES]
    try:
        for node, (_package, limits) in LIMITS.items():
            values = probe.get(node, list(limits) + ["machine_file"])
            assert values["machine_file"] == ""  # the installed machine.yaml
            for name, (machine_value, _tighter, looser) in limits.items():
                assert values[name] == pytest.approx(machine_value), (node, name)
                # A limit never changes under a running machine, looser or not.
                assert not probe.set(node, name, looser), (
                    f"{node} took {name} = {looser} at run time"
                )
        for node, shared in SHARED.items():
            assert probe.get(node, list(shared)) == pytest.approx(shared), node
        for process in processes:
            assert process.poll() is None, process.communicate()[1][-2000:]
    finally:
        _stop(processes)


def test_the_allocator_started_with_no_parameters_runs_the_recommended_ga(isolated_domain, probe):
    """Issue 26: machine.yaml's mu_allocator.profile, recommended, is the node's default; the
    options it runs are allocation.RECOMMENDED_GA_OPTIONS (its start-up line names them)."""
    process = ros_run("mu_allocator", isolated_domain)
    try:
        values = probe.get("mu_allocator", ["profile", "warm_start", "change_weight"])
    finally:
        _stop([process])
    assert values == {
        "profile": MACHINE.allocation_profile,
        "warm_start": False,
        "change_weight": 0.0,
    }
    assert MACHINE.allocation_profile == "recommended"
    log = process.communicate()[1]
    assert "profile recommended (warm start, mu-change penalty w = 1000)" in log, log[-2000:]


def test_the_controllers_gains_kp_included_change_at_run_time_within_their_range(
    isolated_domain, probe
):
    """The gains are not limits: the parameter callback takes kc, ke, kv and kp at run time
    (six values in [0, max_gain]) and refuses a value out of range. Kp defaults to zeros: the
    paper's law."""
    process = ros_run("ccpm_controller", isolated_domain)
    try:
        assert list(probe.get("ccpm_controller", ["kp"])["kp"]) == [0.0] * 6
        # Values the stability certificate accepts one family at a time from the zero defaults,
        # in this order: Kp first (Kc alone, the paper's integral action, does not settle along
        # the path); kv is feed-forward: any value.
        certified = {
            "kp": [5.0] * 6,
            "kc": [0.05, 0.06, 0.07, 0.08, 0.09, 0.1],
            "ke": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
            "kv": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
        }
        for name in ("kp", "kc", "ke", "kv"):
            gains = certified[name]
            assert probe.set("ccpm_controller", name, gains), name
            assert list(probe.get("ccpm_controller", [name])[name]) == gains, name
            assert not probe.set("ccpm_controller", name, [-1.0] + [0.0] * 5), name
            assert not probe.set("ccpm_controller", name, [1e6] * 6), name  # beyond max_gain
            assert list(probe.get("ccpm_controller", [name])[name]) == gains, name
        assert process.poll() is None, process.communicate()[1][-2000:]
    finally:
        _stop([process])


def test_the_controller_refuses_a_gains_change_without_a_stability_certificate(
    isolated_domain, probe
):
    """Issue 25: a set-parameters call that would leave the controller with unproven gains is
    unsuccessful, with the reason (axis and margin), and the old gains stay."""
    process = ros_run("ccpm_controller", isolated_domain)
    try:
        stable = [0.05] * 6
        assert not probe.set("ccpm_controller", "kc", stable)  # integral alone: too slow
        assert probe.set("ccpm_controller", "kp", [5.0] * 6)
        assert probe.set("ccpm_controller", "kc", stable)
        result = probe.set_result("ccpm_controller", "kc", [4.0] * 6)  # integral alone, too high
        assert not result.successful
        assert "no stability certificate" in result.reason and "axis " in result.reason, result
        assert "spectral radius" in result.reason, result.reason
        assert list(probe.get("ccpm_controller", ["kc"])["kc"]) == stable
        # The level is part of the gains the controller runs: US alone is judged too.
        assert probe.set("ccpm_controller", "ke", [100.0] * 6) is False
        # The shipped gains_three.yaml of 2884bd6 (it diverges at 25.6 s on the bench circle),
        # all of it in one atomic change: refused, naming the axis; nothing of it is taken.
        fixture = yaml.safe_load(UNCERTIFIED.read_text())["ccpm_controller"]["ros__parameters"]
        result = probe.set_atomically(
            "ccpm_controller", {k: [float(v) for v in fixture[k]] for k in ("kc", "ke", "kv")}
        )
        assert not result.successful
        assert result.reason.startswith("gains have no stability certificate at CCPM: axis "), (
            result.reason
        )
        values = probe.get("ccpm_controller", ["kc", "ke", "kv"])
        assert list(values["kc"]) == stable and list(values["ke"]) == [0.0] * 6
        assert process.poll() is None, process.communicate()[1][-2000:]
    finally:
        _stop([process])


def test_a_tighter_limit_is_taken_at_start(isolated_domain, probe):
    processes = [
        ros_run(
            node,
            isolated_domain,
            *(f"{name}:={tighter!r}" for name, (_m, tighter, _l) in limits.items()),
        )
        for node, (_package, limits) in LIMITS.items()
    ]
    try:
        for node, (_package, limits) in LIMITS.items():
            values = probe.get(node, list(limits))
            assert values == pytest.approx(
                {n: tighter for n, (_m, tighter, _l) in limits.items()}
            ), node
    finally:
        _stop(processes)


@pytest.mark.parametrize(
    "node, parameter",
    [
        ("ik_splitter", "max_leg_command:=400.0"),
        ("pci8134_sim", "max_command:=5000.0"),
        ("ccpm_controller", "max_following_error_mm:=50.0"),
    ],
)
def test_a_looser_limit_is_refused_at_start_in_one_line(isolated_domain, node, parameter):
    start = time.monotonic()
    process = ros_run(node, isolated_domain, parameter)
    try:
        _out, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        raise AssertionError(f"{node} with {parameter} kept running")
    name = parameter.split(":=")[0]
    lines = [line for line in err.splitlines() if line.strip()]
    assert process.returncode == 2, err[-2000:]
    assert (
        len(lines) == 1 and lines[0].startswith(f"{node}: not started: ") and name in lines[0]
    ), err
    assert time.monotonic() - start < 60


def test_a_bad_machine_file_is_refused_at_start_naming_the_field(isolated_domain, tmp_path):
    text = (
        Path(MACHINE.source).read_text().replace("max_leg_command: 300.0", "max_leg_command: -1.0")
    )
    bad = tmp_path / "machine.yaml"
    bad.write_text(text)
    process = ros_run("ik_splitter", isolated_domain, f"machine_file:={bad}")
    _out, err = process.communicate(timeout=60)
    lines = [line for line in err.splitlines() if line.strip()]
    assert process.returncode == 2 and len(lines) == 1, err[-2000:]
    assert "ik_splitter.ros__parameters.max_leg_command = -1.0 must be > 0.0" in lines[0], lines[0]
