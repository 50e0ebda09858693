"""A joystick or gamepad as the operator (Linux evdev): the usual wheelchair input.

``--nominal joystick[:DEVICE]`` (``/dev/input/eventN``, a ``/dev/input/by-id/...`` link,
or part of the device's name; default: the first device with both axes) reads two
absolute axes through ``evdev``:

* the forward axis (default ``ABS_Y``, pushed away = negative on most devices, hence
  ``invert_forward``) asks for a speed along the intended heading, up to ``max_speed``
  forwards and ``reverse_fraction`` of it backwards;
* the turn axis (default ``ABS_X``) turns the intended heading at up to
  ``max_turn_rate``; with the stick centred the heading follows the robot's own. The
  model's velocity is a point's: turning on the spot is not an intent it can carry, so
  the turn axis alone asks for no motion.

Each axis is normalised to [-1, 1] from the device's own range (its ``AbsInfo``); the
deadzone is radial (a stick resting a little off centre asks for nothing) and the
output rises from zero at its edge, so there is no step; ``curve`` > 1 gives finer
control at low deflection. The pure parts (:func:`normalise`, :func:`shape`,
:class:`StickState`) take evdev event tuples, so recorded event streams test them.

Watchdog (:class:`~wallguard.runtime.operators.InputWatchdog`): a stick held still sends
no events, so the reader thread polls the device's axis state (an ioctl) whenever no
event came for ``poll_every``; an unplugged device fails the read or the poll
(``fault`` says so), and a reader that died or stopped answering within
``input_timeout`` zeroes the intent. A ``SYN_DROPPED`` (the kernel's buffer overran)
resynchronises the axes from the device's state.
"""

from __future__ import annotations

import contextlib
import math
import select
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.validation import check_number
from wallguard.runtime.operators import InputWatchdog, OperatorError

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]

#: evdev event types and codes used here (linux/input-event-codes.h).
EV_SYN, EV_KEY, EV_ABS = 0, 1, 3
SYN_REPORT, SYN_DROPPED = 0, 3


@dataclass(frozen=True, slots=True)
class JoystickSettings:
    """How stick deflection becomes the operator's intent.

    Attributes:
        forward_axis, turn_axis: evdev axis names (``ABS_Y``, ``ABS_X``, ``ABS_RY`` ...).
        invert_forward: pushing the stick away gives negative values (most devices).
        invert_turn: pushing it right gives positive values, and a right turn is a
            negative (clockwise) turn rate.
        deadzone: fraction of full deflection, radial, in [0, 0.9].
        curve: exponent of the response beyond the deadzone (1 linear), in [1, 4].
        max_speed: m/s at full forward deflection.
        reverse_fraction: backwards at most this fraction of ``max_speed``, in [0, 1].
        max_turn_rate: rad/s of the intended heading at full side deflection.
        poll_every: seconds without events before the device's state is polled.
        input_timeout: seconds without an event or a successful poll before the intent
            is zeroed (the watchdog).
        stop_button: a button name (``BTN_SOUTH``...) that stops and ends the run, or "".
    """

    forward_axis: str = "ABS_Y"
    turn_axis: str = "ABS_X"
    invert_forward: bool = True
    invert_turn: bool = True
    deadzone: float = 0.15
    curve: float = 1.5
    max_speed: float = 0.5
    reverse_fraction: float = 0.5
    max_turn_rate: float = 1.0
    poll_every: float = 0.05
    input_timeout: float = 0.3
    stop_button: str = ""

    def __post_init__(self) -> None:
        check_number("JoystickSettings.deadzone", self.deadzone, low=0.0, high=0.9)
        check_number("JoystickSettings.curve", self.curve, low=1.0, high=4.0)
        check_number(
            "JoystickSettings.max_speed (m/s)", self.max_speed, low=0.0, low_open=True, high=5.0
        )
        check_number("JoystickSettings.reverse_fraction", self.reverse_fraction, low=0.0, high=1.0)
        check_number(
            "JoystickSettings.max_turn_rate (rad/s)", self.max_turn_rate, low=0.0, high=10.0
        )
        check_number("JoystickSettings.poll_every (s)", self.poll_every, low=0.005, high=1.0)
        check_number(
            "JoystickSettings.input_timeout (s)",
            self.input_timeout,
            low=2 * self.poll_every,
            high=5.0,
        )
        for name in ("forward_axis", "turn_axis"):
            axis_code(getattr(self, name), f"JoystickSettings.{name}")
        if self.forward_axis == self.turn_axis:
            message = f"JoystickSettings: forward_axis and turn_axis are both {self.forward_axis!r}"
            raise OperatorError(message)
        if self.stop_button:
            button_code(self.stop_button, "JoystickSettings.stop_button")


def axis_code(name: str, where: str = "axis") -> int:
    """The evdev code of an absolute axis name (``ABS_X`` -> 0)."""
    from evdev import ecodes

    code = ecodes.ecodes.get(name)
    if not name.startswith("ABS_") or code is None:
        message = f"{where}: {name!r} is not an evdev absolute axis (ABS_X, ABS_Y, ABS_RX ...)"
        raise OperatorError(message)
    return int(code)


def button_code(name: str, where: str = "button") -> int:
    """The evdev code of a button name (``BTN_SOUTH`` -> 304)."""
    from evdev import ecodes

    code = ecodes.ecodes.get(name)
    if not name.startswith("BTN_") or code is None:
        message = f"{where}: {name!r} is not an evdev button (BTN_SOUTH, BTN_START ...)"
        raise OperatorError(message)
    return int(code)


def normalise(value: float, minimum: float, maximum: float) -> float:
    """A raw axis value in [minimum, maximum] -> [-1, 1] about the range's centre."""
    if not maximum > minimum:
        return 0.0
    centre = 0.5 * (minimum + maximum)
    half = 0.5 * (maximum - minimum)
    return max(-1.0, min(1.0, (float(value) - centre) / half))


def shape(forward: float, turn: float, deadzone: float, curve: float = 1.0) -> tuple[float, float]:
    """Radial deadzone and response curve of a deflection (each in [-1, 1]).

    Inside ``deadzone`` (radius of the deflection) the result is zero; beyond it the
    radius is rescaled to rise continuously from 0 at the deadzone's edge to 1 at full
    deflection, raised to ``curve``, with the direction kept.
    """
    r = math.hypot(forward, turn)
    if r <= deadzone or r == 0.0:
        return (0.0, 0.0)
    scaled = min(1.0, (r - deadzone) / (1.0 - deadzone)) ** curve
    return (forward / r * scaled, turn / r * scaled)


class StickState:
    """The two axes' raw values, from evdev events (``(type, code, value)`` tuples).

    Args:
        settings: which axes, and the button that stops.
        ranges: ``{code: (minimum, maximum)}`` of the axes (the device's ``AbsInfo``).
        initial: ``{code: value}`` at the start (the device's state), centred if absent.
    """

    def __init__(
        self,
        settings: JoystickSettings,
        ranges: dict[int, tuple[float, float]],
        initial: dict[int, float] | None = None,
    ) -> None:
        self.settings = settings
        self.forward_code = axis_code(settings.forward_axis)
        self.turn_code = axis_code(settings.turn_axis)
        self.stop_code = button_code(settings.stop_button) if settings.stop_button else None
        for code, name in (
            (self.forward_code, settings.forward_axis),
            (self.turn_code, settings.turn_axis),
        ):
            if code not in ranges:
                message = f"the joystick has no {name} axis (it has {sorted(ranges)})"
                raise OperatorError(message)
        self.ranges = dict(ranges)
        self.values = {c: 0.5 * (lo + hi) for c, (lo, hi) in self.ranges.items()}
        self.values.update(initial or {})
        self.stopped = False
        self.needs_resync = False

    def feed(self, events: Iterable[tuple[int, int, int]]) -> None:
        """Apply events in order (``SYN_DROPPED`` asks for :meth:`resync`)."""
        for kind, code, value in events:
            if kind == EV_ABS and code in self.values:
                self.values[code] = value
            elif kind == EV_SYN and code == SYN_DROPPED:
                self.needs_resync = True
            elif kind == EV_KEY and code == self.stop_code and value:
                self.stopped = True

    def resync(self, current: dict[int, float]) -> None:
        """Replace the axes' values with the device's current ones."""
        for code, value in current.items():
            if code in self.values:
                self.values[code] = value
        self.needs_resync = False

    def deflection(self) -> tuple[float, float]:
        """(forward, turn), each in [-1, 1] after the deadzone and the curve; forward
        positive away from the user, turn positive to the left (counter-clockwise)."""
        s = self.settings
        lo, hi = self.ranges[self.forward_code]
        forward = normalise(self.values[self.forward_code], lo, hi)
        lo, hi = self.ranges[self.turn_code]
        turn = normalise(self.values[self.turn_code], lo, hi)
        if s.invert_forward:
            forward = -forward
        if s.invert_turn:
            turn = -turn
        return shape(forward, turn, s.deadzone, s.curve)


class StickIntent:
    """Deflection -> the nominal velocity (world frame): a speed along an intended
    heading that turns with the turn axis and follows the robot while no speed is asked."""

    def __init__(self, settings: JoystickSettings) -> None:
        self.settings = settings
        self.heading: float | None = None
        self._last: float | None = None

    def velocity(self, deflection: tuple[float, float], pose: Pose, now: float) -> FloatArray:
        s = self.settings
        forward, turn = deflection
        speed = (
            forward * s.max_speed if forward >= 0 else forward * s.max_speed * s.reverse_fraction
        )
        dt = 0.0 if self._last is None else min(max(now - self._last, 0.0), 0.2)
        self._last = now
        if speed == 0.0 or self.heading is None:
            self.heading = float(pose[2])
        # backwards, the heading turns the other way, as a car's (and a chair's) does
        sign = 1.0 if speed >= 0.0 else -1.0
        self.heading += sign * turn * s.max_turn_rate * dt
        if speed == 0.0:
            return np.zeros(2)
        return speed * np.array([math.cos(self.heading), math.sin(self.heading)])


def find_device(spec: str = "") -> Any:
    """The evdev device named by ``spec`` (a path, or part of the name), or the first with
    two absolute axes (ABS_X and ABS_Y)."""
    import evdev

    if spec.startswith("/"):
        try:
            return evdev.InputDevice(spec)
        except OSError as exc:
            message = f"--nominal joystick:{spec}: cannot open it: {exc}"
            raise OperatorError(message) from exc
    candidates = []
    for path in evdev.list_devices():
        try:
            device = evdev.InputDevice(path)
        except OSError:
            continue
        capabilities: dict[int, Any] = device.capabilities(absinfo=True)
        axes = {int(entry[0]) for entry in capabilities.get(EV_ABS, [])}
        if {0, 1} <= axes and (not spec or spec.lower() in device.name.lower()):
            candidates.append(device)
        else:
            device.close()
    if not candidates:
        what = f"named like {spec!r}" if spec else "with ABS_X and ABS_Y axes"
        message = f"--nominal joystick: no input device {what} (is it plugged in, and is /dev/input/event* readable?)"
        raise OperatorError(message)
    for extra in candidates[1:]:
        extra.close()
    return candidates[0]


class JoystickOperator:
    """A joystick or gamepad through evdev (see the module docstring).

    Args:
        device: an ``evdev.InputDevice`` (or anything with ``fd``, ``read()``,
            ``absinfo(code)``, ``capabilities(absinfo=True)`` and ``close()``).
        settings: axes, deadzone, scaling and the watchdog's timing.
        clock: monotonic seconds.
        own_device: close the device in :meth:`close`.
    """

    def __init__(
        self,
        device: Any,
        settings: JoystickSettings | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        own_device: bool = True,
    ) -> None:
        self.device = device
        self.settings = settings if settings is not None else JoystickSettings()
        self.clock = clock
        self._own = own_device
        axes = dict(device.capabilities(absinfo=True).get(EV_ABS, []))
        ranges = {int(code): (float(info.min), float(info.max)) for code, info in axes.items()}
        initial = {int(code): float(info.value) for code, info in axes.items()}
        self.state = StickState(self.settings, ranges, initial)
        self.intent = StickIntent(self.settings)
        self.watchdog = InputWatchdog(self.settings.input_timeout, clock)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="wallguard-joystick", daemon=True)
        self.watchdog.thread = self._thread
        self._thread.start()

    def _poll(self) -> dict[int, float]:
        codes = (self.state.forward_code, self.state.turn_code)
        return {code: float(self.device.absinfo(code).value) for code in codes}

    def _read(self) -> None:
        fd = self.device.fd
        try:
            while not self._stop.is_set():
                try:
                    ready, _, _ = select.select([fd], [], [], self.settings.poll_every)
                    if ready:
                        events = [(e.type, e.code, e.value) for e in self.device.read()]
                        with self._lock:
                            self.state.feed(events)
                            if self.state.needs_resync:
                                self.state.resync(self._poll())
                    else:
                        current = self._poll()  # proves the device is still there
                        with self._lock:
                            self.state.resync(current)
                except BlockingIOError:
                    pass  # woken without an event
                except (OSError, ValueError) as exc:
                    self.watchdog.fail(f"the joystick is gone (unplugged?): {exc}")
                    return
                self.watchdog.fresh()
        except BaseException as exc:
            self.watchdog.fail(f"the joystick reader failed: {exc!r}")
            raise

    @property
    def fault(self) -> str | None:
        """Why the joystick cannot drive now (None while it can)."""
        if self._stop.is_set():
            return None
        return self.watchdog.problem()

    def deflection(self) -> tuple[float, float]:
        with self._lock:
            return self.state.deflection()

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        if self.fault is not None:
            self.intent.heading = None
            return np.zeros(2)
        return self.intent.velocity(self.deflection(), pose, self.clock())

    @property
    def finished(self) -> bool:
        with self._lock:
            return self.state.stopped

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._own:
            with contextlib.suppress(OSError):
                self.device.close()
            self._own = False


def joystick_operator(spec: str = "", settings: JoystickSettings | None = None) -> JoystickOperator:
    """``--nominal joystick[:DEVICE]``: open the device (:func:`find_device`) and read it."""
    return JoystickOperator(find_device(spec), settings)


__all__ = [
    "JoystickOperator",
    "JoystickSettings",
    "StickIntent",
    "StickState",
    "axis_code",
    "button_code",
    "find_device",
    "joystick_operator",
    "normalise",
    "shape",
]
