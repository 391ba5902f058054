"""Names, QoS profiles and message conversions shared by the nodes of the graph.

This is the one place where the graph's contract is spelled out in code (docs/graph.md and
docs/card-driver-contract.md describe it for people): topic and service names, the QoS chosen
for each, the joint names and units of the card driver's JointState.

QoS choices:
* Control-loop streams (reference, motion command, axis command, joint states, controller
  state, platform pose) are published RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 100
  (``STREAM_QOS``): in lockstep mode every sample must arrive (the graph only advances when it
  does), 100 samples (2 s at 20 ms) of slack absorb a slow subscriber without unbounded growth,
  and an observer that joins a little late (a recorder, a monitor: ``OBSERVER_QOS``) still gets
  the first samples of a run. The nodes of the loop subscribe VOLATILE (``LOOP_QOS``): after a
  restart they must not act on stale samples; their inputs keep a 1000-deep queue of their own
  (``LOOP_INPUT_QOS``, ``REFERENCE_INPUT_QOS``: the controller takes the reference
  transient-local), so a flood they drop on its header does not push the loop's samples out.
* The planned path is RELIABLE, TRANSIENT_LOCAL, depth 1 ("latched"): a subscriber that
  starts later (a recorder, a viewer) still gets it.
* /clock follows ROS convention (rclpy's own clock QoS is best effort; we publish reliable
  KEEP_LAST 10, which is compatible with best-effort subscribers).
"""

from __future__ import annotations

import math
from typing import NoReturn

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hybrid_mt_msgs.msg import TaskVector

TOPIC_REFERENCE = "/hmt/reference"
TOPIC_PLANNED_PATH = "/hmt/planned_path"
TOPIC_MOTION_COMMAND = "/hmt/motion_command"
TOPIC_AXIS_COMMAND = "/hmt/axis_command"
TOPIC_JOINT_STATES = "/hmt/joint_states"
TOPIC_CONTROLLER_STATE = "/hmt/controller_state"
TOPIC_PLATFORM_POSE = "/hmt/platform_pose"
SERVICE_ALLOCATE = "/hmt/allocate_motion"
TOPIC_ESTOP = "/hmt/estop"  # std_msgs/Bool, true = stop
SERVICE_ESTOP = "/hmt/emergency_stop"  # std_srvs/Trigger
SERVICE_RESET = "/hmt/reset"  # std_srvs/Trigger: leave HOLD
SERVICE_START = "/hmt/start"  # std_srvs/Trigger: start a lockstep run (driver)
ACTION_TUNE = "/hmt/tune_gains"
FRAME_BASE = "hmt_base"

#: Axis order of every 8-axis array and of the card driver's JointState.
JOINT_NAMES = ("leg_1", "leg_2", "leg_3", "leg_4", "leg_5", "leg_6", "base_x", "base_y")
#: JointState positions are in metres (REP 103); the scales count micrometres.
METRES_PER_MM = 1e-3
SCALE_COUNTS_PER_METRE = 1e6

STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: The loop nodes' own input queues (a subscription's depth is its own, whatever the writer's):
#: deep enough that a flood on an input, which the node drops on its header, does not push the
#: loop's samples out of the queue before they are taken. A reference lost so, with the
#: generator far ahead, held the controller a second later on the missing sample.
INPUT_DEPTH = 1000
LOOP_INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=INPUT_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
REFERENCE_INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=INPUT_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: The planned path as the controller takes it: latched (a late joiner gets the last one) and
#: with room for copies, which it drops on their bytes.
PATH_INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Observers (monitor, recorder) keep a deep queue of their own so a burst does not overflow it.
OBSERVER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def vector_to_array(msg: TaskVector) -> np.ndarray:
    """TaskVector -> [6] float array (x, y, z, alpha, beta, gamma)."""
    return np.array([msg.x, msg.y, msg.z, msg.alpha, msg.beta, msg.gamma], dtype=float)


def array_to_vector(values) -> TaskVector:
    """[6] array -> TaskVector."""
    x, y, z, alpha, beta, gamma = (float(v) for v in values)
    return TaskVector(x=x, y=y, z=z, alpha=alpha, beta=beta, gamma=gamma)


def stamp_to_step(sec: int, nanosec: int, period_s: float) -> int:
    """Control step index of a stamp (time = step * period)."""
    return int(round((sec + nanosec * 1e-9) / period_s))


def step_to_stamp(step: int, period_s: float) -> tuple[int, int]:
    """(sec, nanosec) of control step ``step``, computed in integer nanoseconds (no drift)."""
    period_ns = int(round(period_s * 1e9))
    total = int(step) * period_ns
    return total // 1_000_000_000, total % 1_000_000_000


def readings_mm_from_joint_positions(positions_m) -> np.ndarray:
    """Scale readings in mm from JointState positions in metres: back to whole micrometre counts
    first, so the readings are exactly count * 0.001 mm, as ``scales.quantise_mm`` makes them."""
    counts = np.rint(np.asarray(positions_m, dtype=float) * SCALE_COUNTS_PER_METRE)
    return counts * 1e-3


def finite(values) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def make_executor():
    """The executor the nodes spin in: rclpy's EventsExecutor where this rclpy has it (Jazzy's
    7.1 line does, as rclpy.experimental), which dispatches in C++ and cuts the per-message
    overhead of the Python wait-set executor several times over; else the SingleThreadedExecutor.
    Set HMT_EXECUTOR=single to force the latter."""
    import os

    from rclpy.executors import SingleThreadedExecutor

    if os.environ.get("HMT_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


class LogThrottle:
    """At most one log line per ``key`` every ``period_s`` (monotonic time), decided before rclpy
    is called: an rclpy log call costs about 1 ms even when its own ``throttle_duration_sec``
    suppresses it (it looks up its caller on the stack; measured here), so a flood of bad input
    logged per message took most of a core from the control loop. A suppressed line costs a
    dict lookup; ``suppressed`` counts them."""

    def __init__(self, logger, period_s: float = 1.0, clock=None) -> None:
        import time

        self.logger, self.period_s = logger, period_s
        self.clock = clock or time.monotonic
        self.next_at: dict[str, float] = {}
        self.suppressed = 0

    def __call__(self, level: str, key: str, text) -> bool:
        """Log ``text`` (a string, or a callable making it) at ``level`` unless ``key`` was
        logged less than ``period_s`` ago; True if it was logged."""
        now = self.clock()
        if now < self.next_at.get(key, -math.inf):
            self.suppressed += 1
            return False
        self.next_at[key] = now + self.period_s
        message = text() if callable(text) else text
        # One call site per severity: rclpy refuses a call site whose severity changes
        # ("Logger severity cannot be changed between calls").
        if level == "error":
            self.logger.error(message)
        elif level == "warning":
            self.logger.warning(message)
        else:
            self.logger.info(message)
        return True


def declare_machine(node):
    """Declare ``machine_file`` (read-only; '' = the installed config/machine.yaml) on ``node``
    and return the :class:`~hybrid_mt_control.machine.MachineConfig` it names."""
    from rcl_interfaces.msg import ParameterDescriptor

    from hybrid_mt_control.machine import load_machine

    path = node.declare_parameter(
        "machine_file",
        "",
        ParameterDescriptor(
            description="machine description (config/machine.yaml form) whose values are this "
            "node's "
            "defaults and whose limits its limit parameters may not exceed; '' = the "
            "installed share/hybrid_mt_control/config/machine.yaml",
            read_only=True,
        ),
    ).value
    return load_machine(path)


def declare_limit(node, name: str, machine_value, description: str, low=0.0):
    """Declare a limit parameter: default the machine's value, accepted in [low, machine value]
    only, so a parameter file or a launch argument can tighten a limit but never loosen it (a
    looser value is refused when the node starts). Read-only: a limit does not change under a
    running machine."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    descriptor = ParameterDescriptor(
        description=f"{description} (at most the machine's {machine_value:g})", read_only=True
    )
    if isinstance(machine_value, int):
        descriptor.integer_range = [
            IntegerRange(from_value=int(low), to_value=machine_value, step=1)
        ]
    else:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(machine_value), step=0.0)
        ]
    return node.declare_parameter(name, machine_value, descriptor).value


def apply_process_niceness(node) -> int:
    """Declare ``process_niceness`` (int, -20..19, default 0) on ``node`` and give every thread
    of this process that nice value; returns the value in effect.

    A control loop sharing its cores with other work runs ahead of it at a negative value, as
    machine-tool integrators run their controllers; below 0 needs CAP_SYS_NICE (root, or a
    raised ``ulimit -e``). Without it the node says so and runs at its present nice value.
    """
    import os

    from rcl_interfaces.msg import IntegerRange, ParameterDescriptor

    if node.has_parameter("process_niceness"):  # declared (and checked) from the node's table
        wanted = node.get_parameter("process_niceness").value
    else:
        wanted = node.declare_parameter(
            "process_niceness",
            0,
            ParameterDescriptor(
                description="nice value of this node's process, all threads (-20..19; below 0 "
                "needs CAP_SYS_NICE)",
                read_only=True,
                integer_range=[IntegerRange(from_value=-20, to_value=19, step=1)],
            ),
        ).value
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if wanted == current:
        return current
    try:
        for tid in os.listdir("/proc/self/task"):  # nice is per thread on Linux
            os.setpriority(os.PRIO_PROCESS, int(tid), wanted)
    except PermissionError:
        node.get_logger().warning(
            f"process_niceness {wanted} needs CAP_SYS_NICE (root or ulimit -e); "
            f"running at nice {current}"
        )
        return current
    except (FileNotFoundError, ProcessLookupError):
        os.setpriority(os.PRIO_PROCESS, 0, wanted)  # no /proc: this thread at least
    return wanted


#: How this process is scheduled, as apply_process_scheduling left it (key -> text): on every
#: /diagnostics status of its nodes, so a refused priority or CPU is seen where health is read.
PROCESS_SCHEDULING: dict[str, str] = {}


def _declared_int(node, name: str, default: int) -> int:
    return node.get_parameter(name).value if node.has_parameter(name) else default


def _each_thread(apply) -> None:
    """``apply(thread id)`` for every thread of this process (a thread that ended meanwhile is
    skipped); without /proc, this thread (id 0)."""
    import os

    try:
        threads = [int(tid) for tid in os.listdir("/proc/self/task")]
    except FileNotFoundError:
        threads = [0]
    for tid in threads:
        try:
            apply(tid)
        except ProcessLookupError:
            pass


def apply_process_scheduling(node) -> dict[str, str]:
    """The nice value, the SCHED_FIFO priority (``realtime_priority``) and the CPU
    (``process_cpu``) that ``node``'s parameters ask for, given to every thread of this process
    (threads started later inherit them); what is in effect goes to :data:`PROCESS_SCHEDULING`.
    A setting the host refuses (no CAP_SYS_NICE, no such CPU) is logged and reported, and the
    node runs as it is: a controller still runs unprivileged, and says so."""
    import os

    niceness = apply_process_niceness(node)
    priority = _declared_int(node, "realtime_priority", 0)
    cpu = _declared_int(node, "process_cpu", -1)
    refused = []
    if cpu >= 0:
        try:
            _each_thread(lambda tid: os.sched_setaffinity(tid, {cpu}))
        except OSError as error:
            refused.append(f"process_cpu {cpu}: {error.strerror or error}")
    if priority > 0 and os.sched_getscheduler(0) != os.SCHED_FIFO:
        try:
            _each_thread(
                lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            )
        except PermissionError:
            refused.append(
                f"realtime_priority {priority} needs CAP_SYS_NICE or an rtprio limit (ulimit -r)"
            )
    if os.sched_getscheduler(0) == os.SCHED_FIFO:
        policy = f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
    else:
        policy = f"SCHED_OTHER nice {niceness}"
    PROCESS_SCHEDULING.update(
        scheduling=policy, cpus=",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    )
    if refused:
        PROCESS_SCHEDULING["scheduling_refused"] = "; ".join(refused)
        node.get_logger().warning(f"{'; '.join(refused)}: running {policy}")
    return dict(PROCESS_SCHEDULING)


def run_node(node_class, args=None) -> None:
    """main() of every node: init, build the node, spin until Ctrl-C or shutdown, clean up."""
    run_nodes([("", node_class)], args)


def run_nodes(named_classes, args=None) -> None:
    """main() of a process of one node or of several (the composed graph): init, build each node
    of ``named_classes`` ((name, node class) pairs) in order, spin them all in one executor until
    Ctrl-C or shutdown, clean up. A start-up refusal begins with the name, if it is not ''."""
    import faulthandler
    import gc
    import signal

    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    # `kill -USR1 <pid>` writes every thread's Python stack to the node's stderr (its log): how a
    # node that does not exit, or a stalled loop, is diagnosed without stopping it.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    init_or_refuse(args)
    nodes = []
    executor = None
    try:
        for name, node_class in named_classes:
            try:
                nodes.append(node_class())
            except (
                ValueError,
                InvalidParameterValueException,
                InvalidParameterTypeException,
            ) as e:
                # A bad setting: one line naming it, before the node publishes anything.
                reason = startup_refusal(e)
                refuse(f"{name}: {reason}" if name else reason)
        for node in nodes:
            apply_process_scheduling(node)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # Everything built so far lives as long as the nodes: move it out of the collector's
        # reach, so that a full collection during a control period scans only what came later.
        gc.collect()
        gc.freeze()
        # spin_once in a loop, not spin(): the EventsExecutor of rclpy 7.1.6 never dispatches
        # timers from spin() (measured here), while spin_once() works.
        while rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError:
                # SIGINT while the EventsExecutor was handing a message to Python: pybind11
                # cannot convert it once the context is shut down ("Unable to convert call
                # argument"; seen after a flood of input). That is the shutdown, not a fault.
                if rclpy.ok():
                    raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # The executor first: the EventsExecutor dispatches from its own C++ side, and destroying
        # a node whose handles it still holds can hang the process past SIGINT and SIGTERM.
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        end_process_middleware(nodes)


def refuse(reason: str) -> NoReturn:
    """End a node that was not started: ``<exe>: not started: <reason>`` on stderr, exit 2.

    At once (``os._exit``), without the middleware's teardown: the node has published nothing
    and opened nothing, and deleting its half-built participant can spin in Fast DDS (see
    exit_deadline; seen here under load), after which the deadline's stack dump and exit status
    would bury the one line."""
    import os
    import sys

    print(f"{os.path.basename(sys.argv[0])}: not started: {reason}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(2)


def startup_refusal(error: Exception) -> str:
    """One line for an exception raised while a node is built from its parameters: rclpy's type
    refusal ("Trying to set parameter 'seed' to 'abc' of type 'STRING', expecting type
    'INTEGER': seed") is reworded to name the parameter, the value and the type."""
    import re

    text = str(error.args[0] if error.args else error)
    match = re.match(
        r"Trying to set parameter '([^']*)' to '(.*)' of type '(\w+)', expecting type '(\w+)'",
        text,
        re.S,
    )
    if match:
        name, value, _given, expected = match.groups()
        return f"parameter {name} = {value}: must be of type {expected.lower()}"
    return " ".join(str(error).split())


def init_or_refuse(args=None, **kwargs) -> None:
    """rclpy.init, or the one-line refusal (exit 2) when ROS cannot parse the arguments: a
    --params-file that is missing or not YAML, a -p value it cannot parse. rcl logs an error line
    of its own on the way ("Failed to parse global arguments"); it is kept back, so the refusal
    is the only line."""
    import os
    import re
    import sys
    import tempfile

    import rclpy

    argv = sys.argv if args is None else args
    why = params_file_refusal(argv)
    if why:
        refuse(why)
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, **kwargs)
            failed = None
        except RuntimeError as error:  # rclpy's RCLError
            failed = error
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if failed is None:
            held.seek(0)
            sys.stderr.buffer.write(held.read())  # a warning on a good start stays visible
            sys.stderr.flush()
            return
    text = str(failed).replace("failed to initialize rcl: ", "")
    text = re.sub(r", at /\S+:\d+", "", text)
    refuse(text)


def params_file_refusal(argv) -> str:
    """'' if every ``--params-file`` in ``argv`` (after --ros-args) reads as a YAML mapping,
    else one sentence naming the file and why not (ROS's own message names neither clearly)."""
    import yaml

    args = list(argv)
    for i, arg in enumerate(args[:-1]):
        if arg != "--params-file":
            continue
        path = args[i + 1]
        try:
            with open(path) as f:
                document = yaml.safe_load(f)
        except OSError as error:
            return f"--params-file {path}: cannot be read ({error.strerror or error})"
        except yaml.YAMLError as error:
            where = getattr(error, "problem_mark", None)
            line = f" at line {where.line + 1}" if where is not None else ""
            return f"--params-file {path}: not YAML{line}"
        if not isinstance(document, dict):
            return f"--params-file {path}: not a parameter file (a mapping of node names)"
    return ""


TEARDOWN_DEADLINE_S = 3.0  # normal: 0.2-1.0 s from SIGINT to exit; the runner waits 5 s


def end_process_middleware(node, status: int = 0) -> None:
    """The last step of a node process: destroy ``node`` (None, a node or a list of nodes) and
    shut rclpy down within
    TEARDOWN_DEADLINE_S, else the process ends with ``status`` and its stacks on stderr
    (exit_deadline explains the Fast DDS spin this bounds). Only for a process that exits next."""
    import rclpy

    from hybrid_mt_control.exit_deadline import arm_exit_deadline

    arm_exit_deadline(TEARDOWN_DEADLINE_S, status)
    for each in node if isinstance(node, (list, tuple)) else [node]:
        if each is not None:
            each.destroy_node()
    rclpy.try_shutdown()


def machine_stamp(last, lockstep: bool = True):
    """The stamp of a node's /diagnostics in machine time: ``last``, the stamp of what the node
    last processed (builtin_interfaces/Time or (sec, nanosec)); before the first, 0 in lockstep
    and None (the node's own clock) otherwise. The loop nodes do not follow /clock (no
    use_sim_time: the launch file says why), so their clocks read wall time even in lockstep."""
    from builtin_interfaces.msg import Time

    if last is None:
        return Time() if lockstep else None
    if isinstance(last, tuple):
        return Time(sec=int(last[0]), nanosec=int(last[1]))
    return Time(sec=int(last.sec), nanosec=int(last.nanosec))


def diagnostic_array(node, status, values: dict | None = None, stamp=None):
    """A /diagnostics message of one status, stamped ``stamp`` (the machine time the node
    knows, see machine_stamp) or, when None, with the node's clock; ``values`` (key -> anything
    printable) are appended to the status's key-value pairs."""
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue

    values = {**(values or {}), **PROCESS_SCHEDULING}
    if values:
        status.values = list(status.values) + [
            KeyValue(key=k, value=str(v)) for k, v in values.items()
        ]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg() if stamp is None else stamp
    return msg
