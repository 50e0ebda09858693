"""The multi-layered non-contact impedance model (the paper's eqs. 1-10).

Obstacles -> per-obstacle, per-layer virtual force -> corrected velocity.
"""

from avoidance.correction import (
    CorrectionResult,
    CorrectionState,
    ImpedanceController,
    correct_velocity,
    stable_substep,
)
from avoidance.errors import AvoidanceError, ParameterError
from avoidance.impedance import Forces, layer_index, layer_terms, virtual_forces
from avoidance.params import (
    DEFAULT_ROBOT_DAMPING,
    ImpedanceParams,
    Layer,
    RobotImpedance,
    load_params,
    params_from_dict,
    preset,
    preset_names,
    resolve_params,
)

__all__ = [
    "DEFAULT_ROBOT_DAMPING",
    "AvoidanceError",
    "CorrectionResult",
    "CorrectionState",
    "Forces",
    "ImpedanceController",
    "ImpedanceParams",
    "Layer",
    "ParameterError",
    "RobotImpedance",
    "correct_velocity",
    "layer_index",
    "layer_terms",
    "load_params",
    "params_from_dict",
    "preset",
    "preset_names",
    "resolve_params",
    "stable_substep",
    "virtual_forces",
]
