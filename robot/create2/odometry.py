"""Wheel odometry from the Create 2's cumulative encoder counts (packets 43 and 44).

The counts are signed 16-bit and roll over at +-32768 (about 14.6 m of wheel travel,
[SPEC] p. 30). Consecutive samples are unwrapped with the signed 16-bit difference,
which is right in both directions as long as a wheel moves less than half the range
(14.6 m / 2) between two samples: at 0.5 m/s that is 14 s without a sample, against
the stream's 15 ms. (libcreate's handler, issue #71, gets the backward wrap wrong:
-11 counts come out as +65526.)

Constants from [SPEC] p. 5 and p. 31: wheel diameter 72.0 mm, wheel base 235.0 mm,
508.8 counts per wheel revolution, so pi * 72.0 / 508.8 = 0.44457 mm per count.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from robot.diffdrive import integrate_arc, wrap_angle
from robot.errors import ParameterError

#: Wheel diameter, metres ([SPEC] p. 5).
WHEEL_DIAMETER = 0.072
#: Distance between the wheels, metres ([SPEC] p. 5).
WHEEL_BASE = 0.235
#: Encoder counts per wheel revolution ([SPEC] p. 31).
COUNTS_PER_REV = 508.8
#: Wheel travel per encoder count, metres.
METRES_PER_COUNT = math.pi * WHEEL_DIAMETER / COUNTS_PER_REV


def unwrap_counts(previous: int, current: int) -> int:
    """Signed change between two signed 16-bit counter samples, in (-32768, 32767].

    ``unwrap_counts(32760, -32760) == 16`` (forward across the wrap) and
    ``unwrap_counts(-32760, 32760) == -16`` (backward across it).
    """
    return ((current - previous + 32768) & 0xFFFF) - 32768


def to_s16(value: int) -> int:
    """An unbounded count as a signed 16-bit counter value (what packets 43/44 carry)."""
    return ((value + 32768) & 0xFFFF) - 32768


class CommandedDirection:
    """Signed wheel travel from the Create 2's square-wave (not quadrature) encoders.

    The firmware decides the counting direction from the *commanded* velocity and counts
    *up* while the command is zero ([SPEC] p. 30), so a wheel that runs down after a
    stop from reverse seems to move forward. Knowing the commands it sent, the driver
    can undo that: while a wheel's command is zero and its last non-zero command was
    backwards, count increases are taken as backward travel, until the wheel has been
    still for ``still_frames`` samples. (A command flipped from forward to backward while
    the wheel still rolls forward is counted down by the firmware; that cannot be told
    apart without a velocity sensor, and is left as it is.)

    Args:
        still_frames: samples without a count that end a run-down.
    """

    def __init__(self, still_frames: int = 3) -> None:
        self._still_frames = still_frames
        self._raw: tuple[int, int] | None = None
        self._total = [0, 0]
        self._sign = [1, 1]
        self._still = [0, 0]
        self.corrected = 0

    def update(
        self, raw_left: int, raw_right: int, cmd_left: float, cmd_right: float
    ) -> tuple[int, int]:
        """Corrected cumulative (left, right) counts, unbounded, for one sample.

        Args:
            raw_left, raw_right: packets 43 and 44 (signed 16-bit).
            cmd_left, cmd_right: the wheel commands in force when the sample was taken
                (any unit; only the sign and zero matter).
        """
        if self._raw is None:
            self._raw = (raw_left, raw_right)
            return (self._total[0], self._total[1])
        for k, (raw, cmd) in enumerate(((raw_left, cmd_left), (raw_right, cmd_right))):
            delta = unwrap_counts(self._raw[k], raw)
            if cmd != 0:
                self._sign[k] = 1 if cmd > 0 else -1
            elif self._sign[k] < 0 and delta > 0:
                delta = -delta  # running down backwards; the firmware counted up
                self.corrected += 1
            if delta == 0:
                self._still[k] += 1
                if cmd == 0 and self._still[k] >= self._still_frames:
                    self._sign[k] = 1
            else:
                self._still[k] = 0
            self._total[k] += delta
        self._raw = (raw_left, raw_right)
        return (self._total[0], self._total[1])


@dataclass(frozen=True, slots=True)
class OdometryParams:
    """Wheel geometry for odometry (defaults: the spec's Create 2 constants).

    Attributes:
        wheel_diameter: metres.
        wheel_base: metres between the wheels. create_robot#84 (a 360 degree turn read as
            420) shows why this must be settable: calibrate it with an in-place turn.
        counts_per_rev: encoder counts per wheel revolution.
    """

    wheel_diameter: float = WHEEL_DIAMETER
    wheel_base: float = WHEEL_BASE
    counts_per_rev: float = COUNTS_PER_REV

    def __post_init__(self) -> None:
        for name in ("wheel_diameter", "wheel_base", "counts_per_rev"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                message = f"OdometryParams.{name} must be a number, got {value!r}"
                raise ParameterError(message)
            if not (math.isfinite(value) and value > 0):
                message = f"OdometryParams.{name} must be a finite number > 0, got {value!r}"
                raise ParameterError(message)

    @property
    def metres_per_count(self) -> float:
        """Wheel travel per count, metres: pi * diameter / counts_per_rev."""
        return math.pi * self.wheel_diameter / self.counts_per_rev


@dataclass(frozen=True, slots=True)
class OdometryEstimate:
    """Pose and velocity from the encoders, in the odometry frame (the start pose is 0).

    Attributes:
        t: seconds, the sample's time stamp.
        x, y: metres; theta: radians in [-pi, pi), counter-clockwise.
        left_distance, right_distance: total signed wheel travel since the start, metres.
        v: forward speed, m/s; omega: yaw rate, rad/s (encoder deltas over a window).
    """

    t: float
    x: float
    y: float
    theta: float
    left_distance: float
    right_distance: float
    v: float
    omega: float

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, theta)."""
        return (self.x, self.y, self.theta)


class Odometry:
    """Integrates encoder samples into a pose.

    Each pair of consecutive samples is one arc: the wheels' travels dl, dr give
    ds = (dl + dr) / 2 and dtheta = (dr - dl) / wheel_base (the spec's angle formula,
    p. 27). Velocity is the travel over the last ``window`` samples divided by their
    time span, so bursty delivery (libcreate#36) does not inflate it.

    Args:
        params: wheel geometry.
        window: samples in the velocity estimate (>= 2).
    """

    def __init__(self, params: OdometryParams | None = None, window: int = 8) -> None:
        if window < 2:
            message = f"Odometry window must be >= 2 samples, got {window!r}"
            raise ParameterError(message)
        self.params = params if params is not None else OdometryParams()
        self._window = window
        self.reset()

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Start again at ``pose``; the next sample is the new reference."""
        self._pose = (float(pose[0]), float(pose[1]), wrap_angle(float(pose[2])))
        self._last: tuple[int, int] | None = None
        self._left = 0.0
        self._right = 0.0
        self._history: deque[tuple[float, float, float]] = deque(maxlen=self._window)
        self._estimate = OdometryEstimate(0.0, *self._pose, 0.0, 0.0, 0.0, 0.0)

    @property
    def estimate(self) -> OdometryEstimate:
        """The latest estimate."""
        return self._estimate

    def update(self, left_counts: int, right_counts: int, t: float) -> OdometryEstimate:
        """Add one sample of the cumulative counts (packets 43, 44) taken at ``t`` seconds."""
        mpc = self.params.metres_per_count
        if self._last is None:
            d_left = d_right = 0.0
        else:
            d_left = unwrap_counts(self._last[0], left_counts) * mpc
            d_right = unwrap_counts(self._last[1], right_counts) * mpc
        self._last = (left_counts, right_counts)
        self._left += d_left
        self._right += d_right
        ds = 0.5 * (d_left + d_right)
        dtheta = (d_right - d_left) / self.params.wheel_base
        # an arc of length ds turning by dtheta: integrate_arc with unit duration
        self._pose = integrate_arc(self._pose, ds, dtheta, 1.0)
        self._history.append((t, self._left, self._right))
        v = omega = 0.0
        if len(self._history) >= 2:
            t0, l0, r0 = self._history[0]
            span = t - t0
            if span > 0:
                dl, dr = self._left - l0, self._right - r0
                v = 0.5 * (dl + dr) / span
                omega = (dr - dl) / self.params.wheel_base / span
        self._estimate = OdometryEstimate(t, *self._pose, self._left, self._right, v, omega)
        return self._estimate


__all__ = [
    "COUNTS_PER_REV",
    "METRES_PER_COUNT",
    "WHEEL_BASE",
    "WHEEL_DIAMETER",
    "CommandedDirection",
    "Odometry",
    "OdometryEstimate",
    "OdometryParams",
    "to_s16",
    "unwrap_counts",
]
