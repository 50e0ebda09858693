"""The multi-layered non-contact impedance model (the paper's eqs. 1-10) and the safety
layer after it.

Obstacles -> per-obstacle, per-layer virtual force -> corrected velocity -> safety layer
(robot profile: footprint, stopping rule, intent, comfort) -> commanded velocity.
"""

from avoidance.correction import (
    CorrectionResult,
    CorrectionState,
    ImpedanceController,
    correct_velocity,
    stable_substep,
)
from avoidance.errors import AvoidanceError, ParameterError
from avoidance.footprint import Footprint, FootprintError, model_points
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
from avoidance.safety import (
    ProfileError,
    RobotProfile,
    SafetyDecision,
    SafetyLayer,
    SafetyRequest,
    VelocityGuard,
    load_profile,
    profile_names,
    safety_summary,
)

__all__ = [
    "DEFAULT_ROBOT_DAMPING",
    "AvoidanceError",
    "CorrectionResult",
    "CorrectionState",
    "Footprint",
    "FootprintError",
    "Forces",
    "ImpedanceController",
    "ImpedanceParams",
    "Layer",
    "ParameterError",
    "ProfileError",
    "RobotImpedance",
    "RobotProfile",
    "SafetyDecision",
    "SafetyLayer",
    "SafetyRequest",
    "VelocityGuard",
    "correct_velocity",
    "layer_index",
    "layer_terms",
    "load_params",
    "load_profile",
    "model_points",
    "params_from_dict",
    "preset",
    "preset_names",
    "profile_names",
    "resolve_params",
    "safety_summary",
    "stable_substep",
    "virtual_forces",
]
