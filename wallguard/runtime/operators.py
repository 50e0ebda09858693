"""The operator's intent: the nominal velocity X'_e that the impedance model corrects.

Three sources, one interface (:class:`Operator`):

* :class:`GoalOperator`: head for a goal at a set speed (the paper's experiment 1);
* :class:`ConstantOperator`: a constant velocity, in the world frame or the robot's own
  (``forward`` at 0.2 m/s keeps pushing the robot ahead, as a wheelchair user who holds
  the joystick forward);
* :class:`KeyboardOperator`: arrow keys typed in a terminal, a dead-man input: a held
  up/down arrow drives at the speed setting (``+``/``-`` change it), left/right turn
  the intended heading, space stops, ``q`` quits; no key within the hold timeout and the
  intent is zero;
* ``wallguard.runtime.joystick.JoystickOperator``: a joystick or gamepad (Linux evdev),
  the usual wheelchair input.

Every source a person drives through has an :class:`InputWatchdog`: no fresh input
within its timeout, a closed terminal, a reader thread that died or an unplugged
device, and the operator's intent is zero (``fault`` says why).

All return the nominal velocity in the world (odometry) frame, m/s, given the time and
the robot pose ``(x, y, theta)``.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from interfaces.errors import ValidationError, WallGuardError
from interfaces.scene import Scene
from interfaces.validation import check_number
from wallguard.runtime.help_texts import SPEC_HELP

FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]


class OperatorError(WallGuardError, ValueError):
    """A bad operator specification (``--nominal``)."""


class Operator(Protocol):
    """Where the nominal velocity comes from."""

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        """X'_e (2,) m/s, world frame, at time ``t`` seconds and robot pose ``pose``."""
        ...

    @property
    def finished(self) -> bool:
        """Whether the operator is done (goal reached, ``q`` typed)."""
        ...

    def close(self) -> None:
        """Release what the operator holds (the terminal)."""
        ...


def _finite_pair(name: str, value: tuple[float, float]) -> None:
    if len(value) != 2 or not all(math.isfinite(float(v)) for v in value):
        message = f"{name} must be two finite numbers, got {value!r}"
        raise ValidationError(message)


@dataclass(slots=True)
class GoalOperator:
    """Head for ``goal`` (x, y), metres, world frame, at ``speed`` m/s; stop within ``tolerance``."""

    goal: tuple[float, float]
    speed: float
    tolerance: float = 0.1
    reached: bool = False

    def __post_init__(self) -> None:
        _finite_pair("GoalOperator.goal", self.goal)
        if not (math.isfinite(self.speed) and self.speed >= 0.0):
            message = f"GoalOperator.speed must be a finite number >= 0 m/s, got {self.speed!r}"
            raise ValidationError(message)
        if not (math.isfinite(self.tolerance) and self.tolerance > 0.0):
            message = (
                f"GoalOperator.tolerance must be a finite number > 0 m, got {self.tolerance!r}"
            )
            raise ValidationError(message)

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        dx, dy = float(self.goal[0]) - float(pose[0]), float(self.goal[1]) - float(pose[1])
        distance = math.hypot(dx, dy)
        if distance <= self.tolerance:
            self.reached = True
        if self.reached or distance < 1e-9:
            return np.zeros(2)
        return np.array((dx / distance * self.speed, dy / distance * self.speed))

    @property
    def finished(self) -> bool:
        return self.reached

    def close(self) -> None:
        return None


@dataclass(frozen=True, slots=True)
class ConstantOperator:
    """A constant velocity (vx, vy), m/s: in the world frame, or the robot's base frame
    (``frame="base"``: rotated by the heading every tick, so "forward" stays forward)."""

    velocity: tuple[float, float]
    frame: Literal["world", "base"] = "world"

    def __post_init__(self) -> None:
        _finite_pair("ConstantOperator.velocity", self.velocity)
        if self.frame not in ("world", "base"):
            message = f"ConstantOperator.frame must be 'world' or 'base', got {self.frame!r}"
            raise ValidationError(message)

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        v = np.asarray(self.velocity, dtype=np.float64)
        if self.frame == "world":
            return v.copy()
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        return None


# -- watchdogs ---------------------------------------------------------------------------


class InputWatchdog:
    """When an input source last delivered something fresh, and why it failed if it did.

    Every source a person drives through has one: the keyboard's reader, a joystick's.
    :meth:`problem` says why the robot must not move on this input now: a fault that
    was reported (the terminal closed, the device unplugged), the reader thread that
    died, or nothing fresh within ``timeout`` seconds (``math.inf``: no such limit).

    Args:
        timeout: seconds without fresh input before the input counts as lost.
        clock: monotonic seconds.
    """

    def __init__(
        self, timeout: float = math.inf, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if not timeout > 0:
            message = f"InputWatchdog.timeout must be > 0 seconds (inf: none), got {timeout!r}"
            raise ValidationError(message)
        self.timeout = timeout
        self.clock = clock
        self.last_fresh = clock()
        self.fault: str | None = None
        self.thread: threading.Thread | None = None

    def fresh(self, now: float | None = None) -> None:
        """Fresh input arrived (or the device answered a poll)."""
        self.last_fresh = self.clock() if now is None else now

    def fail(self, why: str) -> None:
        """The source is gone for good (the first reason is kept)."""
        if self.fault is None:
            self.fault = why

    def problem(self, now: float | None = None) -> str | None:
        """Why this input must not move the robot now, or None when it is alive."""
        if self.fault is not None:
            return self.fault
        if self.thread is not None and not self.thread.is_alive():
            return "the input reader thread died"
        now = self.clock() if now is None else now
        if now - self.last_fresh > self.timeout:
            return f"no fresh input for {now - self.last_fresh:.2f} s (timeout {self.timeout:g} s)"
        return None


# -- the keyboard ------------------------------------------------------------------------

Key = Literal["up", "down", "left", "right", "stop", "quit", "faster", "slower"]

_ESCAPES: dict[bytes, Key] = {
    b"\x1b[A": "up",
    b"\x1b[B": "down",
    b"\x1b[C": "right",
    b"\x1b[D": "left",
    b"\x1bOA": "up",  # application cursor mode
    b"\x1bOB": "down",
    b"\x1bOC": "right",
    b"\x1bOD": "left",
}
_SINGLE: dict[int, Key] = {
    ord("w"): "up",
    ord("s"): "down",
    ord("a"): "left",
    ord("d"): "right",
    ord(" "): "stop",
    ord("x"): "stop",
    ord("+"): "faster",
    ord("="): "faster",
    ord("-"): "slower",
    ord("_"): "slower",
    ord("q"): "quit",
    ord("Q"): "quit",
    3: "quit",  # Ctrl-C typed while the terminal is in cbreak mode without ISIG
}


class KeyParser:
    """Bytes typed on a terminal -> keys; an escape sequence split across reads is kept
    until it completes, and anything unknown is dropped."""

    def __init__(self) -> None:
        self._pending = b""

    def feed(self, data: bytes) -> list[Key]:
        """The keys completed by ``data`` (in order)."""
        buffer = self._pending + data
        keys: list[Key] = []
        i = 0
        while i < len(buffer):
            byte = buffer[i]
            if byte == 0x1B:
                rest = buffer[i : i + 3]
                if len(rest) < 3 and any(p.startswith(rest) for p in _ESCAPES):
                    break  # an incomplete escape sequence: wait for the rest
                key = _ESCAPES.get(rest)
                if key is not None:
                    keys.append(key)
                    i += 3
                    continue
                i += 1  # a lone or unknown escape
                continue
            single = _SINGLE.get(byte)
            if single is not None:
                keys.append(single)
            i += 1
        self._pending = buffer[i:]
        return keys


@dataclass(frozen=True, slots=True)
class KeyboardSettings:
    """The keyboard as a dead-man input.

    Attributes:
        speed: m/s, the speed a held up (down: backwards) arrow asks for at the start.
        speed_step: m/s per ``+`` / ``-`` press (the speed setting, not an intent).
        max_speed: m/s, the largest speed setting.
        turn_step: radians the intended heading turns per left/right key.
        hold_timeout: seconds; without a key for this long the intent is zero. A held
            key repeats, so holding up keeps the robot going; the first repeat comes
            after the terminal's repeat delay (typically 0.25-0.66 s), hence the default.
    """

    speed: float = 0.2
    speed_step: float = 0.05
    max_speed: float = 0.5
    turn_step: float = math.radians(10.0)
    hold_timeout: float = 0.7

    def __post_init__(self) -> None:
        check_number(
            "KeyboardSettings.max_speed (m/s)", self.max_speed, low=0.0, low_open=True, high=5.0
        )
        check_number("KeyboardSettings.speed (m/s)", self.speed, low=0.0, high=self.max_speed)
        check_number(
            "KeyboardSettings.speed_step (m/s)",
            self.speed_step,
            low=0.0,
            low_open=True,
            high=self.max_speed,
        )
        check_number(
            "KeyboardSettings.turn_step (rad)", self.turn_step, low=0.0, low_open=True, high=math.pi
        )
        check_number("KeyboardSettings.hold_timeout (s)", self.hold_timeout, low=0.05, high=5.0)


class Intent:
    """The operator's intent built from keys, a dead-man input: a direction held along
    a world heading at the speed setting.

    Up (down) asks for the speed setting forwards (backwards) along the intended
    heading, for ``hold_timeout`` seconds from the last key: key repeat keeps a held
    arrow alive, and releasing it (or losing the terminal) ends the intent. Left/right
    turn the heading (it starts at the robot's heading when motion is first asked for,
    and follows the robot's heading while no motion is asked for); ``+``/``-`` change the
    speed setting; space stops; quit stops and marks the intent finished.

    Args:
        settings: speeds, steps and the hold timeout.
        clock: monotonic seconds (the time of each key).
    """

    def __init__(
        self,
        settings: KeyboardSettings | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.settings = settings if settings is not None else KeyboardSettings()
        self.clock = clock
        self.speed_setting = self.settings.speed
        self.direction = 0
        self.heading: float | None = None
        self._turns = 0
        self.quit = False
        self.last_key = -math.inf
        self._lock = threading.Lock()

    def apply(self, keys: list[Key], now: float | None = None) -> None:
        """Keys typed at ``now`` (default: the clock's now)."""
        s = self.settings
        now = self.clock() if now is None else now
        with self._lock:
            for key in keys:
                if key == "up":
                    self.direction = 1
                elif key == "down":
                    self.direction = -1
                elif key == "left":
                    self._turns += 1
                elif key == "right":
                    self._turns -= 1
                elif key == "faster":
                    self.speed_setting = min(s.max_speed, self.speed_setting + s.speed_step)
                elif key == "slower":
                    self.speed_setting = max(0.0, self.speed_setting - s.speed_step)
                elif key == "stop":
                    self.direction = 0
                elif key == "quit":
                    self.direction = 0
                    self.quit = True
                self.last_key = now
            if abs(self.speed_setting) < 1e-12:
                self.speed_setting = 0.0

    @property
    def speed(self) -> float:
        """The signed speed asked for now, m/s (0 once the hold timeout has passed)."""
        with self._lock:
            return self._speed(self.clock())

    def _speed(self, now: float) -> float:
        if now - self.last_key > self.settings.hold_timeout:
            self.direction = 0  # released: a later key must ask again
        return self.direction * self.speed_setting

    def velocity(self, pose: Pose, now: float | None = None) -> FloatArray:
        """The nominal velocity (2,) m/s, world frame."""
        now = self.clock() if now is None else now
        with self._lock:
            speed = self._speed(now)
            if self.heading is None or (speed == 0.0 and self._turns == 0):
                self.heading = float(pose[2])
            self.heading += self._turns * self.settings.turn_step
            self._turns = 0
            return speed * np.array([math.cos(self.heading), math.sin(self.heading)])


class KeyboardOperator:
    """Arrow keys on a terminal (default: the controlling terminal), as a dead-man input.

    A background thread reads the terminal, which is put in cbreak mode (keys arrive at
    once, no echo) and restored by :meth:`close`. Its watchdog stops the intent for
    good when the terminal closes or fails (an SSH drop, a closed window) or the reader
    thread dies: :attr:`fault` says why, and :attr:`finished` ends the run, the robot
    stopped. A descriptor that is not a terminal is refused.
    """

    def __init__(
        self,
        fd: int | None = None,
        settings: KeyboardSettings | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._own_fd = fd is None
        if fd is None:
            try:
                fd = os.open("/dev/tty", os.O_RDONLY | os.O_NOCTTY)
            except OSError as exc:
                message = f"--nominal keys needs a terminal to read arrow keys from: {exc}"
                raise OperatorError(message) from exc
        if not os.isatty(fd):
            if self._own_fd:
                os.close(fd)
            message = (
                f"--nominal keys needs a terminal: file descriptor {fd} is not one (keys piped "
                "in cannot be released, so they cannot stop the robot)"
            )
            raise OperatorError(message)
        self.fd = fd
        self.intent = Intent(settings, clock)
        self.watchdog = InputWatchdog(math.inf, clock)
        self._parser = KeyParser()
        import termios
        import tty

        self._saved_mode: list[Any] | None = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="wallguard-keys", daemon=True)
        self.watchdog.thread = self._thread
        self._thread.start()

    def _read(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    ready, _, _ = select.select([self.fd], [], [], 0.05)
                except (OSError, ValueError) as exc:
                    self.watchdog.fail(f"the terminal failed: {exc}")
                    return
                if not ready:
                    continue
                try:
                    data = os.read(self.fd, 64)
                except OSError as exc:
                    self.watchdog.fail(f"the terminal failed: {exc}")
                    return
                if not data:
                    self.watchdog.fail("the terminal closed")
                    return
                self.watchdog.fresh()
                self.intent.apply(self._parser.feed(data))
        except BaseException as exc:
            self.watchdog.fail(f"the key reader failed: {exc!r}")
            raise

    @property
    def fault(self) -> str | None:
        """Why the keyboard can no longer drive (None while it can)."""
        if self._stop.is_set():
            return None
        return self.watchdog.problem()

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        if self.fault is not None:
            return np.zeros(2)
        return self.intent.velocity(pose)

    @property
    def finished(self) -> bool:
        return self.intent.quit or self.fault is not None

    def close(self) -> None:
        """Stop the reader and restore the terminal (a terminal that is gone is left)."""
        import termios

        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._saved_mode is not None:
            with contextlib.suppress(termios.error, OSError):
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved_mode)
            self._saved_mode = None
        if self._own_fd:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self._own_fd = False


# -- specifications ----------------------------------------------------------------------

# SPEC_HELP (what --nominal accepts) lives in wallguard.runtime.help_texts, which
# `wallguard --help` imports without numpy.


def _numbers(spec: str, body: str, counts: tuple[int, ...]) -> list[float]:
    try:
        values = [float(v) for v in body.split(",")] if body else []
    except ValueError:
        values = []
        counts = ()
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        expected = " or ".join(str(c) for c in counts) if counts else "numbers"
        message = (
            f"--nominal {spec!r}: expected {expected} comma-separated finite numbers after ':'"
        )
        raise OperatorError(message)
    return values


def scene_operator(scene: Scene) -> Operator:
    """The scene's own nominal motion (goal mode or constant velocity)."""
    r = scene.robot
    if r.mode == "constant" and r.velocity is not None:
        return ConstantOperator(r.velocity)
    if r.goal is None:
        message = f"scene {scene.name!r} has no goal and no constant velocity"
        raise OperatorError(message)
    return GoalOperator(r.goal, r.speed, r.goal_tolerance)


def operator_from_spec(
    spec: str, scene: Scene | None = None, default_speed: float = 0.2
) -> Operator:
    """Build an operator from a ``--nominal`` specification (see :data:`SPEC_HELP`)."""
    kind, _, body = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "goal":
        values = _numbers(spec, body, (2, 3))
        speed = values[2] if len(values) == 3 else default_speed
        return GoalOperator((values[0], values[1]), speed)
    if kind == "constant":
        vx, vy = _numbers(spec, body, (2,))
        return ConstantOperator((vx, vy))
    if kind == "forward":
        (speed,) = _numbers(spec, body, (1,)) if body else (default_speed,)
        return ConstantOperator((speed, 0.0), frame="base")
    if kind == "keys":
        if not body:
            return KeyboardOperator()
        (hold,) = _numbers(spec, body, (1,))
        try:
            settings = KeyboardSettings(hold_timeout=hold)
        except ValidationError as exc:
            message = f"--nominal {spec!r}: the hold timeout: {exc}"
            raise OperatorError(message) from exc
        return KeyboardOperator(settings=settings)
    if kind == "joystick":
        from wallguard.runtime.joystick import joystick_operator

        return joystick_operator(body.strip())
    if kind == "scene":
        if scene is None:
            message = (
                "--nominal scene needs a scene (synthetic:SCENE sensor or a rendered sequence)"
            )
            raise OperatorError(message)
        return scene_operator(scene)
    message = f"--nominal {spec!r}: unknown kind {kind!r}; expected {SPEC_HELP}"
    raise OperatorError(message)


__all__ = [
    "SPEC_HELP",
    "ConstantOperator",
    "GoalOperator",
    "InputWatchdog",
    "Intent",
    "Key",
    "KeyParser",
    "KeyboardOperator",
    "KeyboardSettings",
    "Operator",
    "OperatorError",
    "operator_from_spec",
    "scene_operator",
]
