"""Test-only fault injector: a separate process that feeds the running graph what it must refuse.

Uses only rclpy, the message packages and literal topic names / QoS profiles of its own (none of
the nodes' code), as an outside party on the bus would. Prints one JSON object per line on
stdout (what it sent, when, at what rate); ``time.monotonic()`` is the same clock as the test
process's on Linux, so the test can line its observations up with the injector's windows.

    fault_injector.py flood RATE_HZ DURATION_S GAP_S TOPIC [TOPIC ...]
        Record real messages of the graph's streams first, then flood each TOPIC in turn for
        DURATION_S at RATE_HZ, GAP_S apart: replays (copies) of one real message at least 0.5 s
        old; for /hmt/reference every other copy has its step_index moved 5000 ahead; for
        /hmt/planned_path a small 2-pose path in hmt_base; for /hmt/estop Bool(false). The
        publishing loop does not spin (a tight loop, in bursts, sleeping between bursts).
    fault_injector.py wrong_frame FRAME
        Lockstep: on every scale reading of instant n, publish in frame FRAME an axis command for
        step n (the current instant, non-zero values), a motion command for steps n + 1, n + 2
        (a real one's copy with a larger delta), references for steps n + 1, n + 2, n + 11,
        n + 12 (real copies, pose moved), and every 25 instants a 2-pose path. Once the
        controller reports FINISHED, publish only the path for 2.5 s (so it is the controller's
        last rejection), then exit.
    fault_injector.py nan_path COUNT
        Publish COUNT 2-pose paths in hmt_base with a NaN position, 0.2 s apart (latched).
"""

import copy
import json
import math
import sys
import time
from collections import deque

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference

FRAME = "hmt_base"
#: The graph's stream QoS for publishers (the nodes' reference subscription is transient-local,
#: which a volatile publisher would not match).
STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: What this process records with: volatile (only live samples), deep enough.
LISTEN = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=200,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
TYPES = {
    "/hmt/reference": TaskSpaceReference,
    "/hmt/joint_states": JointState,
    "/hmt/motion_command": MotionCommand,
    "/hmt/axis_command": AxisCommand,
    "/hmt/planned_path": Path,
    "/hmt/estop": Bool,
}
REPLAYED = ("/hmt/reference", "/hmt/joint_states", "/hmt/motion_command", "/hmt/axis_command")


def emit(**record) -> None:
    print(json.dumps(record), flush=True)


def small_path(frame: str, nan: bool = False) -> Path:
    path = Path()
    path.header.frame_id = frame
    for k in range(2):
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x = 0.001 * k
        pose.pose.position.z = 0.265
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    if nan:
        path.poses[1].pose.position.y = math.nan
    return path


def spin_for(executor, seconds: float, until=None) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        if until is not None and until():
            return True
    return False


def flood(node, executor, rate_hz: float, duration_s: float, gap_s: float, topics) -> int:
    heard = {t: deque(maxlen=400) for t in REPLAYED}
    listeners = [
        node.create_subscription(
            TYPES[topic],
            topic,
            lambda m, t=topic: heard[t].append((time.monotonic(), m)),
            LISTEN,
        )
        for topic in REPLAYED
    ]
    pubs = {
        t: node.create_publisher(TYPES[t], t, LATCHED if t == "/hmt/planned_path" else STREAM)
        for t in topics
    }

    # Until every stream has a real sample at least 0.5 s old and every publisher is matched.
    def ready():
        now = time.monotonic()
        old = all(heard[t] and now - heard[t][0][0] >= 0.5 for t in topics if t in REPLAYED)
        return old and all(p.get_subscription_count() > 0 for p in pubs.values())

    if not spin_for(executor, 30.0, ready):
        emit(
            error="no real samples or no subscribers", heard={t: len(v) for t, v in heard.items()}
        )
        return 1
    # The real samples are recorded: stop listening, or this process would also take its own
    # flood of every topic it listens to (a participant hears its own publishers).
    for listener in listeners:
        node.destroy_subscription(listener)
    burst = 25  # messages per burst; the loop sleeps to the next burst's slot
    for i, topic in enumerate(topics):
        if i:
            spin_for(executor, gap_s)
        now = time.monotonic()
        if topic in REPLAYED:
            # The newest sample at least 0.5 s old.
            recorded_at, real = next((t, m) for t, m in reversed(heard[topic]) if now - t >= 0.5)
            messages = [real]
            if topic == "/hmt/reference":
                ahead = copy.deepcopy(real)
                ahead.step_index = real.step_index + 5000
                messages.append(ahead)
            detail = {"recorded_age_s": now - recorded_at}
            if hasattr(real, "step_index"):
                detail["step_index"] = int(real.step_index)
        elif topic == "/hmt/planned_path":
            messages, detail = [small_path(FRAME)], {}
        else:
            messages, detail = [Bool(data=False)], {}
        pub = pubs[topic]
        # Serialized once: the flood is the same bytes over and over, as a replayed bag's are.
        messages = [serialize_message(m) for m in messages]
        n_total = int(round(rate_hz * duration_s))
        start = time.monotonic()
        sent = 0
        while sent < n_total:
            for _ in range(min(burst, n_total - sent)):
                pub.publish(messages[sent % len(messages)])
                sent += 1
            slot = start + sent / rate_hz
            delay = slot - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        end = time.monotonic()
        emit(
            topic=topic,
            sent=sent,
            start=start,
            end=end,
            rate_hz=sent / (end - start),
            **detail,
        )
    spin_for(executor, gap_s)
    return 0


def wrong_frame(node, executor, frame: str) -> int:
    refs: dict[int, TaskSpaceReference] = {}
    last_motion = []
    finished = []
    counts = {"axis": 0, "motion": 0, "reference": 0, "path": 0}
    ref_pub = node.create_publisher(TaskSpaceReference, "/hmt/reference", STREAM)
    motion_pub = node.create_publisher(MotionCommand, "/hmt/motion_command", STREAM)
    axis_pub = node.create_publisher(AxisCommand, "/hmt/axis_command", STREAM)
    path_pub = node.create_publisher(Path, "/hmt/planned_path", LATCHED)
    period_ns = 20_000_000

    def on_reference(msg):
        if msg.header.frame_id == FRAME:
            refs[msg.step_index] = msg
            for k in [k for k in refs if k < msg.step_index - 30]:
                del refs[k]

    def on_motion(msg):
        if msg.header.frame_id == FRAME:
            last_motion[:] = [msg]

    def on_state(msg):
        if msg.mode == ControllerState.MODE_FINISHED:
            finished.append(msg.step_index)

    def stamp_of(step):
        total = step * period_ns
        out = AxisCommand().header.stamp
        out.sec, out.nanosec = total // 1_000_000_000, total % 1_000_000_000
        return out

    def on_reading(msg):
        if finished:
            return
        stamp = msg.header.stamp
        n = int(round((stamp.sec * 1_000_000_000 + stamp.nanosec) / period_ns))
        # The current instant's axis command, non-zero, before the splitter's can come.
        axis = AxisCommand(step_index=n, leg_command=[120.0] * 6, base_command=[80.0, -80.0])
        axis.header.stamp, axis.header.frame_id = stamp, frame
        axis.mu_x = axis.mu_y = 1.0
        axis_pub.publish(axis)
        counts["axis"] += 1
        if last_motion:
            for k in (n + 1, n + 2):
                cmd = copy.deepcopy(last_motion[0])
                cmd.step_index = k
                cmd.header.stamp, cmd.header.frame_id = stamp_of(k), frame
                cmd.delta_pose.x += 200.0
                cmd.delta_pose.y -= 150.0
                motion_pub.publish(cmd)
                counts["motion"] += 1
        # Samples the generator has published (n + 1, n + 2) and samples it has not yet
        # (n + 11, n + 12: it runs 10 ahead), so that taking either the first or the last
        # copy of a step would change the run.
        newest = max(refs) if refs else None
        for k in (n + 1, n + 2, n + 11, n + 12):
            real = refs.get(k, refs.get(newest))
            if real is None or k >= real.total_steps:
                continue
            ref = copy.deepcopy(real)
            ref.step_index = k
            ref.header.stamp, ref.header.frame_id = stamp_of(k), frame
            ref.pose.x += 0.5
            ref.pose.z -= 0.5
            ref_pub.publish(ref)
            counts["reference"] += 1
        if n % 25 == 0:
            path_pub.publish(small_path(frame))
            counts["path"] += 1

    node.create_subscription(TaskSpaceReference, "/hmt/reference", on_reference, LISTEN)
    node.create_subscription(MotionCommand, "/hmt/motion_command", on_motion, LISTEN)
    node.create_subscription(ControllerState, "/hmt/controller_state", on_state, LISTEN)
    node.create_subscription(JointState, "/hmt/joint_states", on_reading, LISTEN)
    ready = spin_for(
        executor,
        60.0,
        lambda: (
            axis_pub.get_subscription_count() > 0
            and motion_pub.get_subscription_count() > 0
            and ref_pub.get_subscription_count() > 0
            and path_pub.get_subscription_count() > 0
        ),
    )
    emit(phase="ready", ready=ready, at=time.monotonic())
    if not spin_for(executor, 300.0, lambda: bool(finished)):
        emit(error="the run did not finish", counts=counts)
        return 1
    emit(phase="finished", at=time.monotonic(), counts=dict(counts))
    end = time.monotonic() + 2.5
    while time.monotonic() < end:
        path_pub.publish(small_path(frame))
        counts["path"] += 1
        spin_for(executor, 0.1)
    emit(phase="done", at=time.monotonic(), counts=counts)
    return 0


def nan_path(node, executor, count: int) -> int:
    pub = node.create_publisher(Path, "/hmt/planned_path", LATCHED)
    spin_for(executor, 30.0, lambda: pub.get_subscription_count() > 0)
    start = time.monotonic()
    for _ in range(count):
        pub.publish(small_path(FRAME, nan=True))
        spin_for(executor, 0.2)
    emit(sent=count, start=start, end=time.monotonic())
    return 0


def main() -> int:
    mode, args = sys.argv[1], sys.argv[2:]
    rclpy.init(args=[])
    node = Node("hmt_fault_injector")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if mode == "flood":
            return flood(node, executor, float(args[0]), float(args[1]), float(args[2]), args[3:])
        if mode == "wrong_frame":
            return wrong_frame(node, executor, args[0])
        if mode == "nan_path":
            return nan_path(node, executor, int(args[0]))
        emit(error=f"unknown mode {mode!r}")
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
