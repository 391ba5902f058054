"""The recorder's parameter table, its start-up policy and its console script (light: no ROS).

``recorder --help`` prints the table (hybrid_mt_control.node_parameters.help_text) without
importing the node (rosbags, rclpy); otherwise recorder_node runs. The node declares its
parameters from this table and refuses a bad ``output`` / ``topics`` with
:func:`recorder_refusal` before it opens a bag or subscribes; a launch preflight can call the
same function.
"""

from __future__ import annotations

from pathlib import Path

from hybrid_mt_control.node_cli import MACHINE_FILE
from hybrid_mt_control.node_parameters import NodeSpec, Param, launch

RECORDER = NodeSpec(
    executable="recorder",
    package="hybrid_mt_bringup",
    summary="Records the graph's topics into a rosbag2 bag (MCAP storage, bag format 9, as "
    "Jazzy's rosbag2 writes it) with the pure-Python rosbags library; SIGINT/SIGTERM drain, "
    "close the bag and write counts.json.",
    topics=("subscribes every /hmt topic, /clock and /diagnostics (or the topics parameter)",),
    params=(
        Param(
            "output",
            "string",
            "bag directory; must not exist (a bag is never overwritten); '' = "
            "out/bags/run_<timestamp>",
            default="",
        ),
        Param(
            "topics",
            "string[]",
            "topics to record (absolute names); a topic outside the graph's table is "
            "subscribed once its type shows up",
            default_note="every topic of the graph",
        ),
        Param(
            "use_sim_time",
            "bool",
            "log time from /clock (lockstep: machine time), else wall time",
            default=False,
        ),
    ),
    notes="Parameters metadata.<key> (any type) are stored verbatim in the bag's custom_data "
    "as hmt.<key>; a readable metadata.gains_file also stores its gains as hmt.gains.",
    module="hybrid_mt_bringup.recorder_node:main",
)


LIVE_VIEW = NodeSpec(
    executable="live_view",
    package="hybrid_mt_bringup",
    summary="A live 3D view and plots of the machine for the Foxglove app (foxglove-sdk): a "
    "WebSocket server (Foxglove protocol) logging the scene (table, travel, platform, legs "
    "coloured by stroke margin, tool, path, trace coloured by the true contour error), the "
    "frames and a plot channel, from the graph's topics (docs/live-view.md). An observer: the "
    "loop does not wait for it.",
    topics=(
        "subscribes /hmt/controller_state, /hmt/planned_path, /hmt/axis_command, /diagnostics",
        "serves /hmt_view/scene (foxglove.SceneUpdate), /hmt_view/transforms "
        "(foxglove.FrameTransforms), /hmt_view/plot (JSON)",
    ),
    params=(
        Param("host", "string", "address the WebSocket server listens on", default="127.0.0.1"),
        Param("port", "int", "port of the WebSocket server", default=8765, low=1, high=65535),
        Param(
            "trace_samples",
            "int",
            "tool positions kept in the drawn trace",
            default=5000,
            low=2,
            high=1_000_000,
        ),
        MACHINE_FILE,
    ),
    module="hybrid_mt_bringup.live_view_node:main",
)


def recorder_refusal(output: str, topics=()) -> str:
    """'' if the recorder may start with this ``output`` (bag directory, '' = a new timestamped
    one) and ``topics``, else one sentence naming the parameter, the value and the rule."""
    if output:
        path = Path(output)
        if path.exists() or path.is_symlink():
            return (
                f"parameter output = {output!r}: {path} exists already (a bag is never "
                "overwritten; give a new directory)"
            )
        for parent in path.parents:
            if parent.exists() and not parent.is_dir():
                return f"parameter output = {output!r}: {parent} is not a directory"
    for topic in topics:
        if not isinstance(topic, str) or not topic.startswith("/") or topic.strip() != topic:
            return f"parameter topics: {topic!r} is not an absolute topic name"
    return ""


def recorder() -> None:
    launch(RECORDER)


def live_view() -> None:
    launch(LIVE_VIEW)
