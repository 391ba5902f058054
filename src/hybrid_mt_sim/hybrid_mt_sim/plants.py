"""The identified axis plants (Chin & Chen 2007, Eq. 15-17), as the sim driver uses them.

The models and their discretisation live in :mod:`hybrid_mt_control.plant_models`, where the
controller's stability certificate (:mod:`hybrid_mt_control.stability`) takes them too: one
implementation for the simulated machine and for the proof that its loops are stable.
"""

from hybrid_mt_control.plant_models import (
    AXIS_NAMES,
    BASE_AXIS_NAMES,
    BASE_X_TF,
    BASE_Y_TF,
    LEG_AXIS_NAMES,
    LEG_TF,
    PAPER_TRANSFER_FUNCTIONS,
    AxisTransferFunction,
    DiscretePlantBank,
    axis_models_with_overrides,
    balanced_state_space,
    discretise_zoh,
    paper_axis_models,
    plant_output,
    plant_step,
)

__all__ = [
    "AXIS_NAMES",
    "LEG_AXIS_NAMES",
    "BASE_AXIS_NAMES",
    "LEG_TF",
    "BASE_X_TF",
    "BASE_Y_TF",
    "PAPER_TRANSFER_FUNCTIONS",
    "AxisTransferFunction",
    "paper_axis_models",
    "axis_models_with_overrides",
    "balanced_state_space",
    "discretise_zoh",
    "DiscretePlantBank",
    "plant_output",
    "plant_step",
]
