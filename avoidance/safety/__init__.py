"""The safety layer after the impedance model: robot profiles, the stopping rule, intent
and comfort limits (see ``contract`` for the loop's interface and docs/safety.md for the
guarantee)."""

from avoidance.safety.braking import (
    admissible_speed,
    speed_cap,
    stopping_distance,
)
from avoidance.safety.contract import (
    MotionDecision,
    MotionRequest,
    Pose,
    SafetyDecision,
    SafetyRequest,
    VelocityGuard,
)
from avoidance.safety.errors import ProfileError, SafetyError
from avoidance.safety.layer import ADMIT_SCALES, SafetyLayer
from avoidance.safety.metrics import NO_COMMAND_SPEED, safety_summary
from avoidance.safety.motion import MotionCheck, PredictedPath
from avoidance.safety.profile import (
    PROFILES_DIR,
    Limits,
    RobotProfile,
    SafetySettings,
    load_profile,
    profile_from_dict,
    profile_names,
)
from avoidance.safety.seen import check_sectors, forward_sector, in_sectors

__all__ = [
    "ADMIT_SCALES",
    "NO_COMMAND_SPEED",
    "PROFILES_DIR",
    "Limits",
    "MotionCheck",
    "MotionDecision",
    "MotionRequest",
    "Pose",
    "PredictedPath",
    "ProfileError",
    "RobotProfile",
    "SafetyDecision",
    "SafetyError",
    "SafetyLayer",
    "SafetyRequest",
    "SafetySettings",
    "VelocityGuard",
    "admissible_speed",
    "check_sectors",
    "forward_sector",
    "in_sectors",
    "load_profile",
    "profile_from_dict",
    "profile_names",
    "safety_summary",
    "speed_cap",
    "stopping_distance",
]
