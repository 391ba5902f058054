"""The GA nodes' parameter tables and console scripts (light: no ROS, no numba).

``mu_allocator`` and ``gain_tuner`` start here: ``--help`` prints the node's table
(hybrid_mt_control.node_parameters.help_text) without importing the node; otherwise the node's
module runs. The nodes declare their parameters from these tables.
"""

from __future__ import annotations

from hybrid_mt_control.node_cli import MACHINE_FILE, PROCESS_SCHEDULING
from hybrid_mt_control.node_parameters import NodeSpec, Param, launch
from hybrid_mt_control.parameter_choices import ALLOCATION_PROFILES, ALLOCATION_STRATEGIES

MU_ALLOCATOR = NodeSpec(
    executable="mu_allocator",
    package="hybrid_mt_ga",
    summary="The allocation service: for each period's motion, the mu = (mu_x, mu_y) that "
    "shares the x-y motion between the hexapod and the XY base (Eq. 14: the GA, by default "
    "with the recommended options, the exact optimum or a fixed value).",
    topics=(
        "serves /hmt/allocate_motion (hybrid_mt_msgs/AllocateMotion)",
        "publishes /diagnostics",
    ),
    params=(
        Param(
            "strategy",
            "string",
            "default allocation strategy (a request may name another)",
            default="ga",
            choices=ALLOCATION_STRATEGIES,
        ),
        Param(
            "seed",
            "int",
            "seed of the GA's per-step random streams",
            default=1,
            low=0,
            high=2**31 - 1,
        ),
        Param(
            "fixed_mu",
            "double[]",
            "(mu_x, mu_y) of the fixed strategy",
            default=[1.0, 1.0],
            length=2,
            low=0.0,
            high=1.0,
        ),
        Param(
            "profile",
            "string",
            "the GA's options: recommended (warm start, mu-change penalty w = 1000: "
            "allocation.RECOMMENDED_GA_OPTIONS), paper (Table 8 as published) or custom "
            "(warm_start and change_weight below)",
            machine="mu_allocator.profile",
            choices=ALLOCATION_PROFILES,
        ),
        Param(
            "warm_start",
            "bool",
            "GA, profile custom only: the previous mu and (1, 1) in the initial population "
            "(not the paper's)",
            default=False,
        ),
        Param(
            "change_weight",
            "double",
            "GA, profile custom only: weight of the penalty on |mu(n) - mu(n-1)| times the "
            "step, added to Eq. 14 (0: the paper's)",
            default=0.0,
            low=0.0,
            high=1e6,
        ),
        MACHINE_FILE,
        *PROCESS_SCHEDULING,
    ),
    module="hybrid_mt_ga.mu_allocator_node:main",
)

GAIN_TUNER = NodeSpec(
    executable="gain_tuner",
    package="hybrid_mt_ga",
    summary="The offline loop-wise gain tuner (the GA over the closed-loop simulator, as "
    "tune_offline) as an action server: one goal at a time, feedback per generation, cancel "
    "returns the best so far.",
    topics=(
        "serves the action /hmt/tune_gains (hybrid_mt_msgs/TuneGains)",
        "publishes /diagnostics",
    ),
    params=(
        Param(
            "orientation_weight_mm_per_rad",
            "double",
            "weight of the orientation IAE (mm per rad) in the cost of trajectories moving "
            "position and orientation; 0 = the platform radius",
            default=0.0,
            low=0.0,
            high=1e6,
        ),
    ),
    notes="docs/tuning-action.md is the action's contract; tune_gains is its client.",
    module="hybrid_mt_ga.gain_tuner_node:main",
)


def mu_allocator() -> None:
    launch(MU_ALLOCATOR)


def gain_tuner() -> None:
    launch(GAIN_TUNER)
