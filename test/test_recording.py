"""Recording the graph into rosbag2 bags (MCAP) and the report made from them.

1. A bag recorded from a live lockstep graph run (launch file, record:=true) holds one message
   per step of every step stream (the graph's lockstep re-sends are left out and counted, against
   an independent observer), stamps strictly increasing, /diagnostics in machine time, and reads
   back field-equal with rosbags and with an independent MCAP reader (mcap, mcap-ros2-support),
   with Jazzy's layout (version 9, ros_distro jazzy, type hashes, offered QoS, channel metadata).
2. The recorder closes its bag completely on SIGINT and on SIGTERM.
3. The report made from bags alone equals the report made from the simulator alone.
4. The report's figures are real PNGs with content.
"""

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from hybrid_mt_bringup import report
from hybrid_mt_bringup.runner import (
    Graph,
    LaunchError,
    NodeSpec,
    default_launch_file,
    parse_launch,
)
from hybrid_mt_control.graph_interface import (
    LATCHED_QOS,
    OBSERVER_QOS,
    STREAM_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_PLATFORM_POSE,
    TOPIC_REFERENCE,
)
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
MCAP_MAGIC = b"\x89MCAP0\r\n"
STREAMS = {
    TOPIC_REFERENCE: TaskSpaceReference,
    TOPIC_MOTION_COMMAND: MotionCommand,
    TOPIC_AXIS_COMMAND: AxisCommand,
    TOPIC_CONTROLLER_STATE: ControllerState,
}


def read_bag(path: Path) -> dict:
    """topic -> [(log time ns, raw CDR bytes)], plus the connections, with rosbags' Reader."""
    from rosbags.rosbag2 import Reader

    out = {"messages": {}, "connections": {}}
    with Reader(path) as reader:
        info = yaml.safe_load((Path(path) / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"
        ]
        out["custom"] = dict(info.get("custom_data") or {})
        for c in reader.connections:
            out["connections"][c.topic] = c
        for conn, stamp, raw in reader.messages():
            out["messages"].setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return out


def read_mcap(path: Path) -> dict:
    """The MCAP file read with the mcap library and decoded by mcap-ros2-support from the schema
    text stored in the file (independent of rosbags and rclpy): messages per topic in file order
    [(log time ns, decoded)], channels, metadata records, header profile."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {"messages": {}, "channels": {}}
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        out["profile"] = reader.get_header().profile
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            out["channels"][channel.topic] = {
                "metadata": dict(channel.metadata),
                "encoding": channel.message_encoding,
                "schema_name": schema.name,
                "schema_encoding": schema.encoding,
            }
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out["messages"].setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def stamp_ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def first_per_stamp(messages: list) -> list:
    """The first message of each header stamp, in order (a re-send repeats its stamp)."""
    seen, out = set(), []
    for msg in messages:
        key = stamp_ns(msg.header.stamp)
        if key not in seen:
            seen.add(key)
            out.append(msg)
    return out


def assert_same_fields(mine, theirs, path: str) -> None:
    """Every field of an rclpy message equals the same field of an independently decoded one."""
    if hasattr(mine, "get_fields_and_field_types"):
        for name in mine.get_fields_and_field_types():
            assert_same_fields(getattr(mine, name), getattr(theirs, name), f"{path}.{name}")
    elif not isinstance(mine, (str, bytes, int, float, bool)) and hasattr(mine, "__len__"):
        mine, theirs = list(mine), list(theirs)
        assert len(mine) == len(theirs), path
        for i, (a, b) in enumerate(zip(mine, theirs)):
            assert_same_fields(a, b, f"{path}[{i}]")
    else:
        assert mine == theirs, (path, mine, theirs)


def test_launch_starts_the_recorder_only_when_asked():
    _, nodes = parse_launch(default_launch_file(), {})
    assert "recorder" not in [n.name for n in nodes]
    for value in ("true", "True", "1"):
        _, nodes = parse_launch(default_launch_file(), {"record": value, "bag_path": "/tmp/x"})
        assert nodes[0].name == "recorder"  # first: subscribed before the graph's first sample
        assert ("output", "/tmp/x") in nodes[0].params
    with pytest.raises(LaunchError):
        parse_launch(default_launch_file(), {"record": "maybe"})


class Observer(Node):
    """Independent counts (and copies) of everything the graph publishes, with OBSERVER_QOS."""

    def __init__(self):
        super().__init__("hmt_test_observer")
        self.messages = {t: [] for t in STREAMS}
        self.counts = {
            t: 0 for t in (*STREAMS, TOPIC_JOINT_STATES, TOPIC_PLATFORM_POSE, TOPIC_PLANNED_PATH)
        }
        self.stamps = {t: [] for t in self.counts}  # header stamps in arrival order, ns
        self.finished = False
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import JointState

        for topic, kind in STREAMS.items():
            self.create_subscription(kind, topic, lambda m, t=topic: self.on(t, m), OBSERVER_QOS)
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, lambda m: self.on(TOPIC_JOINT_STATES, m), OBSERVER_QOS
        )
        self.create_subscription(
            PoseStamped,
            TOPIC_PLATFORM_POSE,
            lambda m: self.on(TOPIC_PLATFORM_POSE, m),
            OBSERVER_QOS,
        )
        self.create_subscription(
            PathMsg, TOPIC_PLANNED_PATH, lambda m: self.on(TOPIC_PLANNED_PATH, m), LATCHED_QOS
        )
        self.publisher_info = {}

    def on(self, topic, msg):
        self.counts[topic] += 1
        self.stamps[topic].append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        if topic in self.messages:
            self.messages[topic].append(msg)
        if topic == TOPIC_CONTROLLER_STATE and msg.mode == ControllerState.MODE_FINISHED:
            self.finished = True


def test_bag_of_a_lockstep_graph_run_holds_one_message_per_step(isolated_domain, tmp_path):
    bag = tmp_path / "bag"
    duration_s = 10.0  # 501 samples: more than the streams' transient-local depth of 100
    _, nodes = parse_launch(
        default_launch_file(),
        {
            "trajectory": "three",
            "allocation_strategy": "exact",
            "record": "true",
            "bag_path": str(bag),
            "lockstep_autostart": "false",
            "gains_file": str(ROOT / "src/hybrid_mt_bringup/config/gains_three.yaml"),
        },
    )
    for node in nodes:
        if node.name == "trajectory_generator":
            node.params.append(("duration_s", repr(duration_s)))
    n = int(round(duration_s / 0.02)) + 1
    assert nodes[0].name == "recorder"
    # The recorder and the observer first, and subscribed, then the rest of the graph: in lockstep
    # the graph does not wait for observers, and on a loaded machine discovery can take longer
    # than the 100 samples a stream keeps for a late joiner.
    recorder = Graph(nodes[:1], env=isolated_domain, log_dir=tmp_path / "logs").start()
    rclpy.init(args=[])
    observer = Observer()
    graph = Graph(nodes[1:], env=isolated_domain, log_dir=tmp_path / "logs")
    codes = {}
    try:
        deadline = time.monotonic() + 30
        while (
            observer.count_subscribers(TOPIC_CONTROLLER_STATE) < 2 and time.monotonic() < deadline
        ):
            rclpy.spin_once(observer, timeout_sec=0.05)  # the observer's and the recorder's
            assert not recorder.dead(), (tmp_path / "logs/recorder.log").read_text()
        graph.start()
        # Start the run (the driver waits for /hmt/start) once every publisher is up and the
        # recorder has had time to match them: nothing can then be published before it listens.
        from std_srvs.srv import Trigger

        start = observer.create_client(Trigger, "/hmt/start")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
            start.service_is_ready() and all(observer.count_publishers(t) > 0 for t in STREAMS)
        ):
            rclpy.spin_once(observer, timeout_sec=0.05)
        settle = time.monotonic()
        while time.monotonic() - settle < 2.5:  # two discovery announcement periods (1 s)
            rclpy.spin_once(observer, timeout_sec=0.05)
        future = start.call_async(Trigger.Request())
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(observer, timeout_sec=0.05)
        deadline = time.monotonic() + 120
        while not observer.finished and time.monotonic() < deadline:
            rclpy.spin_once(observer, timeout_sec=0.05)
            assert not graph.dead(), graph.dead()
        for topic in (*STREAMS, TOPIC_JOINT_STATES, "/clock"):
            observer.publisher_info[topic] = observer.get_publishers_info_by_topic(topic)
        settle = time.monotonic()
        while time.monotonic() - settle < 0.5:
            rclpy.spin_once(observer, timeout_sec=0.02)
    finally:
        # The graph first (the driver re-sends its waiting instant until it stops), then let the
        # observer take the last messages, then the recorder: it drains them too.
        codes.update(graph.stop())
        settle = time.monotonic()
        while time.monotonic() - settle < 0.5:
            rclpy.spin_once(observer, timeout_sec=0.02)
        observer.destroy_node()
        rclpy.try_shutdown()
        codes.update(recorder.stop())
    logs = {p.name: p.read_text()[-1500:] for p in (tmp_path / "logs").glob("*.log")}
    assert observer.finished, logs
    assert codes["recorder"] == 0, logs["recorder.log"]

    # A complete rosbag2 directory as Jazzy's rosbag2 writes it.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    mcap = bag / meta["relative_file_paths"][0]
    data = mcap.read_bytes()
    assert (
        data[:8] == MCAP_MAGIC and data[-8:] == MCAP_MAGIC
    )  # header and footer: closed completely
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    recorded = read_bag(bag)
    sidecar = json.loads((bag / "counts.json").read_text())
    assert sidecar["closed_by"] == "SIGINT" and sidecar["log_clock"] == "sim"
    assert recorded["custom"]["hmt.trajectory"] == "three"
    assert json.loads(recorded["custom"]["hmt.gains"])["kc"][0] > 0

    # One message per step: the lockstep re-sends of a step already recorded are left out and
    # counted (sidecar and the bag's custom data), nothing else is: the observer saw the
    # recorded messages plus the re-sends. No command follows the last sample.
    per_step = {
        TOPIC_REFERENCE: n,
        TOPIC_JOINT_STATES: n,
        TOPIC_CONTROLLER_STATE: n,
        TOPIC_PLATFORM_POSE: n,
        TOPIC_MOTION_COMMAND: n - 1,
        TOPIC_AXIS_COMMAND: n - 1,
        TOPIC_PLANNED_PATH: 1,
    }
    assert set(per_step) == set(observer.counts)
    resent = json.loads(recorded["custom"]["hmt.resent_not_recorded"])
    assert json.loads(recorded["custom"]["hmt.recorded_not_increasing"]) == {}
    for topic, expected in per_step.items():
        assert len(recorded["messages"].get(topic, [])) == expected, (topic, expected)
        assert topics[topic]["message_count"] == expected, topic
        assert sidecar["topics"][topic]["count"] == expected, topic
        assert sidecar["topics"][topic]["resent_not_recorded"] == resent[topic], topic
        assert len(set(observer.stamps[topic])) == expected, topic
        assert observer.counts[topic] == expected + resent[topic], (topic, resent)
    # The driver re-sends its waiting instant every 0.2 s of wall time: a run of 501 steps
    # takes longer than that, so some re-sends reached the recorder and were left out.
    assert resent["/clock"] > 0 and resent[TOPIC_JOINT_STATES] > 0, resent
    steps = [
        deserialize_message(raw, ControllerState).step_index
        for _, raw in recorded["messages"][TOPIC_CONTROLLER_STATE]
    ]
    assert steps == list(range(n))
    axis_steps = [
        deserialize_message(raw, AxisCommand).step_index
        for _, raw in recorded["messages"][TOPIC_AXIS_COMMAND]
    ]
    assert axis_steps == list(range(n - 1))
    # /clock (volatile): from the first instant the recorder saw, every instant up to the last,
    # each once.
    from rosgraph_msgs.msg import Clock

    instants = [
        round((c.clock.sec + c.clock.nanosec * 1e-9) / 0.02)
        for c in (deserialize_message(raw, Clock) for _, raw in recorded["messages"]["/clock"])
    ]
    assert instants == list(range(instants[0], n)) and instants[0] <= 1, instants[:5]
    assert "/diagnostics" in recorded["messages"]

    # Field-equal read-back, message by message, in order (one publisher per topic, reliable):
    # the first copy of each step the observer saw.
    firsts = {topic: first_per_stamp(observer.messages[topic]) for topic in STREAMS}
    for topic, kind in STREAMS.items():
        back = [deserialize_message(raw, kind) for _, raw in recorded["messages"][topic]]
        assert back == firsts[topic], topic
    # The same through rosbags alone, with the definitions stored in the bag.
    store = report.bag_typestore(list(recorded["connections"].values()))
    first, last = firsts[TOPIC_CONTROLLER_STATE][0], firsts[TOPIC_CONTROLLER_STATE][-1]
    for mine, (_, raw) in (
        (first, recorded["messages"][TOPIC_CONTROLLER_STATE][0]),
        (last, recorded["messages"][TOPIC_CONTROLLER_STATE][-1]),
    ):
        theirs = store.deserialize_cdr(raw, "hybrid_mt_msgs/msg/ControllerState")
        assert theirs.step_index == mine.step_index and theirs.mode == mine.mode
        for field in ("x", "y", "z", "alpha", "beta", "gamma"):
            assert getattr(theirs.actual_pose, field) == getattr(mine.actual_pose, field)
        assert theirs.iae_position_mm == mine.iae_position_mm

    # And through an independent MCAP reader (mcap, mcap-ros2-support: it decodes by the
    # schema text in the file, not with rosbags): every field of every message of the streams.
    independent = read_mcap(mcap)
    for topic, kind in STREAMS.items():
        theirs = [m for _, m in independent["messages"][topic]]
        assert len(theirs) == len(firsts[topic]), topic
        for mine, other in zip(firsts[topic], theirs):
            assert_same_fields(mine, other, topic)
    # Stamps strictly increasing on every step stream.
    for topic, expected in per_step.items():
        stamps = [stamp_ns(m.header.stamp) for _, m in independent["messages"][topic]]
        assert len(stamps) == expected, topic
        assert all(a < b for a, b in zip(stamps, stamps[1:])), topic
        assert stamps == sorted(set(observer.stamps[topic])), topic
    clocks = [stamp_ns(m.clock) for _, m in independent["messages"]["/clock"]]
    assert all(a < b for a, b in zip(clocks, clocks[1:]))
    # /diagnostics in machine time, as everything else: each node stamps what it last
    # processed (0 before the first), never its wall clock.
    by_node = {}
    for _, msg in independent["messages"]["/diagnostics"]:
        stamp = stamp_ns(msg.header.stamp)
        assert 0 <= stamp <= (n - 1) * 20_000_000, (msg.status[0].name, stamp)
        by_node.setdefault(msg.status[0].name, []).append(stamp)
    assert {
        "hmt: pci8134_sim",
        "hmt: ccpm_controller",
        "hmt: ik_splitter",
        "hmt: mu_allocator",
    } <= set(by_node), sorted(by_node)
    for name, stamps in by_node.items():
        assert stamps == sorted(stamps), name
    assert max(by_node["hmt: pci8134_sim"]) > 0  # the machine time moved on during the run
    # The MCAP file as Jazzy's rosbag2_storage_mcap writes it: profile ros2, ros2msg schemas,
    # channel metadata offered_qos_profiles and topic_type_hash, the rosbag2 metadata record.
    assert independent["profile"] == "ros2"
    assert independent["metadata"]["rosbag2"].keys() == {"serialized_metadata"}
    serialized = yaml.safe_load(independent["metadata"]["rosbag2"]["serialized_metadata"])
    assert serialized["ros_distro"] == "jazzy" and serialized["version"] == 9
    assert set(independent["channels"]) == set(topics)
    for topic, channel in independent["channels"].items():
        stored = topics[topic]["topic_metadata"]
        assert set(channel["metadata"]) == {"offered_qos_profiles", "topic_type_hash"}, topic
        assert channel["metadata"]["topic_type_hash"] == stored["type_description_hash"], topic
        assert stored["type_description_hash"].startswith("RIHS01_"), topic
        qos = yaml.safe_load(channel["metadata"]["offered_qos_profiles"])
        assert qos == stored["offered_qos_profiles"], topic
        assert channel["encoding"] == "cdr" and channel["schema_encoding"] == "ros2msg", topic
        assert channel["schema_name"] == stored["type"], topic

    # Log time = receive time on the recorder's clock, sim time in lockstep: inside the run's span.
    stamps = [s for msgs in recorded["messages"].values() for s, _ in msgs]
    assert 0 <= min(stamps) and max(stamps) <= (n - 1) * 20_000_000
    # Type hashes and offered QoS as the publishers have them.
    for topic, infos in observer.publisher_info.items():
        assert infos, topic
        published = infos[0].topic_type_hash
        assert (
            topics[topic]["topic_metadata"]["type_description_hash"]
            == f"RIHS{published.version:02d}_{published.value.hex()}"
        ), topic
        offered = topics[topic]["topic_metadata"]["offered_qos_profiles"]
        assert offered and offered[0]["reliability"] == "reliable"
        assert offered[0]["durability"] == (
            "volatile" if topic == "/clock" else "transient_local"
        ), topic
    # The stored definition is the installed .msg text with its dependencies (rosbag2's layout).
    definition = recorded["connections"][TOPIC_CONTROLLER_STATE].msgdef.data
    assert definition.startswith((ROOT / "src/hybrid_mt_msgs/msg/ControllerState.msg").read_text())
    assert (
        "\nMSG: hybrid_mt_msgs/TaskVector\n" in definition
        and "\nMSG: std_msgs/Header\n" in definition
    )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_recorder_closes_the_bag_on_signal(signum, isolated_domain, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    bag = tmp_path / "bag"
    spec = NodeSpec("hybrid_mt_bringup", "recorder", "recorder", params=[("output", str(bag))])
    log = open(tmp_path / "recorder.log", "w")
    process = subprocess.Popen(
        spec.command(), env=isolated_domain, stdout=log, stderr=subprocess.STDOUT
    )
    rclpy.init(args=[])
    node = Node("hmt_test_publisher")
    states = node.create_publisher(ControllerState, TOPIC_CONTROLLER_STATE, STREAM_QOS)
    diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    sent_states, sent_diag = [], []
    try:
        deadline = time.monotonic() + 30
        while (
            states.get_subscription_count() < 1 or diagnostics.get_subscription_count() < 1
        ) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            assert process.poll() is None, (tmp_path / "recorder.log").read_text()
        assert states.get_subscription_count() >= 1
        for k in range(40):
            msg = ControllerState(
                step_index=k, mode=ControllerState.MODE_RUNNING, iae_position_mm=0.1 * k
            )
            msg.actual_pose.x = 1.5 * k
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 20_000_000, 10**9)
            states.publish(msg)
            sent_states.append(msg)
        states.publish(sent_states[30])  # a re-send of a step already recorded: left out
        for k in range(5):
            msg = DiagnosticArray(status=[DiagnosticStatus(name=f"test {k}", message="ok")])
            diagnostics.publish(msg)
            sent_diag.append(msg)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        process.send_signal(signum)
        assert process.wait(timeout=15) == 0, (tmp_path / "recorder.log").read_text()
    finally:
        if process.poll() is None:
            process.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    assert (bag / "metadata.yaml").is_file()
    recorded = read_bag(bag)
    back = [
        deserialize_message(raw, ControllerState)
        for _, raw in recorded["messages"][TOPIC_CONTROLLER_STATE]
    ]
    assert back == sent_states
    assert [
        deserialize_message(raw, DiagnosticArray)
        for _, raw in recorded["messages"]["/diagnostics"]
    ] == sent_diag
    sidecar = json.loads((bag / "counts.json").read_text())
    assert sidecar["closed_by"] == signal.Signals(signum).name
    assert (
        sidecar["topics"][TOPIC_CONTROLLER_STATE]["count"] == 40 and sidecar["log_clock"] == "wall"
    )
    assert sidecar["topics"][TOPIC_CONTROLLER_STATE]["resent_not_recorded"] == 1
    assert json.loads(recorded["custom"]["hmt.resent_not_recorded"])[TOPIC_CONTROLLER_STATE] == 1
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 45


def _compare(a, b, path=""):
    """Recursive equality of two report.json parts: numbers to 1e-9, the rest exactly."""
    skip = {"timing", "source", "allocation_timing", "notes"}
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) - skip == set(b) - skip, (path, sorted(a), sorted(b))
        for key in a:
            if key not in skip:
                _compare(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _compare(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert abs(a - b) <= 1e-9, (path, a, b)
    else:
        assert a == b, (path, a, b)


REDUCED = [
    "--trajectories",
    "three",
    "--levels",
    "US",
    "CCPM",
    "--strategies",
    "fixed",
    "exact",
    "--duration",
    "2",
]


def test_report_from_bags_alone_equals_report_from_simulator_alone(isolated_domain, tmp_path):
    bags_out, sim_out, both_out = tmp_path / "from_bags", tmp_path / "from_sim", tmp_path / "both"
    assert (
        report.main(["--out", str(bags_out), "--record-graph", "--from-bags-only", *REDUCED]) == 0
    )
    bag_dirs = sorted(
        p.name for p in (bags_out / "bags").iterdir() if (p / "metadata.yaml").is_file()
    )
    assert bag_dirs == ["three_CCPM_exact_2s", "three_CCPM_fixed_2s", "three_US_fixed_2s"]
    assert report.main(["--out", str(sim_out), "--simulate", *REDUCED]) == 0
    from_bags = json.loads((bags_out / "report/report.json").read_text())
    from_sim = json.loads((sim_out / "report/report.json").read_text())
    assert all(run["source"].startswith("bag:") for run in from_bags["runs"].values())
    assert all(run["source"] == "simulator" for run in from_sim["runs"].values())
    assert sorted(from_bags["runs"]) == ["three/CCPM/exact", "three/CCPM/fixed", "three/US/fixed"]
    _compare(from_bags["tables"], from_sim["tables"], "tables")
    _compare(from_bags["runs"], from_sim["runs"], "runs")

    def verdicts(r):
        return {c["id"]: (c["verdict"], c["measured"]) for c in r["claims"] if c["id"] != "C14"}

    assert verdicts(from_bags) == verdicts(from_sim)
    assert (bags_out / "report/report.md").read_text().count("bag:") >= 3
    # The machine as the live view draws it, from a recorded run (bag_view's scenes).
    picture = bags_out / "report/figures/machine_scene.png"
    assert str(picture) in from_bags["figures"] and picture.stat().st_size > 10_000
    assert "figures/machine_scene.png" in (bags_out / "report/report.md").read_text()
    # Both sources at once: the report shows their agreement, sample by sample.
    assert report.main(["--out", str(both_out), "--bags", str(bags_out / "bags"), *REDUCED]) == 0
    both = json.loads((both_out / "report/report.json").read_text())
    assert set(both["agreement"]) == set(from_bags["runs"])
    assert max(both["agreement"].values()) <= 1e-9, both["agreement"]


@pytest.mark.parametrize(
    "custom, refused",
    [
        ({"hmt.allocation_profile": "paper"}, ""),
        ({}, ""),  # a bag from before allocation_profile: the paper's GA unless it says otherwise
        ({"hmt.allocation_warm_start": "True"}, "allocation_profile custom (warm start)"),
        ({"hmt.allocation_profile": "recommended"}, "allocation_profile recommended (warm"),
        ({"hmt.allocation_profile": "best"}, "custom_data: profile = 'best'"),
    ],
)
def test_the_reports_ga_bags_ran_the_papers_ga(custom, refused):
    """Tables 9-11 are the paper's GA: a GA bag that ran other options, the graph's default
    among them, is refused naming them (the report skips it with the reason)."""
    from hybrid_mt_bringup.report.bags import _check_papers_ga
    from hybrid_mt_bringup.report.runs import ReportError

    if not refused:
        _check_papers_ga(Path("bag"), custom)
        return
    with pytest.raises(ReportError) as caught:
        _check_papers_ga(Path("bag"), custom)
    assert str(caught.value).startswith("bag: ") and refused in str(caught.value), caught.value


def test_report_figures_are_real_pngs(tmp_path):
    import matplotlib.image as mpimg
    from PIL import Image

    assert (
        report.main(
            ["--out", str(tmp_path), "--simulate", "--trajectories", "three", "--duration", "3"]
        )
        == 0
    )
    figures = sorted((tmp_path / "report/figures").glob("*.png"))
    names = {p.stem for p in figures}
    assert {
        "levels_three",
        "allocation_errors_three",
        "mu_three",
        "spatial_three",
        "orientation_three",
    } <= names
    document = json.loads((tmp_path / "report/report.json").read_text())
    assert sorted(document["figures"]) == sorted(str(p) for p in figures)
    for path in figures:
        with Image.open(path) as image:
            assert image.format == "PNG"
            width, height = image.size
            assert width >= 600 and height >= 300, (path, image.size)
        pixels = mpimg.imread(path)[..., :3]
        ink = np.mean(np.any(pixels < 0.9, axis=-1))  # share of non-white pixels
        colours = len(np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0))
        assert ink > 0.02 and colours > 50, (path, ink, colours)
        assert float(pixels.std()) > 0.05, path
    text = (tmp_path / "report/report.md").read_text()
    for table in ("Table 7", "Tables 10 (position) and 11 (orientation)"):
        assert table in text
    assert "| C7 |" in text and "| C13 |" in text
    assert all(
        c["verdict"] in ("holds", "does not hold", "partly", "not evaluated")
        for c in document["claims"]
    )
