"""live_view: the graph's topics as a Foxglove scene and plots, served over WebSocket (wiring
only: the scene is hybrid_mt_bringup.scene, its Foxglove form foxglove_view)."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.node import Node

from hybrid_mt_bringup.node_cli import LIVE_VIEW
from hybrid_mt_bringup.scene import GraphView, SceneBuilder
from hybrid_mt_control.graph_interface import (
    OBSERVER_QOS,
    PATH_INPUT_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_PLANNED_PATH,
    run_node,
)
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_parameters import declare_parameters, declared_machine_file
from hybrid_mt_msgs.msg import AxisCommand, ControllerState


class LiveView(Node):
    def __init__(self):
        super().__init__("live_view")
        import foxglove

        from hybrid_mt_bringup.foxglove_view import ViewChannels

        machine = load_machine(declared_machine_file(self, LIVE_VIEW))
        values = declare_parameters(self, LIVE_VIEW, machine)
        self.view = GraphView(
            SceneBuilder(machine.geometry, machine.base_travel_mm, values["trace_samples"])
        )
        try:
            self.server = foxglove.start_server(
                name="hybrid_mt", host=values["host"], port=values["port"]
            )
        except Exception as error:  # the SDK's own error type for a port in use
            raise ValueError(
                f"parameter port = {values['port']}: cannot serve on "
                f"{values['host']}:{values['port']} ({error})"
            ) from None
        self.channels = ViewChannels()
        self.create_subscription(Path, TOPIC_PLANNED_PATH, self.view.on_path, PATH_INPUT_QOS)
        self.create_subscription(AxisCommand, TOPIC_AXIS_COMMAND, self.view.on_axis, OBSERVER_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.view.on_diagnostics, 50)
        self.create_subscription(
            ControllerState, TOPIC_CONTROLLER_STATE, self.on_state, OBSERVER_QOS
        )
        self.get_logger().info(
            f"live_view: Foxglove WebSocket on ws://{values['host']}:{self.server.port}"
        )

    def on_state(self, msg: ControllerState) -> None:
        scene = self.view.on_state(msg)
        if scene is not None:
            self.channels.log(scene)

    def destroy_node(self):
        self.server.stop()
        return super().destroy_node()


def main(args=None):
    run_node(LiveView, args)
