"""What the report reproduces: its runs (trajectories, levels, allocation strategies) and the
values published in Chin & Chen (2007), Tables 3, 5, 7, 9, 10, 11, kept apart from anything
measured here."""

TRAJECTORIES = ("one", "two", "three")
LEVEL_ORDER = ("US", "CCS", "CCPM")
STRATEGY_ORDER = ("fixed", "ga", "exact")
STRATEGY_LABEL = {"fixed": "CCPM (mu = 1, 1)", "ga": "CCPM (GA)", "exact": "CCPM (exact)"}
STRATEGY_SHORT = {
    "fixed": "without allocation (mu = 1, 1)",
    "ga": "GA allocation (Table 8)",
    "exact": "exact optimum",
}
AXES = ("x", "y", "z", "alpha", "beta", "gamma")
#: Axes the paper's tables list per trajectory.
TABLE_AXES = {
    "one": ("x", "y", "z"),
    "two": ("alpha", "beta", "gamma"),
    "three": ("x", "y", "z", "alpha", "beta", "gamma"),
}
#: What each trajectory moves: the quantities whose contour error the paper reports.
MOVES = {"one": ("position",), "two": ("orientation",), "three": ("position", "orientation")}
TABLE_OF = {"one": "Table 3", "two": "Table 5", "three": "Table 7"}
ONLINE_BUDGET_MS = 20.0
DEFAULT_DURATION_S = 10.0
#: Numbers below this are round-off (orientation errors of a trajectory without rotation).
NEGLIGIBLE = 1e-9

# ---------------------------------------------------------------------------------------------
# PAPER DATA: the values published in Chin & Chen (2007), copied from its Tables 3, 5, 7, 9, 10,
# 11. They are the reference the measurements are compared with, not measurements of this stack.
# The paper states no units for its gains (command units of its own card) nor for IAE / Er,max
# (read here as mm for position and rad for orientation).
# ---------------------------------------------------------------------------------------------
PAPER_LEVELS = {
    "one": {  # Table 3
        "US": {
            "kv": {"x": 0, "y": 0, "z": 0},
            "ke": {"x": 0, "y": 0, "z": 0},
            "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
            "iae_position": 7.0059,
            "er_max_position": 15.0577,
        },
        "CCS": {
            "kv": {"x": 0, "y": 0, "z": 0},
            "ke": {"x": 1.9197, "y": 1.9286, "z": 1.8181},
            "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
            "iae_position": 0.1085,
            "er_max_position": 0.3994,
        },
        "CCPM": {
            "kv": {"x": 1967, "y": 1700.2, "z": 1237.9},
            "ke": {"x": 1.9197, "y": 1.9286, "z": 1.8181},
            "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
            "iae_position": 0.0972,
            "er_max_position": 0.3737,
        },
    },
    "two": {  # Table 5
        "US": {
            "kv": {"alpha": 0, "beta": 0, "gamma": 0},
            "ke": {"alpha": 0, "beta": 0, "gamma": 0},
            "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
            "iae_orientation": 0.0231,
            "er_max_orientation": 0.0444,
        },
        "CCS": {
            "kv": {"alpha": 0, "beta": 0, "gamma": 0},
            "ke": {"alpha": 1.9928, "beta": 1.8912, "gamma": 0},
            "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
            "iae_orientation": 0.0082,
            "er_max_orientation": 0.0193,
        },
        "CCPM": {
            "kv": {"alpha": 39.583, "beta": 39.991, "gamma": 0},
            "ke": {"alpha": 1.9928, "beta": 1.8912, "gamma": 0},
            "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
            "iae_orientation": 0.0014,
            "er_max_orientation": 0.006,
        },
    },
    "three": {  # Table 7
        "US": {
            "kv": dict.fromkeys(AXES, 0),
            "ke": dict.fromkeys(AXES, 0),
            "kc": {
                "x": 0.000498,
                "y": 0.000473,
                "z": 0.000130,
                "alpha": 1.9996,
                "beta": 0.2905,
                "gamma": 0,
            },
            "iae_position": 2.8384,
            "er_max_position": 6.9873,
            "iae_orientation": 0.0355,
            "er_max_orientation": 0.099,
        },
        "CCS": {
            "kv": dict.fromkeys(AXES, 0),
            "ke": {
                "x": 1.9701,
                "y": 1.6925,
                "z": 1.7192,
                "alpha": 0.0071,
                "beta": 0.0194,
                "gamma": 0,
            },
            "kc": {
                "x": 0.000498,
                "y": 0.000473,
                "z": 0.000130,
                "alpha": 1.9996,
                "beta": 0.2905,
                "gamma": 0,
            },
            "iae_position": 0.0839,
            "er_max_position": 0.3345,
            "iae_orientation": 0.0355,
            "er_max_orientation": 0.093,
        },
        "CCPM": {
            "kv": {
                "x": 954.8721,
                "y": 802.3184,
                "z": 760.4721,
                "alpha": 2.3056,
                "beta": 3.8527,
                "gamma": 0,
            },
            "ke": {
                "x": 1.9701,
                "y": 1.6925,
                "z": 1.7192,
                "alpha": 0.0071,
                "beta": 0.0194,
                "gamma": 0,
            },
            "kc": {
                "x": 0.000498,
                "y": 0.000473,
                "z": 0.000130,
                "alpha": 1.9996,
                "beta": 0.2905,
                "gamma": 0,
            },
            "iae_position": 0.0788,
            "er_max_position": 0.4247,
            "iae_orientation": 0.0154,
            "er_max_orientation": 0.0704,
        },
    },
}
PAPER_ALLOCATION = {
    "one": {
        "table": "Table 9",  # position contour error
        "fixed": {"iae_position": 0.0972, "er_max_position": 0.3737},
        "ga": {"iae_position": 0.11, "er_max_position": 0.264},
    },
    "three": {
        "table": "Tables 10 and 11",
        "fixed": {
            "iae_position": 0.0788,
            "er_max_position": 0.4247,
            "iae_orientation": 0.0154,
            "er_max_orientation": 0.0704,
        },
        "ga": {
            "iae_position": 0.0903,
            "er_max_position": 0.2343,
            "iae_orientation": 0.0154,
            "er_max_orientation": 0.0704,
        },
    },
}
PAPER_NOTE = (
    "Paper values: Chin & Chen (2007), copied as published. Its gains are in its own, "
    "unstated command units and cannot be compared with ours in absolute value (ours: card "
    "command units per mm or rad, docs/control-law.md); its IAE and Er,max units are not "
    "stated either (read as mm and rad). What should reproduce is the ordering and the "
    "direction of each effect."
)
