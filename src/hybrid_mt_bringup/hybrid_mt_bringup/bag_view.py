"""bag_view: a recorded run (a rosbag2 bag of the graph's topics) as an MCAP file with the live
view's scene, frame and plot channels beside every recorded topic, so that the Foxglove app
replays it with the shipped layout; optionally the scene at chosen instants as a picture.

    bag_view out/bags/my_run                      # writes out/bags/my_run.view.mcap
    bag_view out/bags/my_run --output run.mcap --png run.png --at 0.1 0.5 1.0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


class BagViewError(Exception):
    """One sentence: why no file was written."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bag_view",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("bag", type=Path, help="bag directory (holding metadata.yaml)")
    parser.add_argument(
        "--output",
        type=Path,
        default=None,
        help="MCAP file to write (must not exist); default: <bag>.view.mcap beside the bag",
    )
    parser.add_argument(
        "--png", type=Path, default=None, help="also draw the scene at --at instants (matplotlib)"
    )
    parser.add_argument(
        "--at",
        type=float,
        nargs="+",
        default=[0.0, 0.5, 1.0],
        help="instants of the picture, as shares of the run (0: first scene, 1: last)",
    )
    parser.add_argument(
        "--machine-file", default="", help="machine description ('' = the installed one)"
    )
    return parser


def write_view(bag: Path, output: Path | None, machine_file: str = "") -> list:
    """Copy every message of ``bag`` into the MCAP ``output`` (its own schema and CDR bytes) and
    log the view's channels from it, one scene per control step; returns the scenes (``output``
    None: the scenes only, no file)."""
    from rosbags.rosbag2 import Reader

    from hybrid_mt_bringup.report.bags import bag_typestore
    from hybrid_mt_bringup.scene import GraphView, SceneBuilder
    from hybrid_mt_control.machine import load_machine

    machine = load_machine(machine_file)
    view = GraphView(SceneBuilder(machine.geometry, machine.base_travel_mm))
    handlers = {
        "/hmt/planned_path": view.on_path,
        "/hmt/axis_command": view.on_axis,
        "/diagnostics": view.on_diagnostics,
    }
    scenes = []
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as error:
        raise BagViewError(f"{bag}: not a readable rosbag2 bag ({error})") from None
    mcap = None if output is None else _McapCopy(output, reader.connections)
    try:
        store = bag_typestore(reader.connections)
        for conn, stamp_ns, raw in reader.messages():
            if mcap is not None:
                mcap.copy(conn, stamp_ns, raw)
            if conn.topic in handlers:
                handlers[conn.topic](store.deserialize_cdr(raw, conn.msgtype))
            elif conn.topic == "/hmt/controller_state":
                scene = view.on_state(store.deserialize_cdr(raw, conn.msgtype))
                if scene is not None:
                    scenes.append(scene)
                    if mcap is not None:
                        mcap.channels.log(scene)
    finally:
        if mcap is not None:
            mcap.close()
        reader.close()
    if not scenes:
        if output is not None:
            output.unlink(missing_ok=True)
        raise BagViewError(f"{bag}: no /hmt/controller_state with a pose to draw")
    return scenes


class _McapCopy:
    """An MCAP file of a bag's topics (their own schemas, CDR bytes as recorded) and the view's
    channels."""

    def __init__(self, output: Path, connections):
        import foxglove

        from hybrid_mt_bringup.foxglove_view import ViewChannels

        self.context = foxglove.Context()
        self.writer = foxglove.open_mcap(str(output), context=self.context)
        self.channels = ViewChannels(self.context)
        self.copies = {
            conn.id: foxglove.Channel(
                conn.topic,
                schema=foxglove.Schema(
                    name=conn.msgtype, encoding="ros2msg", data=(conn.msgdef.data or "").encode()
                ),
                message_encoding="cdr",
                context=self.context,
            )
            for conn in connections
        }

    def copy(self, conn, stamp_ns: int, raw) -> None:
        self.copies[conn.id].log(bytes(raw), log_time=stamp_ns)

    def close(self) -> None:
        self.writer.close()


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    bag = args.bag
    output = args.output or bag.with_name(bag.name + ".view.mcap")
    try:
        if not (bag / "metadata.yaml").is_file():
            raise BagViewError(f"{bag}: not a bag directory (no metadata.yaml)")
        for path in (output, args.png):
            if path is not None and path.exists():
                raise BagViewError(f"{path}: exists already (never overwritten)")
        if any(not 0.0 <= t <= 1.0 for t in args.at):
            raise BagViewError(f"--at {args.at}: each instant must be a share in [0, 1]")
        scenes = write_view(bag, output, args.machine_file)
        if args.png is not None:
            from hybrid_mt_bringup.scene_plot import render_scenes

            picked = [scenes[round(t * (len(scenes) - 1))] for t in args.at]
            render_scenes(picked, args.png)
    except BagViewError as error:
        print(f"bag_view: error: {error}", file=sys.stderr)
        return 2
    print(f"bag_view: wrote {output} ({len(scenes)} scenes)")
    if args.png is not None:
        print(f"bag_view: wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
