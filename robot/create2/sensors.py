"""What a mobile base needs from the Create 2's sensors, decoded to SI units."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from robot.create2.protocol import (
    BUMP_LEFT,
    BUMP_RIGHT,
    LIGHT_BUMPER_BITS,
    WHEEL_DROP_LEFT,
    WHEEL_DROP_RIGHT,
    OIMode,
)
from robot.errors import ProtocolError

#: The packets the driver streams ([SPEC] pp. 23-36): n = 44, a 47-byte frame
#: (the 15 ms budget at 115200 baud is 172 bytes).
STREAM_PACKETS: tuple[int, ...] = (
    7,  # bumps and wheel drops
    9,  # cliff left
    10,  # cliff front left
    11,  # cliff front right
    12,  # cliff right
    45,  # light bumper
    43,  # left encoder counts
    44,  # right encoder counts
    41,  # requested right velocity
    42,  # requested left velocity
    21,  # charging state
    22,  # voltage
    23,  # current
    24,  # battery temperature
    25,  # battery charge
    26,  # battery capacity
    34,  # charging sources available
    35,  # OI mode
)

#: Names of the charging states of packet 21 ([SPEC] p. 28).
CHARGING_STATES: dict[int, str] = {
    0: "not charging",
    1: "reconditioning charging",
    2: "full charging",
    3: "trickle charging",
    4: "waiting",
    5: "charging fault",
}


@dataclass(frozen=True, slots=True)
class SensorState:
    """One stream frame, decoded.

    Attributes:
        t: seconds (monotonic clock) when the frame was parsed.
        bump_left, bump_right: bumper switches.
        wheel_drop_left, wheel_drop_right: a wheel hangs down (lifted robot, a step).
        cliff_left, cliff_front_left, cliff_front_right, cliff_right: floor sensors.
        light_bumper: 6 bits (left, front left, centre left, centre right, front right,
            right): an object close in front, before contact.
        left_counts, right_counts: raw cumulative encoder counts (signed 16-bit).
        requested_left, requested_right: the wheel speeds the robot was last told, m/s.
        charging_state: packet 21 code (see :data:`CHARGING_STATES`).
        voltage: battery volts; current: amperes (negative while discharging).
        temperature: battery, degrees Celsius.
        charge, capacity: ampere-hours.
        charging_sources: bit0 internal charger, bit1 Home Base.
        oi_mode: the OI mode the robot reports (after the off-by-one workaround, if on).
    """

    t: float
    bump_left: bool
    bump_right: bool
    wheel_drop_left: bool
    wheel_drop_right: bool
    cliff_left: bool
    cliff_front_left: bool
    cliff_front_right: bool
    cliff_right: bool
    light_bumper: tuple[bool, bool, bool, bool, bool, bool]
    left_counts: int
    right_counts: int
    requested_left: float
    requested_right: float
    charging_state: int
    voltage: float
    current: float
    temperature: float
    charge: float
    capacity: float
    charging_sources: int
    oi_mode: OIMode

    @property
    def bump(self) -> bool:
        """Either bumper switch is pressed."""
        return self.bump_left or self.bump_right

    @property
    def wheel_drop(self) -> bool:
        """Either wheel has dropped."""
        return self.wheel_drop_left or self.wheel_drop_right

    @property
    def cliff(self) -> bool:
        """Any of the four cliff sensors sees no floor."""
        return (
            self.cliff_left or self.cliff_front_left or self.cliff_front_right or self.cliff_right
        )

    @property
    def battery_fraction(self) -> float:
        """charge / capacity in [0, 1] (0 when the capacity is unknown)."""
        return min(1.0, self.charge / self.capacity) if self.capacity > 0 else 0.0

    @property
    def charging_state_name(self) -> str:
        """The charging state in words."""
        return CHARGING_STATES.get(self.charging_state, f"unknown ({self.charging_state})")

    def hazards(self) -> tuple[str, ...]:
        """Names of the active contact hazards (bumps, wheel drops, cliffs), in a fixed order."""
        names = (
            "bump_left",
            "bump_right",
            "wheel_drop_left",
            "wheel_drop_right",
            "cliff_left",
            "cliff_front_left",
            "cliff_front_right",
            "cliff_right",
        )
        return tuple(n for n in names if getattr(self, n))

    def light_bumper_names(self) -> tuple[str, ...]:
        """Names of the light-bumper sensors that see something."""
        return tuple(n for n, on in zip(LIGHT_BUMPER_BITS, self.light_bumper) if on)


def sensor_state(values: Mapping[int, int], t: float, mode_offset: int = 0) -> SensorState:
    """Decode the values of :data:`STREAM_PACKETS` (packet ID -> protocol value).

    Args:
        values: from :class:`~robot.create2.protocol.StreamFrame`.
        t: the time stamp to give the state, seconds.
        mode_offset: subtracted from packet 35 (1 for the Roomba 6xx units that report
            mode + 1, create_robot#64; 0 otherwise).
    """
    missing = [p for p in STREAM_PACKETS if p not in values]
    if missing:
        message = f"sensor frame lacks packets {missing}"
        raise ProtocolError(message)
    bumps = values[7]
    light = values[45]
    raw_mode = values[35] - mode_offset
    try:
        mode = OIMode(raw_mode)
    except ValueError:
        message = (
            f"packet 35 (OI mode) reports {values[35]} (offset {mode_offset}); expected 0-3 "
            f"(some Roomba 6xx report mode + 1: set mode_offset=1)"
        )
        raise ProtocolError(message) from None
    return SensorState(
        t=t,
        bump_left=bool(bumps & BUMP_LEFT),
        bump_right=bool(bumps & BUMP_RIGHT),
        wheel_drop_left=bool(bumps & WHEEL_DROP_LEFT),
        wheel_drop_right=bool(bumps & WHEEL_DROP_RIGHT),
        cliff_left=bool(values[9]),
        cliff_front_left=bool(values[10]),
        cliff_front_right=bool(values[11]),
        cliff_right=bool(values[12]),
        light_bumper=tuple(bool(light & (1 << k)) for k in range(6)),  # type: ignore[arg-type]
        left_counts=values[43],
        right_counts=values[44],
        requested_left=values[42] / 1000.0,
        requested_right=values[41] / 1000.0,
        charging_state=values[21],
        voltage=values[22] / 1000.0,
        current=values[23] / 1000.0,
        temperature=float(values[24]),
        charge=values[25] / 1000.0,
        capacity=values[26] / 1000.0,
        charging_sources=values[34],
        oi_mode=mode,
    )


__all__ = ["CHARGING_STATES", "STREAM_PACKETS", "SensorState", "sensor_state"]
