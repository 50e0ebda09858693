"""The operator's intent: the nominal velocity X'_e that the impedance model corrects.

Three sources, one interface (:class:`Operator`):

* :class:`GoalOperator`: head for a goal at a set speed (the paper's experiment 1);
* :class:`ConstantOperator`: a constant velocity, in the world frame or the robot's own
  (``forward`` at 0.2 m/s keeps pushing the robot ahead, as a wheelchair user who holds
  the joystick forward);
* :class:`KeyboardOperator`: arrow keys typed in a terminal, as a wheelchair user's
  intent: up/down change the speed in steps, left/right turn the intended heading,
  space stops, ``q`` quits.

All return the nominal velocity in the world (odometry) frame, m/s, given the time and
the robot pose ``(x, y, theta)``.
"""

from __future__ import annotations

import math
import os
import select
import threading
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from interfaces.errors import ValidationError, WallGuardError
from interfaces.scene import Scene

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
        to_goal = np.array([self.goal[0] - pose[0], self.goal[1] - pose[1]], dtype=np.float64)
        distance = float(np.hypot(*to_goal))
        if distance <= self.tolerance:
            self.reached = True
        if self.reached or distance < 1e-9:
            return np.zeros(2)
        return to_goal / distance * self.speed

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


# -- the keyboard ------------------------------------------------------------------------

Key = Literal["up", "down", "left", "right", "stop", "quit"]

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
    """How much each key press changes the intent.

    Attributes:
        speed_step: m/s per up/down press.
        max_speed: m/s, the largest forward (and backward) nominal speed.
        turn_step: radians per left/right press (counter-clockwise for left).
    """

    speed_step: float = 0.05
    max_speed: float = 0.5
    turn_step: float = math.radians(15.0)

    def __post_init__(self) -> None:
        for name in ("speed_step", "max_speed", "turn_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                message = f"KeyboardSettings.{name} must be a finite number > 0, got {value!r}"
                raise ValidationError(message)


class Intent:
    """The operator's intent built from keys: a speed along a world heading.

    The heading starts at the robot's heading the first time it is asked for a velocity;
    left/right turn it by ``turn_step``, up/down add ``speed_step`` (negative: backwards),
    stop sets the speed to zero and quit also marks the intent finished.
    """

    def __init__(self, settings: KeyboardSettings | None = None) -> None:
        self.settings = settings if settings is not None else KeyboardSettings()
        self.speed = 0.0
        self.heading: float | None = None
        self._turns = 0
        self.quit = False
        self._lock = threading.Lock()

    def apply(self, keys: list[Key]) -> None:
        s = self.settings
        with self._lock:
            for key in keys:
                if key == "up":
                    self.speed = min(s.max_speed, self.speed + s.speed_step)
                elif key == "down":
                    self.speed = max(-s.max_speed, self.speed - s.speed_step)
                elif key == "left":
                    self._turns += 1
                elif key == "right":
                    self._turns -= 1
                elif key == "stop":
                    self.speed = 0.0
                elif key == "quit":
                    self.speed = 0.0
                    self.quit = True
            if abs(self.speed) < 1e-12:
                self.speed = 0.0

    def velocity(self, pose: Pose) -> FloatArray:
        """The nominal velocity (2,) m/s, world frame."""
        with self._lock:
            if self.heading is None:
                self.heading = float(pose[2])
            self.heading += self._turns * self.settings.turn_step
            self._turns = 0
            return self.speed * np.array([math.cos(self.heading), math.sin(self.heading)])


class KeyboardOperator:
    """Arrow keys on a terminal file descriptor (default: the controlling terminal).

    A background thread reads the descriptor; when it is a terminal it is put in cbreak
    mode (keys arrive at once, no echo) and restored by :meth:`close`.
    """

    def __init__(self, fd: int | None = None, settings: KeyboardSettings | None = None) -> None:
        self._own_fd = fd is None
        if fd is None:
            try:
                fd = os.open("/dev/tty", os.O_RDONLY | os.O_NOCTTY)
            except OSError as exc:
                message = f"--nominal keys needs a terminal to read arrow keys from: {exc}"
                raise OperatorError(message) from exc
        self.fd = fd
        self.intent = Intent(settings)
        self._parser = KeyParser()
        self._saved_mode: list | None = None
        if os.isatty(fd):
            import termios
            import tty

            self._saved_mode = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="wallguard-keys", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.fd], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(self.fd, 64)
            except OSError:
                return
            if not data:
                return
            self.intent.apply(self._parser.feed(data))

    def nominal(self, t: float, pose: Pose) -> FloatArray:
        return self.intent.velocity(pose)

    @property
    def finished(self) -> bool:
        return self.intent.quit

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._saved_mode is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved_mode)
            self._saved_mode = None
        if self._own_fd:
            os.close(self.fd)
            self._own_fd = False


# -- specifications ----------------------------------------------------------------------

SPEC_HELP = (
    "goal:X,Y[,SPEED] (head for a world point), constant:VX,VY (world frame), "
    "forward:SPEED (straight ahead in the robot frame), keys (arrow keys), "
    "scene (the scene's own goal or velocity)"
)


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
        return KeyboardOperator()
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
