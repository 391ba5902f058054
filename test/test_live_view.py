"""The live view from outside: a plain Foxglove WebSocket client (the websockets library and
protobuf, decoding with the schemas the server advertises; no project code in it) watches a
lockstep graph run with live_view:=true and record:=true. Each leg the scene draws must have the
length the driver's scales read (/hmt/joint_states, read back from the run's bag with the mcap
library), within 1 um. Then bag_view turns the bag into an MCAP with one scene per control step
beside the recorded topics, and a picture."""

import asyncio
import base64
import json
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hybrid_mt_bringup.monitor import wait_until_finished
from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch

pytestmark = pytest.mark.graph

SCENE, TRANSFORMS, PLOT = "/hmt_view/scene", "/hmt_view/transforms", "/hmt_view/plot"
LEGS = [f"leg_{i}" for i in range(1, 7)]
BAG_VIEW = str(Path(get_package_prefix("hybrid_mt_bringup")) / "lib/hybrid_mt_bringup/bag_view")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FoxgloveClient:
    """Connects (retrying until the server is up), subscribes to every advertised channel and
    keeps every binary message (channel id, log time ns, payload) until stopped."""

    def __init__(self, port: int):
        self.port = port
        self.channels: dict[int, dict] = {}
        self.messages: list[tuple[int, int, bytes]] = []
        self.subscribed = threading.Event()
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    def start(self, timeout_s: float = 30.0) -> None:
        self.thread.start()
        assert self.subscribed.wait(timeout_s), f"no Foxglove server on {self.port}: {self.error}"

    def stop(self) -> None:
        self.done.set()
        self.thread.join(10)

    async def _run(self) -> None:
        import websockets

        deadline = time.monotonic() + 30
        while True:
            try:
                ws = await websockets.connect(
                    f"ws://127.0.0.1:{self.port}",
                    subprotocols=["foxglove.sdk.v1"],
                    max_size=None,
                )
                break
            except OSError as error:
                self.error = error
                if time.monotonic() > deadline:
                    return
                await asyncio.sleep(0.2)
        async with ws:
            wanted = {SCENE, TRANSFORMS, PLOT}
            while {c["topic"] for c in self.channels.values()} < wanted:
                message = json.loads(await ws.recv())
                if message["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in message["channels"]})
            subscriptions = [{"id": cid, "channelId": cid} for cid in self.channels]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            self.subscribed.set()
            while not self.done.is_set():
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed:  # the server stopped with the graph
                    return
                if isinstance(message, bytes) and message[0] == 1:  # message data
                    subscription, log_time = struct.unpack_from("<IQ", message, 1)
                    self.messages.append((subscription, log_time, message[13:]))

    def channel(self, topic: str) -> dict:
        (found,) = [c for c in self.channels.values() if c["topic"] == topic]
        return found

    def decoded(self, topic: str) -> list:
        channel = self.channel(topic)
        payloads = [p for cid, _, p in self.messages if cid == channel["id"]]
        if channel["encoding"] == "json":
            return [json.loads(p) for p in payloads]
        files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for file in files.file:
            pool.Add(file)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
        return [cls.FromString(p) for p in payloads]


def bag_messages(bag: Path, topic: str) -> list:
    """(log time, decoded message) of ``topic`` in the bag's MCAP files, in order."""
    out = []
    for file in sorted(bag.glob("*.mcap")):
        with open(file, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, _, message, decoded in reader.iter_decoded_messages(topics=[topic]):
                out.append((message.log_time, decoded))
    return out


def stamp_ns(stamp) -> int:
    """ns of a ROS builtin_interfaces/Time or a protobuf google.protobuf.Timestamp."""
    if hasattr(stamp, "seconds"):
        return stamp.seconds * 1_000_000_000 + stamp.nanos
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_the_live_view_draws_the_legs_the_scales_read_and_a_bag_replays_with_it(
    isolated_domain, tmp_path
):
    port, bag = free_port(), tmp_path / "bag"
    _, nodes = parse_launch(
        default_launch_file(),
        {
            "trajectory": "three",
            "live_view": "true",
            "live_view_port": str(port),
            "record": "true",
            "bag_path": str(bag),
            "lockstep_autostart": "false",
        },
    )
    graph = Graph(nodes, env=isolated_domain, log_dir=tmp_path / "logs")
    client = FoxgloveClient(port)
    try:
        record = wait_until_finished(
            graph, 240, start=lambda: (graph.start(), client.start()), start_lockstep=True
        )
        time.sleep(1.0)  # the last scenes on their way
    finally:
        codes = graph.stop()
        client.stop()
    logs = {p.name: p.read_text()[-1500:] for p in (tmp_path / "logs").glob("*.log")}
    assert record.finished, f"{record.summary()}\n{logs}"
    assert all(code == 0 for code in codes.values()), f"{codes}\n{logs}"

    # The channels and schemas advertised.
    scene_channel = client.channel(SCENE)
    assert (scene_channel["encoding"], scene_channel["schemaName"]) == (
        "protobuf",
        "foxglove.SceneUpdate",
    )
    assert client.channel(TRANSFORMS)["schemaName"] == "foxglove.FrameTransforms"
    plot_schema = json.loads(client.channel(PLOT)["schema"])
    for field in ("position_contour_error_mm", "er_max_position_mm", "mu_x", "mode"):
        assert field in plot_schema["properties"], field

    # Every scene's legs against the scale readings of the same instant.
    readings = {}
    for _, msg in bag_messages(bag, "/hmt/joint_states"):
        readings[stamp_ns(msg.header.stamp)] = dict(zip(msg.name, msg.position))
    scenes = client.decoded(SCENE)
    steps = len(record.states)
    assert len(scenes) >= 0.5 * steps, (len(scenes), steps)
    compared = 0
    worst_m = 0.0
    for update in scenes:
        legs = {e.id: e for e in update.entities if e.id in LEGS}
        assert sorted(legs) == LEGS, [e.id for e in update.entities]
        stamp = stamp_ns(legs["leg_1"].timestamp)
        reading = readings.get(stamp)
        if reading is None:
            continue
        for name, entity in legs.items():
            (line,) = entity.lines
            a, b = ((p.x, p.y, p.z) for p in line.points)
            length_m = float(np.linalg.norm(np.subtract(b, a)))
            worst_m = max(worst_m, abs(length_m - reading[name]))
        compared += 1
    assert compared >= 0.5 * steps, (compared, steps)
    assert worst_m <= 1e-6, f"a drawn leg is {worst_m * 1e6:.3f} um off its scale reading"
    plots = client.decoded(PLOT)
    assert plots and all("position_contour_error_mm" in p for p in plots[1:])

    # The MCAP of the bag: the recorded topics and one scene per control step.
    mcap, png = tmp_path / "view.mcap", tmp_path / "view.png"
    done = subprocess.run(
        [BAG_VIEW, str(bag), "--output", str(mcap), "--png", str(png), "--at", "0", "1"],
        env=isolated_domain,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    drawn_steps = {
        msg.step_index
        for _, msg in bag_messages(bag, "/hmt/controller_state")
        if msg.mode != 0  # IDLE: no pose yet
    }
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        scene_times = [m.log_time for _, c, m in reader.iter_messages(topics=[SCENE])]
    assert {SCENE, TRANSFORMS, PLOT, "/hmt/joint_states", "/hmt/controller_state"} <= topics
    assert len(scene_times) == len(drawn_steps) == len(set(scene_times))
    assert png.stat().st_size > 10_000
    again = subprocess.run(
        [BAG_VIEW, str(bag), "--output", str(mcap)], capture_output=True, text=True
    )
    assert again.returncode == 2 and "never overwritten" in again.stderr
