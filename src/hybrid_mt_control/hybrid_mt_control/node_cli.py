"""The control nodes' parameter tables and console scripts (light: no ROS, no numba).

``trajectory_generator``, ``ccpm_controller`` and ``ik_splitter`` start here: ``--help`` prints
the node's table (node_parameters.help_text) without importing the node; otherwise the node's
module runs. The nodes declare their parameters from these tables (declare_parameters).
"""

from __future__ import annotations

from hybrid_mt_control.node_parameters import MACHINE, NodeSpec, Param, launch
from hybrid_mt_control.parameter_choices import (
    ALLOCATION_INPUTS,
    ALLOCATION_STRATEGIES,
    CLOCK_MODES,
    CONTROL_LEVELS,
    SPLITS,
)

MACHINE_FILE = Param(
    "machine_file",
    "string",
    "machine description (config/machine.yaml form) whose values are this node's defaults and "
    "whose limits its limit parameters may not exceed; '' = the installed "
    "share/hybrid_mt_control/config/machine.yaml",
    default="",
)
PROCESS_NICENESS = Param(
    "process_niceness",
    "int",
    "nice value of this node's process, all threads (below 0 needs CAP_SYS_NICE)",
    default=0,
    low=-20,
    high=19,
)
REALTIME_PRIORITY = Param(
    "realtime_priority",
    "int",
    "SCHED_FIFO priority of this node's process, all threads (0: the normal scheduler; 1-98 "
    "needs CAP_SYS_NICE or an rtprio limit; for a realtime clock only: a lockstep graph runs "
    "flat out and would starve the host)",
    default=0,
    low=0,
    high=98,
)
PROCESS_CPU = Param(
    "process_cpu",
    "int",
    "the CPU this node's process runs on, all threads (-1: any)",
    default=-1,
    low=-1,
    high=1023,
)
#: How a loop node's process is scheduled (graph_interface.apply_process_scheduling).
PROCESS_SCHEDULING = (PROCESS_NICENESS, REALTIME_PRIORITY, PROCESS_CPU)
CONTROL_PERIOD = Param(
    "control_period_s",
    "double",
    "control period T, s",
    machine="/**.control_period_s",
    low=0.001,
    high=1.0,
)


def clock_mode(description: str) -> Param:
    return Param("clock_mode", "string", description, default="lockstep", choices=CLOCK_MODES)


def limit(name: str, key: str, description: str, low: float = 0.0, kind: str = "double") -> Param:
    """A limit: default the machine's value, accepted in [low, machine value] (tighter only)."""
    return Param(name, kind, description, machine=key, low=low, high=MACHINE)


TRAJECTORY_GENERATOR = NodeSpec(
    executable="trajectory_generator",
    package="hybrid_mt_control",
    summary="The reference trajectory, one sample per control period (lockstep: on /clock; "
    "realtime: a wall timer). The trajectory is checked sample by sample at start; an "
    "unreachable one is refused with its first bad sample.",
    topics=(
        "publishes /hmt/reference (hybrid_mt_msgs/TaskSpaceReference)",
        "publishes /hmt/planned_path (nav_msgs/Path, latched)",
        "subscribes /clock (lockstep)",
    ),
    params=(
        Param(
            "trajectory",
            "string",
            "one, two, three (the paper's, Sec. 4.4), a CSV path with columns "
            "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad, or a part program (.ngc, .nc, "
            ".gcode, .tap; docs/part-programs.md)",
            default="three",
        ),
        MACHINE_FILE,
        CONTROL_PERIOD,
        Param(
            "duration_s",
            "double",
            "duration of a paper trajectory, s",
            default=10.0,
            low=0.1,
            high=3600.0,
        ),
        clock_mode("lockstep (follow /clock) or realtime (wall timer)"),
        Param(
            "lookahead_samples",
            "int",
            "samples published ahead of the current instant",
            default=10,
            low=0,
            high=50,
        ),
        *PROCESS_SCHEDULING,
    ),
    module="hybrid_mt_control.trajectory_generator_node:main",
)

CCPM_CONTROLLER = NodeSpec(
    executable="ccpm_controller",
    package="hybrid_mt_control",
    summary="The CCPM controller (Sec. 3): forward kinematics of the scale readings, contour "
    "errors, the CCPM law per period; HOLD on e-stop, following error, FK failure, lost "
    "feedback. Load the tuner's gains YAML with --params-file.",
    topics=(
        "subscribes /hmt/reference, /hmt/joint_states, /hmt/planned_path, /hmt/estop",
        "publishes /hmt/motion_command, /hmt/controller_state, /hmt/platform_pose, /diagnostics",
        "services /hmt/emergency_stop, /hmt/reset (std_srvs/Trigger)",
    ),
    params=(
        Param("max_gain", "double", "largest accepted value of any gain", default=1e5, low=0.0),
        *(
            Param(
                name,
                "double[]",
                f"{name} gains for x, y, z, alpha, beta, gamma, each in [0, max_gain]",
                default=[0.0] * 6,
                length=6,
                low=0.0,
                read_only=False,
            )
            for name in ("kc", "ke", "kv")
        ),
        Param(
            "kp",
            "double[]",
            "kp: proportional gains on the tracking error P_f - P_a for x, y, z, alpha, beta, "
            "gamma (card units per mm or rad), each in [0, max_gain]; a departure from the paper "
            "(law profile tracking_p), kept at every control level; zero is the paper's law",
            default=[0.0] * 6,
            length=6,
            low=0.0,
            read_only=False,
        ),
        Param(
            "control_level",
            "string",
            "US, CCS or CCPM (Table 1: the level zeroes the gains it does not use)",
            default="CCPM",
            choices=CONTROL_LEVELS,
            read_only=False,
        ),
        MACHINE_FILE,
        CONTROL_PERIOD,
        clock_mode("lockstep (process when reference and readings of a step are in) or realtime"),
        Param(
            "curvature_term",
            "bool",
            "add the curvature term to the contour-error estimate",
            machine="ccpm_controller.curvature_term",
        ),
        Param(
            "scale_resolution_mm",
            "double",
            "optical scale resolution, mm (readings are whole counts of it)",
            machine="pci8134_sim.scale_resolution_mm",
            low=1e-6,
            high=0.1,
        ),
        limit(
            "max_following_error_mm",
            "ccpm_controller.max_following_error_mm",
            "following-error trip: |P_f - P_a| position bound, mm",
            low=1e-3,
        ),
        limit(
            "max_following_error_rad",
            "ccpm_controller.max_following_error_rad",
            "following-error trip: orientation bound, rad",
            low=1e-6,
        ),
        limit(
            "feedback_timeout_periods",
            "ccpm_controller.feedback_timeout_periods",
            "realtime: HOLD when no scale reading came for this many periods",
            low=1,
            kind="int",
        ),
        limit(
            "reference_timeout_periods",
            "ccpm_controller.reference_timeout_periods",
            "HOLD when this many periods in a row find no reference sample (each commands zero "
            "motion)",
            low=1,
            kind="int",
        ),
        Param(
            "lockstep_feedback_timeout_s",
            "double",
            "lockstep: HOLD when no scale reading came for this wall time, s",
            default=10.0,
            low=0.1,
            high=3600.0,
        ),
        Param(
            "resume_blend_s",
            "double",
            "after a reset, time over which the reference blends from the actual pose back "
            "onto the path, s",
            default=1.0,
            low=0.0,
            high=60.0,
        ),
        Param(
            "start_handshake",
            "bool",
            "realtime: before step 0, command zero motion until the card driver reports on "
            "/diagnostics (commands_accepted > 0) that commands reach it",
            default=True,
        ),
        *PROCESS_SCHEDULING,
    ),
    module="hybrid_mt_control.ccpm_controller_node:main",
)

IK_SPLITTER = NodeSpec(
    executable="ik_splitter",
    package="hybrid_mt_control",
    summary="Splits each motion command between the hexapod's legs and the XY base with the "
    "allocation mu (asked of /hmt/allocate_motion within a budget, else mu = (1, 1)), inverse "
    "kinematics and the per-period speed limits.",
    topics=(
        "subscribes /hmt/motion_command; calls /hmt/allocate_motion",
        "publishes /hmt/axis_command, /diagnostics",
    ),
    params=(
        Param(
            "use_allocation",
            "bool",
            "ask the allocation service; false: mu = (1, 1) always",
            default=True,
        ),
        Param(
            "allocation_strategy",
            "string",
            "strategy asked of the service: '' (its default), ga, exact or fixed",
            default="",
            choices=("",) + ALLOCATION_STRATEGIES,
        ),
        Param(
            "allocation_budget_s",
            "double",
            "wall time the service may take before the fallback mu = (1, 1) is used, s",
            default=0.005,
            low=0.0,
            high=60.0,
        ),
        Param(
            "allocation_retry_s",
            "double",
            "re-send an unanswered allocation request after this wall time, s, while "
            "allocation_budget_s lasts (0: never); Fast DDS drops an answer whose response "
            "path is not matched yet, and the service is deterministic per step",
            default=0.25,
            low=0.0,
            high=60.0,
        ),
        Param(
            "allocation_probe_s",
            "double",
            "once a request has timed out, the following periods take the fallback at once and "
            "the service is probed every this long (wall time), s; the first answer to a probe "
            "brings it back",
            default=1.0,
            low=0.01,
            high=60.0,
        ),
        MACHINE_FILE,
        limit(
            "max_leg_command",
            "ik_splitter.max_leg_command",
            "largest |leg command| per period, card units",
        ),
        limit(
            "max_base_command",
            "ik_splitter.max_base_command",
            "largest |base command| per period, card units",
        ),
        Param(
            "allocation_input",
            "string",
            "step the allocation is asked for: command (the controller's, Sec. 4.3 step 5) or "
            "reference (the planned increment, Eq. 8)",
            machine="ik_splitter.allocation_input",
            choices=ALLOCATION_INPUTS,
        ),
        Param(
            "split",
            "string",
            "platform's x-y share: plant_normalised (converted with the plants' velocity gains) "
            "or literal (Eq. 24-26 in card units)",
            machine="ik_splitter.split",
            choices=SPLITS,
        ),
        limit(
            "platform_xy_band_mm",
            "ik_splitter.platform_xy_band_mm",
            "the allocation keeps the platform's x-y offset within +/- this, mm; outside it a "
            "period is a stop",
        ),
        *PROCESS_SCHEDULING,
    ),
    module="hybrid_mt_control.ik_splitter_node:main",
)


def trajectory_generator() -> None:
    launch(TRAJECTORY_GENERATOR)


def ccpm_controller() -> None:
    launch(CCPM_CONTROLLER)


def ik_splitter() -> None:
    launch(IK_SPLITTER)
