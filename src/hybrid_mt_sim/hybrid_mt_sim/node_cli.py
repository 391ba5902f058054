"""The simulated card drivers' parameter tables and console scripts (light: no ROS, no numba).

``pci8134_sim`` and ``pci8134_sim_ideal`` start here: ``--help`` prints the node's table
(hybrid_mt_control.node_parameters.help_text) without importing the node; otherwise the node's
module runs. The nodes declare their parameters from these tables.
"""

from __future__ import annotations

import dataclasses

from hybrid_mt_control.node_cli import (
    CONTROL_PERIOD,
    MACHINE_FILE,
    PROCESS_SCHEDULING,
    clock_mode,
    limit,
)
from hybrid_mt_control.node_parameters import MACHINE, NodeSpec, Param, launch

TOPICS = (
    "subscribes /hmt/axis_command (hybrid_mt_msgs/AxisCommand)",
    "publishes /hmt/joint_states (sensor_msgs/JointState), /diagnostics, /clock (lockstep)",
    "serves /hmt/start (std_srvs/Trigger; lockstep with lockstep_autostart false)",
)

CARD_CYCLE = Param(
    "card_cycle_s",
    "double",
    "PCI-8134 pulse cycle, s",
    machine="pci8134_sim.card_cycle_s",
    low=0.001,
    high=1.0,
)

PCI8134_SIM = NodeSpec(
    executable="pci8134_sim",
    package="hybrid_mt_sim",
    summary="The simulated PCI-8134 card driver: the identified axis plants (Eq. 15-17), the "
    "card's pulse cycle, 1 um optical scales, soft limits and the command watchdog; in lockstep "
    "it owns /clock and advances when the control instant's command is in.",
    topics=TOPICS,
    params=(
        clock_mode("lockstep (this node owns /clock) or realtime (wall timers)"),
        MACHINE_FILE,
        CONTROL_PERIOD,
        CARD_CYCLE,
        Param(
            "scale_resolution_mm",
            "double",
            "optical scale resolution, mm",
            machine="pci8134_sim.scale_resolution_mm",
            low=1e-6,
            high=0.1,
        ),
        limit(
            "max_command",
            "pci8134_sim.max_command",
            "largest |command| per axis the card accepts, card units",
        ),
        Param(
            "start_trajectory",
            "string",
            "start at the first sample of this trajectory (one, two, three or a trajectory CSV "
            "path), or '' to start at initial_platform_pose / initial_base_xy_mm",
            default="three",
        ),
        Param(
            "initial_platform_pose",
            "double[]",
            "platform pose at power-up when start_trajectory is '': x, y, z mm, alpha, beta, "
            "gamma rad",
            length=6,
            default_note="the machine's home pose",
        ),
        Param(
            "initial_base_xy_mm",
            "double[]",
            "base position at power-up when start_trajectory is '', mm",
            default=[0.0, 0.0],
            length=2,
            low=-1000.0,
            high=1000.0,
        ),
        Param(
            "lockstep_resend_s",
            "double",
            "lockstep: re-send the waiting instant after this wall time, s",
            default=0.2,
            low=0.01,
            high=10.0,
        ),
        limit(
            "base_travel_mm",
            "pci8134_sim.base_travel_mm",
            "soft limit: base travel either side of its start, mm",
        ),
        # Tighter is a wider margin: at least the machine's.
        Param(
            "soft_limit_margin_mm",
            "double",
            "soft limits act this far inside the stroke ends and the base travel, mm (at least "
            "the machine's)",
            machine="pci8134_sim.soft_limit_margin_mm",
            low=MACHINE,
            high=10.0,
        ),
        Param(
            "lockstep_autostart",
            "bool",
            "lockstep: start at once; false: wait for a call of the /hmt/start service "
            "(std_srvs/Trigger), so observers can connect before instant 0",
            default=True,
        ),
        Param(
            "command_wait_s",
            "double",
            "realtime: wall time the tick of a control instant waits for its command, s",
            machine="pci8134_sim.command_wait_s",
            low=0.0,
            high=0.1,
        ),
        # Tighter is shorter; 0 (never) only where the machine's file says 0.
        Param(
            "command_timeout_s",
            "double",
            "realtime: write a zero command to the card when no command has been accepted for "
            "this long, s (ignored in lockstep; at most the machine's)",
            machine="pci8134_sim.command_timeout_s",
            low=0.001,
            high=MACHINE,
        ),
        *PROCESS_SCHEDULING,
    ),
    module="hybrid_mt_sim.pci8134_sim_node:main",
)

#: The same node with an ideal card: card_cycle_s is replaced by control_period_s.
PCI8134_SIM_IDEAL = dataclasses.replace(
    PCI8134_SIM,
    executable="pci8134_sim_ideal",
    summary="pci8134_sim with an ideal card: the card cycle is the control period (every "
    "command latched at the instant it arrives and held one period), to show what the "
    "PCI-8134's 50 ms pulse cycle costs.",
    params=tuple(
        dataclasses.replace(
            p,
            read_only=False,
            description="the card cycle actually simulated, s: any value given is replaced by "
            "control_period_s",
        )
        if p.name == "card_cycle_s"
        else p
        for p in PCI8134_SIM.params
    ),
    module="hybrid_mt_sim.ideal_card_node:main",
)


def pci8134_sim() -> None:
    launch(PCI8134_SIM)


def pci8134_sim_ideal() -> None:
    launch(PCI8134_SIM_IDEAL)
