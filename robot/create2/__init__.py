"""The iRobot Create 2: Open Interface protocol, odometry, driver and emulator.

``protocol``, ``odometry`` and ``sensors`` are pure (bytes and numbers in, out);
``driver`` (pyserial) and ``emulator`` (a pty) are the only modules that touch file
descriptors.
"""

from robot.create2.driver import Create2Driver, DriverConfig, DriverStats
from robot.create2.emulator import Create2Emulator, EmulatorConfig, EmulatorError, WorldFn
from robot.create2.maneuvers import ManeuverParams, drive_square, drive_to, turn_to
from robot.create2.odometry import Odometry, OdometryEstimate, OdometryParams, unwrap_counts
from robot.create2.protocol import OIMode, Opcode, StreamFramer
from robot.create2.sensors import STREAM_PACKETS, SensorState

__all__ = [
    "STREAM_PACKETS",
    "Create2Driver",
    "Create2Emulator",
    "DriverConfig",
    "DriverStats",
    "EmulatorConfig",
    "EmulatorError",
    "ManeuverParams",
    "OIMode",
    "Odometry",
    "OdometryEstimate",
    "OdometryParams",
    "Opcode",
    "SensorState",
    "StreamFramer",
    "WorldFn",
    "drive_square",
    "drive_to",
    "turn_to",
    "unwrap_counts",
]
