"""`ros2 run hybrid_mt_bringup recorder`: record the graph's topics into a rosbag2 bag (MCAP).

`ros2 bag record` (rosbag2, C++) is not installable from wheels, so this node does its job for
the graph's topics with the pure-Python ``rosbags`` library, writing the same on-disk format as
Jazzy's rosbag2: a directory with ``metadata.yaml`` (rosbag2 bag format version 9, the version
Jazzy's rosbag2 0.26 writes) and one ``<name>.mcap`` file (MCAP storage, CDR messages, ros2msg
schemas). `ros2 bag info`, `ros2 bag play` on a Jazzy install and Foxglove open it. The layout
is Jazzy's (``jazzy_writer``): ``ros_distro: jazzy``, channel metadata ``offered_qos_profiles``
and ``topic_type_hash``, the ``rosbag2`` metadata record.

One message per step: on the step streams (STEP_STREAMS: the /hmt topics and /clock) a lockstep
re-send of a step already recorded (same stamp, equal content) is left out and counted
(recording_policy), in ``custom_data`` (``hmt.resent_not_recorded``) and ``counts.json``.

What is stored, per topic:

* type name (``hybrid_mt_msgs/msg/ControllerState``, ...), serialization format ``cdr``;
* the message data as received (raw subscriptions: the CDR bytes with encapsulation header, as
  rosbag2's generic subscription stores them);
* the complete message definition text, built the way rosbag2's LocalMessageDefinitionSource
  builds it: the type's installed ``share/<pkg>/msg/<Type>.msg`` text, then every dependency
  (recursively, each once, sorted) after a line of 80 ``=`` and ``MSG: <pkg>/<Type>``. The
  project's own types come from the installed ``share/hybrid_mt_msgs/msg/*.msg``; they are also
  registered in a ``rosbags`` typestore (``get_types_from_msg`` / ``register``) which computes
  the RIHS01 type hash, checked against the installed type description (``<Type>.json``);
* the offered QoS profiles of the publishers seen when the topic's first message arrives
  (``get_publishers_info_by_topic``; history/depth are not visible through the graph API and
  are stored as unknown/0, as rosbag2 does), in the version-9 list form.

Log time of a message = its receive time on the node's clock. In lockstep (``use_sim_time``
true, as the launch file sets it) that is the simulated machine time from /clock, so a bag's
time axis is machine time and ``ros2 bag play --clock`` replays it; messages that arrive before
the first /clock get log time 0. In realtime it is wall time.

Subscriptions: the /hmt streams with OBSERVER_QOS (reliable, transient local, depth 100: a
recorder that joins a little late still gets the first samples), /hmt/planned_path with
LATCHED_QOS, /diagnostics with the default QoS (reliable, volatile, depth 100 here) and /clock
reliable volatile depth 100. A topic outside that table (parameter ``topics``) is subscribed once
its type shows up in the graph, with reliability/durability matched to its publishers.

Parameters:

* ``output`` (string): bag directory, must not exist; empty -> ``out/bags/run_<timestamp>``.
* ``topics`` (string array): topics to record; default: every topic of the graph (below).
* ``metadata.<key>`` (any): stored verbatim in the bag's ``custom_data`` as ``hmt.<key>`` (the
  launch file passes the run's trajectory, control level, allocation strategy, seed, clock mode,
  gains file). If ``metadata.gains_file`` names a readable ccpm_controller parameter YAML, its
  gains are also stored as JSON in ``hmt.gains`` so a bag alone says which gains it ran with.

Shutdown: SIGINT and SIGTERM are handled (rclpy's own handlers are not installed): the node stops
taking new work, drains what is already received (up to 2 s), closes the writer (the MCAP summary
and footer, then metadata.yaml) and writes ``counts.json`` (messages per topic, re-sends left
out) into the bag directory, then exits 0. A SIGKILL leaves an MCAP file without summary and no
metadata.yaml.
"""

from __future__ import annotations

import datetime as _dt
import functools
import importlib
import json
import re
import signal
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from hybrid_mt_bringup.node_cli import RECORDER, recorder_refusal
from hybrid_mt_bringup.recording_policy import RESENT, StepStreamFilter
from hybrid_mt_control.graph_interface import (
    LATCHED_QOS,
    OBSERVER_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_PLATFORM_POSE,
    TOPIC_REFERENCE,
    end_process_middleware,
    init_or_refuse,
    refuse,
    startup_refusal,
)
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_ga.gains_file import GainsFileError, read_gains_file

#: rosbag2 bag format version written by Jazzy's rosbag2 (rosbag2_storage 0.26: BagMetadata
#: version 9, offered_qos_profiles as a YAML list).
BAG_VERSION = 9
COUNTS_FILE = "counts.json"
CUSTOM_PREFIX = "hmt."
#: What a bag's ``ros_distro`` says: the distribution of the rclpy and message wheels this
#: recorder runs on (rosbag2 writes its own ``ROS_DISTRO``; rosbags would write ``rosbags``).
ROS_DISTRO = "jazzy"

DEFAULT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: topic -> (type name, subscription QoS) of every topic the graph publishes (docs/graph.md).
GRAPH_TOPICS: dict[str, tuple[str, QoSProfile]] = {
    TOPIC_REFERENCE: ("hybrid_mt_msgs/msg/TaskSpaceReference", OBSERVER_QOS),
    TOPIC_PLANNED_PATH: ("nav_msgs/msg/Path", LATCHED_QOS),
    TOPIC_JOINT_STATES: ("sensor_msgs/msg/JointState", OBSERVER_QOS),
    TOPIC_MOTION_COMMAND: ("hybrid_mt_msgs/msg/MotionCommand", OBSERVER_QOS),
    TOPIC_AXIS_COMMAND: ("hybrid_mt_msgs/msg/AxisCommand", OBSERVER_QOS),
    TOPIC_CONTROLLER_STATE: ("hybrid_mt_msgs/msg/ControllerState", OBSERVER_QOS),
    TOPIC_PLATFORM_POSE: ("geometry_msgs/msg/PoseStamped", OBSERVER_QOS),
    "/clock": ("rosgraph_msgs/msg/Clock", DEFAULT_QOS),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS),
}
DEFAULT_TOPICS = tuple(GRAPH_TOPICS)
#: The topics with one message per step (stamp: header.stamp, /clock's clock): a re-send of a
#: step already recorded is not recorded (recording_policy). /diagnostics is not one: several
#: nodes publish on it, each at its own machine time.
STEP_STREAMS = frozenset(t for t in GRAPH_TOPICS if t != "/diagnostics")


# -- message definitions and type hashes ------------------------------------------------------


def share_directories(package: str) -> list[Path]:
    """Where ``package``'s share directory may be: the ament index first, then the prefix of this
    Python (the venv holds the ROS wheels' share/ but is not always on AMENT_PREFIX_PATH)."""
    out = []
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory(package)))
    except Exception:  # PackageNotFoundError, or no ament index at all
        pass
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        out.append(Path(prefix) / "share" / package)
    return out


def _interface_file(type_name: str, suffix: str) -> Path | None:
    package, _, name = _split_type(type_name)
    for share in share_directories(package):
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


_TYPE_NAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$")
# rosbag2 (Jazzy) LocalMessageDefinitionSource: field types of a .msg ("pkg/Type" in "pkg/Type[]
# x").
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
}
DELIMITER = "=" * 80 + "\n"


def _split_type(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise ValueError(f"not a message type name: {type_name!r}")
    return match.group(1), "msg", match.group(2)


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        kind = match.group(1)
        if kind in _PRIMITIVES:
            continue
        deps.add(kind if "/" in kind else f"{package}/{kind}")
    return sorted(deps)


def message_definition(type_name: str) -> str | None:
    """The complete ros2msg definition of ``type_name`` as Jazzy's rosbag2 stores it in MCAP, from
    the installed .msg files; None when one of them is not installed."""
    seen: set[str] = set()

    def full_text(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"message definition of {type_name} nests too deep")
        path = _interface_file(name, ".msg")
        if path is None:
            raise FileNotFoundError(name)
        text = path.read_text()
        result = text
        for dep in _msg_dependencies(text, _split_type(name)[0]):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + DELIMITER + f"MSG: {dep}\n" + full_text(dep, depth - 1)
        return result

    try:
        return full_text(type_name, 50)
    except (FileNotFoundError, OSError):
        return None


def installed_type_hash(type_name: str) -> str | None:
    """RIHS01 hash from the installed type description (share/<pkg>/msg/<Type>.json)."""
    path = _interface_file(type_name, ".json")
    if path is None:
        return None
    try:
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            if entry.get("type_name") == type_name:
                return entry.get("hash_string")
    except (OSError, ValueError):
        return None
    return None


def project_typestore():
    """A rosbags typestore: Jazzy's standard types plus hybrid_mt_msgs from its installed .msg
    files."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for share in share_directories("hybrid_mt_msgs"):
        for path in sorted((share / "msg").glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"hybrid_mt_msgs/msg/{path.stem}"))
        if types:
            break
    store.register(types)
    return store


@functools.cache
def message_class(type_name: str):
    package, _, name = _split_type(type_name)
    return getattr(importlib.import_module(f"{package}.msg"), name)


def offered_qos(infos) -> list:
    """rosbags Qos list of the publishers in ``infos`` (rclpy TopicEndpointInfo)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def time_of(duration) -> "QosTime":
        ns = int(duration.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def enum(kind, value, unknown):
        try:
            return kind(int(value))
        except ValueError:
            return unknown

    out = []
    for info in infos:
        q = info.qos_profile
        out.append(
            Qos(
                enum(QosHistory, q.history, QosHistory.UNKNOWN),
                int(q.depth),
                enum(QosReliability, q.reliability, QosReliability.UNKNOWN),
                enum(QosDurability, q.durability, QosDurability.UNKNOWN),
                time_of(q.deadline),
                time_of(q.lifespan),
                enum(QosLiveliness, q.liveliness, QosLiveliness.UNKNOWN),
                time_of(q.liveliness_lease_duration),
                bool(q.avoid_ros_namespace_conventions),
            )
        )
    return out


# -- the writer: rosbags, with the layout of Jazzy's rosbag2 -------------------------------------


def with_ros_distro(text: str, distro: str = ROS_DISTRO) -> str:
    """Bag metadata YAML (metadata.yaml, or its ``rosbag2_bagfile_information`` part as the MCAP
    file's ``serialized_metadata``) with ``ros_distro`` set to ``distro``."""
    from io import StringIO

    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    data = yaml.load(text)
    info = data.get("rosbag2_bagfile_information", data)
    info["ros_distro"] = distro
    out = StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def jazzy_writer(path: Path):
    """A rosbags Writer (rosbag2 version 9, MCAP storage) whose bag is laid out as Jazzy's
    rosbag2 with rosbag2_storage_mcap writes one: ``ros_distro: jazzy`` in metadata.yaml and in
    the MCAP file's ``rosbag2`` metadata record (``serialized_metadata``), and each channel's
    metadata holding ``offered_qos_profiles`` (the version-9 YAML list) and ``topic_type_hash``
    (RIHS01), the two keys MCAPStorage::create_topic writes (rosbags writes only the first)."""
    from io import BytesIO

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2 import storage_mcap as mcap_storage

    class JazzyMcapWriter(mcap_storage.McapWriter):
        def add_connection(self, connection, offered_qos_profiles: str) -> None:
            metadata = BytesIO()
            # Key order of a std::map, as rosbag2 writes them.
            for key, value in (
                ("offered_qos_profiles", offered_qos_profiles),
                ("topic_type_hash", connection.digest),
            ):
                mcap_storage.write_string(metadata, key)
                mcap_storage.write_string(metadata, value)
            channel = mcap_storage.Channel(
                connection.id,
                connection.msgtype,
                connection.topic,
                connection.ext.serialization_format,
                metadata.getvalue(),
            )
            self.channels.append(channel)
            self.channel_stats[connection.id] = 0
            mcap_storage.write_channel(self.chunk.bio, channel, self.schemas)

        def close(self, version: int, metadata: str) -> None:
            super().close(version, with_ros_distro(metadata).strip())

    class JazzyWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: JazzyMcapWriter}

        def close(self) -> None:
            super().close()
            tmp = self.metapath.with_suffix(".yaml.tmp")
            tmp.write_text(with_ros_distro(self.metapath.read_text()), "utf8")
            tmp.replace(self.metapath)

    return JazzyWriter(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)


def default_output() -> Path:
    return Path("out/bags") / f"run_{_dt.datetime.now().strftime('%Y%m%d_%H%M%S_%f')}"


def gains_from_file(path: str) -> dict | None:
    """control_level (if the file sets it) and kc/ke/kv of a gains file, or None if unusable."""
    try:
        return read_gains_file(path).parameters()
    except GainsFileError:
        return None


# -- the node ---------------------------------------------------------------------------------


class BagRecorder(Node):
    def __init__(self):
        super().__init__(
            "recorder",
            allow_undeclared_parameters=True,
            automatically_declare_parameters_from_overrides=True,
        )
        # The table in node_cli is the one source of this node's parameters (and of --help).
        values = declare_parameters(self, RECORDER, defaults={"topics": list(DEFAULT_TOPICS)})
        output, topics = values["output"], list(values["topics"])
        why = recorder_refusal(output, topics)  # before a bag is opened or a topic subscribed
        if why:
            raise ValueError(why)
        self.path = Path(output) if output else default_output()
        self.typestore = project_typestore()
        self.writer = jazzy_writer(self.path)
        custom = {}
        for name, param in sorted(self.get_parameters_by_prefix("metadata").items()):
            custom[CUSTOM_PREFIX + name] = str(param.value)
        gains_file = custom.get(CUSTOM_PREFIX + "gains_file")
        if gains_file:
            gains = gains_from_file(gains_file)
            if gains is not None:
                custom[CUSTOM_PREFIX + "gains"] = json.dumps(gains)
        custom[CUSTOM_PREFIX + "recorder"] = "hybrid_mt_bringup/recorder"
        custom[CUSTOM_PREFIX + "log_clock"] = "sim" if self._use_sim_time() else "wall"
        for key, value in custom.items():
            self.writer.set_custom_data(key, value)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer.open()
        self.closed = False
        self.wall_start = time.time()
        self.connections: dict[str, object] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {t: 0 for t in topics}
        self.steps = StepStreamFilter()  # re-sends of a step already recorded: counted only
        self.received = 0
        self.warnings: list[str] = []
        self.pending: list[str] = []
        for topic in topics:
            if topic in GRAPH_TOPICS:
                type_name, qos = GRAPH_TOPICS[topic]
                self._subscribe(topic, type_name, qos)
            else:
                self.pending.append(topic)
        if self.pending:
            self.create_timer(0.5, self._discover)
        self.get_logger().info(
            f"recording {len(topics)} topics into {self.path} "
            f"(MCAP, rosbag2 v{BAG_VERSION}, log time: {custom[CUSTOM_PREFIX + 'log_clock']} "
            "clock)"
        )

    def _use_sim_time(self) -> bool:
        return (
            bool(self.get_parameter("use_sim_time").value)
            if self.has_parameter("use_sim_time")
            else False
        )

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        self.types[topic] = type_name
        # Raw: the bag stores the bytes as they came (a re-serialisation could change the CDR
        # padding), as rosbag2's generic subscription does.
        self.create_subscription(
            message_class(type_name),
            topic,
            lambda raw, t=topic: self.on_message(t, raw),
            qos,
            raw=True,
        )

    def _discover(self) -> None:
        """Subscribe to requested topics outside the graph table once their type is known."""
        if not self.pending:
            return
        known = dict(self.get_topic_names_and_types())
        for topic in list(self.pending):
            if topic not in known or not known[topic]:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            reliable = infos and all(
                i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos
            )
            latched = infos and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
            )
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=100,
                reliability=ReliabilityPolicy.RELIABLE
                if reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if latched
                else DurabilityPolicy.VOLATILE,
            )
            try:
                self._subscribe(topic, known[topic][0], qos)
            except (ImportError, AttributeError, ValueError) as exc:
                self.warnings.append(f"{topic}: cannot subscribe to type {known[topic][0]}: {exc}")
                self.get_logger().warning(self.warnings[-1])
            self.pending.remove(topic)

    def _connection(self, topic: str):
        type_name = self.types[topic]
        msgdef = message_definition(type_name)
        try:
            rihs01 = self.typestore.hash_rihs01(type_name)
            if msgdef is None:
                msgdef, _ = self.typestore.generate_msgdef(type_name, ros_version=2)
        except Exception:  # type unknown to the typestore: use the installed description only
            rihs01 = installed_type_hash(type_name) or ""
        installed = installed_type_hash(type_name)
        if installed and installed != rihs01:
            self.warnings.append(
                f"{topic}: rosbags type hash {rihs01} differs from the installed "
                f"{installed}; storing the installed one"
            )
            self.get_logger().warning(self.warnings[-1])
            rihs01 = installed
        connection = self.writer.add_connection(
            topic,
            type_name,
            msgdef=msgdef or "",
            rihs01=rihs01 or "",
            offered_qos_profiles=offered_qos(self.get_publishers_info_by_topic(topic)),
        )
        self.connections[topic] = connection
        return connection

    def on_message(self, topic: str, data: bytes) -> None:
        if self.closed:
            return
        stamp = self.get_clock().now().nanoseconds
        self.received += 1
        if topic in STEP_STREAMS:
            msg = deserialize_message(data, message_class(self.types[topic]))
            step = msg.clock if topic == "/clock" else msg.header.stamp
            if self.steps.admit(topic, (step.sec, step.nanosec), msg) == RESENT:
                return
        connection = self.connections.get(topic) or self._connection(topic)
        self.writer.write(connection, stamp, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self, reason: str) -> dict:
        """Close the writer (MCAP summary, metadata.yaml) and write the counts sidecar."""
        if self.closed:
            return {}
        self.closed = True
        resent = {t: self.steps.counts(t).resent for t in self.counts if t in STEP_STREAMS}
        not_increasing = {
            t: n for t in self.counts if (n := self.steps.counts(t).not_increasing) > 0
        }
        # In the bag itself too: what the recorder left out, so a bag alone says so.
        self.writer.set_custom_data(CUSTOM_PREFIX + "resent_not_recorded", json.dumps(resent))
        self.writer.set_custom_data(
            CUSTOM_PREFIX + "recorded_not_increasing", json.dumps(not_increasing)
        )
        self.writer.close()
        summary = {
            "bag": str(self.path),
            "storage": "mcap",
            "rosbag2_version": BAG_VERSION,
            "closed_by": reason,
            "log_clock": "sim" if self._use_sim_time() else "wall",
            "wall_duration_s": time.time() - self.wall_start,
            "total": sum(self.counts.values()),
            "resent_not_recorded": sum(resent.values()),
            "topics": {
                t: {
                    "type": self.types.get(t, ""),
                    "count": n,
                    "resent_not_recorded": resent.get(t, 0),
                    "recorded_not_increasing": not_increasing.get(t, 0),
                }
                for t, n in self.counts.items()
            },
            "warnings": self.warnings,
        }
        (self.path / COUNTS_FILE).write_text(json.dumps(summary, indent=2) + "\n")
        self.get_logger().info(
            f"closed {self.path} ({reason}): {summary['total']} messages, "
            f"{summary['resent_not_recorded']} re-sends of recorded steps left out"
        )
        return summary


def _executor():
    try:
        from hybrid_mt_control.graph_interface import make_executor

        return make_executor()
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def main(args=None) -> int:
    # Our own handlers, not rclpy's: on SIGINT/SIGTERM the loop below ends, the bag is drained and
    # closed completely, and the process exits 0.
    init_or_refuse(args, signal_handler_options=SignalHandlerOptions.NO)
    stop: dict[str, str | None] = {"signal": None}

    def on_signal(signum, _frame):
        if stop["signal"] is None:
            stop["signal"] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    try:
        try:
            node = BagRecorder()
        except Exception as exc:  # noqa: BLE001 - bag exists, bad parameter: one line, exit 2
            refuse(startup_refusal(exc))
        executor = _executor()
        executor.add_node(node)
        while stop["signal"] is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        # Drain: take what the middleware has already delivered (the graph's last steps) until
        # nothing new arrived for 0.2 s, at most 2 s.
        deadline = time.monotonic() + 2.0
        quiet_since = time.monotonic()
        seen = node.received
        while rclpy.ok() and time.monotonic() < deadline and time.monotonic() - quiet_since < 0.2:
            executor.spin_once(timeout_sec=0.02)
            if node.received != seen:
                seen, quiet_since = node.received, time.monotonic()
        node.close(stop["signal"] or "shutdown")
        return 0
    finally:
        if node is not None:
            if not node.closed:
                node.close(stop["signal"] or "shutdown")
        end_process_middleware(node)


if __name__ == "__main__":
    raise SystemExit(main())
