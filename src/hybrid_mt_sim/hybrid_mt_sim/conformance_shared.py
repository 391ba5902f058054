"""The conformance checks shared by both clock modes: the readings' format, the endpoints' QoS,
the contract parameters."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from hybrid_mt_control import graph_interface as gi
from hybrid_mt_sim.conformance import (
    DriverSession,
    Reading,
)


def _assert_counts_equal(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    assert np.array_equal(actual, expected), (
        f"{what}: counts {actual.tolist()} != {expected.tolist()}"
    )


def check_joint_states_format(session: DriverSession, readings: Sequence[Reading]) -> None:
    """Names and order, one position per joint, metres as whole scale counts."""
    assert readings, "no joint_states received"
    res = session.resolution_m
    n_joints = len(gi.JOINT_NAMES)
    for r in readings:
        assert r.names == tuple(gi.JOINT_NAMES), f"joint names {r.names} != {gi.JOINT_NAMES}"
        assert len(r.positions) == n_joints, f"{len(r.positions)} positions, not {n_joints}"
        assert r.n_velocity in (0, n_joints) and r.n_effort in (0, n_joints), (
            f"{r.n_velocity} velocities and {r.n_effort} efforts: 0 or {n_joints} each"
        )
        assert all(math.isfinite(p) for p in r.positions), f"positions {r.positions}"
        quotient = np.asarray(r.positions) / res
        assert np.all(np.abs(quotient - np.rint(quotient)) < 1e-6), (
            f"positions {r.positions} are not whole multiples of {res} m"
        )
        # Metres, not millimetres: the legs are a few hundred mm long, the base within a metre.
        legs = np.asarray(r.positions[:6])
        assert np.all((legs > 0.05) & (legs < 2.0)), (
            f"leg lengths {legs.tolist()} m are not plausible metres"
        )
        assert np.all(np.abs(r.positions[6:]) < 2.0), f"base positions {r.positions[6:]} m"


def check_endpoint_qos(session: DriverSession) -> None:
    """Publisher and subscription QoS of the driver as graph_interface defines them."""
    node = session.probe.node
    pubs = node.get_publishers_info_by_topic(gi.TOPIC_JOINT_STATES)
    assert len(pubs) == 1, f"{len(pubs)} publishers of {gi.TOPIC_JOINT_STATES}, not 1"
    (pub,) = pubs
    assert pub.topic_type == "sensor_msgs/msg/JointState", f"readings are {pub.topic_type}"
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE, "readings not RELIABLE"
    assert pub.qos_profile.durability == gi.STREAM_QOS.durability, (
        f"readings durability {pub.qos_profile.durability}, not {gi.STREAM_QOS.durability}"
    )
    subs = [
        s
        for s in node.get_subscriptions_info_by_topic(gi.TOPIC_AXIS_COMMAND)
        if s.node_name != node.get_name()
    ]
    assert len(subs) == 1, (
        f"expected the driver's one {gi.TOPIC_AXIS_COMMAND} subscription, got {len(subs)}"
    )
    assert subs[0].topic_type == "hybrid_mt_msgs/msg/AxisCommand", (
        f"{gi.TOPIC_AXIS_COMMAND} subscribed as {subs[0].topic_type}"
    )
    assert subs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE, (
        "command subscription not RELIABLE"
    )
    # The driver must not act on commands left over from before it started.
    assert subs[0].qos_profile.durability == DurabilityPolicy.VOLATILE, (
        "command subscription not VOLATILE"
    )
    diag = node.get_publishers_info_by_topic("/diagnostics")
    assert diag and diag[0].topic_type == "diagnostic_msgs/msg/DiagnosticArray", (
        "no DiagnosticArray publisher on /diagnostics"
    )
    # Both a loop subscriber and an observer receive the readings.
    assert session.probe.readings, "a LOOP_QOS subscriber received no readings"
    assert session.probe.observed, "an OBSERVER_QOS subscriber received no readings"


def check_parameters(session: DriverSession) -> None:
    p = session.params
    assert p["clock_mode"] == session.clock_mode, (
        f"clock_mode reads {p['clock_mode']!r}, started with {session.clock_mode!r}"
    )
    for name in ("control_period_s", "card_cycle_s", "scale_resolution_mm", "max_command"):
        assert isinstance(p[name], float) and p[name] > 0.0, (
            f"{name} = {p[name]!r}: must be a positive double"
        )
    assert isinstance(p["start_trajectory"], str), (
        f"start_trajectory = {p['start_trajectory']!r}: must be a string"
    )
    expected = session.spec.expect_card_cycle_s
    if expected is not None:
        assert abs(p["card_cycle_s"] - expected) <= 1e-12, (
            f"card_cycle_s = {p['card_cycle_s']!r}, expected {expected!r}"
        )


def check_declares_the_contract_parameters(session: DriverSession) -> None:
    check_parameters(session)


def _signs(values) -> np.ndarray:
    return np.sign(np.asarray(values, dtype=float))


#: A test pattern of axis commands: both signs, distinct leg magnitudes (reveals a permutation).
LEG_PATTERN = (20.0, 40.0, 60.0, -20.0, -40.0, -60.0)
BASE_PATTERN = (50.0, -50.0)
