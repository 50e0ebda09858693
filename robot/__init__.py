"""robot: corrected velocity -> wheel speeds -> a robot.

* :mod:`robot.tracker`: the paper's eqs. 11-13 (:class:`Tracker`, :class:`TrackerParams`).
* :mod:`robot.diffdrive`: a kinematic differential drive with limits (:class:`DiffDriveRobot`).
* :mod:`robot.limits`: wheel saturation and rate limits that keep the curvature.
* :mod:`robot.create2`: the iRobot Create 2 (Open Interface protocol, odometry, driver,
  emulator).

Imports only ``interfaces``, numpy and pyserial (never another core package).
"""

from robot.create2 import (
    Create2Driver,
    Create2Emulator,
    DriverConfig,
    EmulatorConfig,
    OIMode,
    SensorState,
)
from robot.diffdrive import DiffDriveParams, DiffDriveRobot, DiffDriveState, wrap_angle
from robot.errors import (
    DriverError,
    ModeChangeError,
    NotConnectedError,
    ParameterError,
    ProtocolError,
    RobotError,
    SafetyStopError,
)
from robot.limits import limit_wheel_accel, saturate_wheels
from robot.tracker import TargetPoint, Tracker, TrackerParams

__all__ = [
    "Create2Driver",
    "Create2Emulator",
    "DiffDriveParams",
    "DiffDriveRobot",
    "DiffDriveState",
    "DriverConfig",
    "DriverError",
    "EmulatorConfig",
    "ModeChangeError",
    "NotConnectedError",
    "OIMode",
    "ParameterError",
    "ProtocolError",
    "RobotError",
    "SafetyStopError",
    "SensorState",
    "TargetPoint",
    "Tracker",
    "TrackerParams",
    "limit_wheel_accel",
    "saturate_wheels",
    "wrap_angle",
]
