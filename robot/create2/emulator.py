"""A byte-level iRobot Create 2 on a pseudo-terminal.

:class:`Create2Emulator` opens a pty (``os.openpty``) and behaves like the robot behind
a USB serial cable, so a driver talks to it through the real serial stack (pyserial
opening ``/dev/pts/N``):

* the Off / Passive / Safe / Full mode machine, each opcode accepted only in the modes
  the spec allows; commands wait for all their data bytes ([SPEC] p. 8);
* Sensors, Query List, and Stream frames every 15 ms with their checksum; Distance and
  Angle reset on every report; Pause/Resume;
* wheel kinematics: Drive (velocity, radius), Drive Direct and Drive PWM, the 500 mm/s
  limit, an acceleration ramp, encoder counts that follow the *commanded* direction
  (the encoders are not quadrature, [SPEC] p. 30) and roll over at 16 bits;
* a world given by the application (``world(x, y, t) -> (distances, points)``): the
  robot stops at contact and its bumper switches close (left, right or both by the
  contact's bearing); the light bumper sees obstacles within ``light_range``;
* Safe -> Passive with motors stopped on a wheel drop, a cliff while moving forward
  (or turning tightly backwards), or the charger;
* the reset banner on Reset (7), charging text while on the charger, the 5-minute
  Passive sleep;
* injectable faults: corrupted and dropped bytes (one-shot or at a rate), ASCII text,
  transmit stalls, and port loss (the pty disappears and comes back, like a USB cable
  pulled and replugged; with ``link`` the stable path a udev rule would give).

The robot keeps executing its last drive command while the port is gone, as the real
one does: only the driver's stop on reconnect ends it.

Units: the protocol's (mm/s, counts) on the wire, SI (m, s, rad) in the Python API.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robot.create2.odometry import METRES_PER_COUNT, WHEEL_BASE
from robot.create2.protocol import (
    BAUD_CODES,
    BUMP_LEFT,
    BUMP_RIGHT,
    GROUPS,
    MAX_WHEEL_SPEED_MM_S,
    PACKETS,
    RADIUS_STRAIGHT,
    RADIUS_STRAIGHT_ALT,
    RADIUS_TURN_CCW,
    RADIUS_TURN_CW,
    STREAM_PERIOD,
    WHEEL_DROP_LEFT,
    WHEEL_DROP_RIGHT,
    Command,
    CommandParser,
    OIMode,
    Opcode,
    encode_packets,
    encode_stream_frame,
    members,
)
from robot.diffdrive import integrate_arc, ramp_segments, wrap_angle
from robot.errors import ParameterError, RobotError
from robot.limits import limit_wheel_accel

#: (x, y, t) -> (distances (P,) metres, signed, footprint to each obstacle;
#: nearest points (P, 2 or 3) metres, world frame). ``datasets.geometry.Clearance.
#: nearest_points`` has this shape; the application builds it from a scene.
WorldFn = Callable[[float, float, float], tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]

#: A shortened reset banner as posted by users (CR LF line ends), firmware 3.7.7.
DEFAULT_BANNER: tuple[str, ...] = (
    "bl-start",
    "STR730",
    "bootloader id: #x47135160 6BFA3FFF",
    "bootloader info rev: #xF000",
    "bootloader rev: #x0001",
    "2007-05-14-1715-L",
    "Roomba by iRobot!",
    "stm32",
    "2018-07-19-1005-L",
    "battery-current-zero 253",
    "r3-robot/tags/release-stm32-3.7.7:6913 CLEAN",
    "bootloader-version 3",
    "flash info crc passed: 1",
    "processor-sleep",
)

#: Bearings of the six light-bumper sensors, radians CCW from the heading
#: (left, front left, centre left, centre right, front right, right).
LIGHT_BUMPER_BEARINGS: tuple[float, ...] = tuple(
    math.radians(a) for a in (70.0, 40.0, 12.0, -12.0, -40.0, -70.0)
)


class EmulatorError(RobotError):
    """The emulator cannot start or was misused."""


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """Behaviour of the emulated robot.

    Attributes:
        stream_period: seconds between stream frames and physics updates (15 ms).
        max_wheel_accel: wheel acceleration of the motor ramp, m/s^2 (not in the spec;
            ``math.inf``: instant).
        wheel_base: metres.
        metres_per_count: wheel travel per encoder count.
        robot_radius: metres, for the Safe-mode cliff rule (turning tighter than one
            robot radius while backing up).
        contact_tolerance: metres; clearance at or below this presses the bumper.
        light_range: metres; obstacles nearer than this light the light bumper.
        sleep_after: seconds of inactivity in Passive before the robot sleeps (300).
        battery_capacity: ampere-hours; battery_charge: the starting charge, Ah.
        charging_text: print a status line every second while charging, like the robot.
        drop_rate, corrupt_rate: probability that each transmitted byte is dropped, or
            has a bit flipped (fault injection, 0 for a clean line).
        seed: for the fault injection's random numbers.
        banner: lines printed on Reset.
        mode_report_offset: added to the mode in packet 35 (1 mimics the Roomba 6xx
            units that report mode + 1, create_robot#64).
        command_latency: seconds each received byte waits before the robot acts on it,
            while the stream goes on (a slow USB adapter or a busy host; fault injection,
            0 for none).
    """

    stream_period: float = STREAM_PERIOD
    max_wheel_accel: float = 1.5
    wheel_base: float = WHEEL_BASE
    metres_per_count: float = METRES_PER_COUNT
    robot_radius: float = 0.17
    contact_tolerance: float = 0.002
    light_range: float = 0.12
    sleep_after: float = 300.0
    battery_capacity: float = 2.696
    battery_charge: float = 2.2
    charging_text: bool = True
    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    seed: int = 0
    banner: tuple[str, ...] = DEFAULT_BANNER
    mode_report_offset: int = 0
    command_latency: float = 0.0

    def __post_init__(self) -> None:
        if self.mode_report_offset not in (0, 1):
            message = (
                f"EmulatorConfig.mode_report_offset must be 0 or 1, got {self.mode_report_offset!r}"
            )
            raise ParameterError(message)
        positive = (
            "stream_period",
            "wheel_base",
            "metres_per_count",
            "robot_radius",
            "light_range",
            "sleep_after",
            "battery_capacity",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                message = f"EmulatorConfig.{name} must be a finite number > 0, got {value!r}"
                raise ParameterError(message)
        if not self.max_wheel_accel > 0:
            message = f"EmulatorConfig.max_wheel_accel must be > 0 (inf allowed), got {self.max_wheel_accel!r}"
            raise ParameterError(message)
        for name in ("drop_rate", "corrupt_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                message = f"EmulatorConfig.{name} must be a probability in [0, 1], got {value!r}"
                raise ParameterError(message)
        if not 0.0 <= self.battery_charge <= self.battery_capacity:
            message = (
                f"EmulatorConfig.battery_charge must be in [0, battery_capacity="
                f"{self.battery_capacity}], got {self.battery_charge!r}"
            )
            raise ParameterError(message)
        if self.contact_tolerance < 0:
            message = (
                f"EmulatorConfig.contact_tolerance must be >= 0, got {self.contact_tolerance!r}"
            )
            raise ParameterError(message)
        if not (math.isfinite(self.command_latency) and 0.0 <= self.command_latency <= 10.0):
            message = (
                f"EmulatorConfig.command_latency must be in [0, 10] seconds, "
                f"got {self.command_latency!r}"
            )
            raise ParameterError(message)


@dataclass(slots=True)
class _Robot:
    """The emulated robot's mutable state (guarded by the emulator's lock)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    mode: OIMode = OIMode.OFF
    asleep: bool = False
    # commanded wheel speeds, mm/s, and the actual ones, m/s
    cmd_left: float = 0.0
    cmd_right: float = 0.0
    v_left: float = 0.0
    v_right: float = 0.0
    requested_velocity: int = 0
    requested_radius: int = 0
    requested_left: int = 0
    requested_right: int = 0
    # encoders: cumulative counts (unbounded; sent modulo 2^16) and fractions
    left_counts: int = 0
    right_counts: int = 0
    left_fraction: float = 0.0
    right_fraction: float = 0.0
    distance_mm: float = 0.0
    angle_deg: float = 0.0
    stalled: bool = False
    bumps: int = 0
    bump_onset: float | None = None
    wheel_drop_left: bool = False
    wheel_drop_right: bool = False
    cliffs: list[bool] = field(default_factory=lambda: [False] * 4)
    light_signals: list[int] = field(default_factory=lambda: [0] * 6)
    charger: bool = False
    charge: float = 0.0
    current: float = 0.0
    leds: tuple[int, int, int] = (0, 0, 0)
    songs: dict[int, bytes] = field(default_factory=dict)
    song_playing: int | None = None
    song_end: float = 0.0
    stream_ids: tuple[int, ...] = ()
    stream_active: bool = False
    baud: int = 115200
    last_activity: float = 0.0


class Create2Emulator:
    """An emulated Create 2 on a pseudo-terminal.

    Args:
        config: behaviour and fault rates.
        world: obstacles as signed distances and nearest points (see :data:`WorldFn`);
            None for an empty floor.
        pose: start pose (x, y, theta) in the world frame, metres and radians.
        link: a path at which to keep a symlink to the current pty (a stable device
            name across port loss, like ``/dev/serial/by-id/...``); None for none.

    Use as a context manager, or call :meth:`start` and :meth:`close`.
    """

    def __init__(
        self,
        config: EmulatorConfig | None = None,
        world: WorldFn | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        link: str | os.PathLike[str] | None = None,
    ) -> None:
        self.config = config if config is not None else EmulatorConfig()
        self.world = world
        self._start_pose = (float(pose[0]), float(pose[1]), wrap_angle(float(pose[2])))
        self.link = Path(link) if link is not None else None
        self._lock = threading.RLock()
        self._robot = _Robot()
        self._parser = CommandParser()
        self._rng = np.random.default_rng(self.config.seed)
        self._master: int | None = None
        self._keeper: int | None = None
        self._device: str | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._t0 = 0.0
        self._last_physics = 0.0
        self._next_tick = 0.0
        self._next_text = 0.0
        # faults
        self._corrupt_frames = 0
        self._drop_frames = 0
        self._pending_text = bytearray()
        self._stall_until = 0.0
        self._port_back_at: float | None = None
        self._lose_request: float | None = None
        self._arriving: deque[tuple[float, bytes]] = deque()  # (due time, bytes) under latency
        self._drop_rate = self.config.drop_rate
        self._corrupt_rate = self.config.corrupt_rate
        # bookkeeping, for tests and the CLI
        self.received: deque[tuple[float, Command]] = deque(maxlen=2000)
        self.frames_sent = 0
        self.bytes_lost = 0
        self.port_generation = 0
        self._reset_state(self._start_pose)

    # ------------------------------------------------------------------ life cycle

    def __enter__(self) -> Create2Emulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> Create2Emulator:
        """Open the pty and start the robot's thread; returns self."""
        if self._running:
            return self
        self._open_port()
        now = time.monotonic()
        self._t0 = now
        self._last_physics = now
        self._next_tick = now + self.config.stream_period
        self._next_text = now  # the first charging line comes at once
        with self._lock:
            self._robot.last_activity = now
        self._running = True
        self._thread = threading.Thread(target=self._run, name="create2-emulator", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread, close the pty and remove the link."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_port()

    @property
    def device_path(self) -> str:
        """The current pty slave path (``/dev/pts/N``); it changes after a port loss."""
        if self._device is None:
            message = "the emulator is not started (or its port is down)"
            raise EmulatorError(message)
        return self._device

    @property
    def port(self) -> str:
        """The path a driver should open: the link if there is one, else the pty."""
        return str(self.link) if self.link is not None else self.device_path

    @property
    def port_up(self) -> bool:
        """Whether the pty currently exists."""
        return self._master is not None

    def _open_port(self) -> None:
        master, slave = os.openpty()
        # raw mode from the first byte: no echo, no CR/LF translation, 8 bits
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master = master
        self._keeper = slave  # held open so that the pty outlives a client's close
        self._device = os.ttyname(slave)
        self.port_generation += 1
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self._device)
            tmp.replace(self.link)

    def _close_port(self) -> None:
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()
        for fd in (self._master, self._keeper):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = None
        self._keeper = None
        self._device = None
        self._arriving.clear()  # bytes still in the adapter go with the cable

    # ------------------------------------------------------------------ ground truth and controls

    @property
    def time(self) -> float:
        """Seconds since :meth:`start`."""
        return time.monotonic() - self._t0

    @property
    def pose(self) -> tuple[float, float, float]:
        """True pose (x, y, theta): metres, metres, radians, world frame."""
        with self._lock:
            return (self._robot.x, self._robot.y, self._robot.theta)

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Actual wheel speeds (left, right), m/s."""
        with self._lock:
            return (self._robot.v_left, self._robot.v_right)

    @property
    def commanded(self) -> tuple[float, float]:
        """Commanded wheel speeds (left, right), m/s."""
        with self._lock:
            return (self._robot.cmd_left / 1000.0, self._robot.cmd_right / 1000.0)

    @property
    def mode(self) -> OIMode:
        """The OI mode (Off while asleep)."""
        with self._lock:
            return OIMode.OFF if self._robot.asleep else self._robot.mode

    @property
    def bumps(self) -> tuple[bool, bool]:
        """(left, right) bumper switches."""
        with self._lock:
            b = self._robot.bumps
            return (bool(b & BUMP_LEFT), bool(b & BUMP_RIGHT))

    @property
    def bump_onset(self) -> float | None:
        """Emulator time (s since start) at which the bumper last closed, or None."""
        with self._lock:
            return self._robot.bump_onset

    @property
    def encoder_counts(self) -> tuple[int, int]:
        """Cumulative (left, right) encoder counts, as signed 16-bit numbers."""
        with self._lock:
            return (_s16(self._robot.left_counts), _s16(self._robot.right_counts))

    @property
    def leds(self) -> tuple[int, int, int]:
        """The last LEDs command's (bits, colour, intensity)."""
        with self._lock:
            return self._robot.leds

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """Carry the robot to a pose (the encoders do not count)."""
        with self._lock:
            self._robot.x, self._robot.y, self._robot.theta = x, y, wrap_angle(theta)

    def set_encoder_counts(self, left: int, right: int) -> None:
        """Preset the cumulative counts (e.g. near the 16-bit wrap)."""
        with self._lock:
            self._robot.left_counts, self._robot.right_counts = left, right

    def set_wheel_drop(self, left: bool = False, right: bool = False) -> None:
        """Lift (True) or set down each wheel."""
        with self._lock:
            self._robot.wheel_drop_left, self._robot.wheel_drop_right = left, right

    def set_cliff(
        self,
        left: bool = False,
        front_left: bool = False,
        front_right: bool = False,
        right: bool = False,
    ) -> None:
        """Set the four cliff sensors (True: no floor under it)."""
        with self._lock:
            self._robot.cliffs = [left, front_left, front_right, right]

    def set_charger(self, present: bool) -> None:
        """Plug the charger in (True) or out."""
        with self._lock:
            self._robot.charger = present

    def press_button(self) -> None:
        """Press Clean: wakes a sleeping or powered-down robot (the OI is then Off)."""
        with self._lock:
            if self._robot.asleep:
                self._robot.asleep = False
                self._robot.mode = OIMode.OFF
            self._robot.last_activity = time.monotonic()

    # ------------------------------------------------------------------ faults

    def corrupt_next_frames(self, count: int = 1) -> None:
        """Flip one byte (not the header) in each of the next ``count`` stream frames."""
        with self._lock:
            self._corrupt_frames += count

    def drop_byte_next_frames(self, count: int = 1) -> None:
        """Drop one byte from each of the next ``count`` stream frames."""
        with self._lock:
            self._drop_frames += count

    def send_text(self, text: str | bytes) -> None:
        """Transmit ASCII text before the next frame (firmware messages)."""
        data = text.encode("ascii") if isinstance(text, str) else bytes(text)
        with self._lock:
            self._pending_text += data

    def set_noise(self, drop_rate: float = 0.0, corrupt_rate: float = 0.0) -> None:
        """Per-byte probability of dropping or corrupting each transmitted byte."""
        for name, value in (("drop_rate", drop_rate), ("corrupt_rate", corrupt_rate)):
            if not 0.0 <= value <= 1.0:
                message = f"set_noise: {name} must be in [0, 1], got {value!r}"
                raise ParameterError(message)
        with self._lock:
            self._drop_rate, self._corrupt_rate = drop_rate, corrupt_rate

    def stall(self, seconds: float) -> None:
        """Transmit nothing for ``seconds`` (the robot still receives and moves)."""
        with self._lock:
            self._stall_until = time.monotonic() + seconds

    def lose_port(self, seconds: float) -> None:
        """Make the pty disappear for ``seconds``, then open a new one (and relink).

        A client's open port reads EOF/EIO, as when a USB cable is pulled. The robot
        keeps its last drive command meanwhile.
        """
        if seconds < 0:
            message = f"lose_port: seconds must be >= 0, got {seconds!r}"
            raise ParameterError(message)
        with self._lock:
            self._lose_request = seconds  # the robot's thread closes its own fds

    # ------------------------------------------------------------------ the robot's loop

    def _run(self) -> None:
        while self._running:
            now = time.monotonic()
            with self._lock:
                lose, self._lose_request = self._lose_request, None
            if lose is not None:
                self._close_port()
                self._port_back_at = now + lose
            if self._master is None:
                back = self._port_back_at
                if back is not None and now >= back:
                    with self._lock:
                        self._port_back_at = None
                    self._open_port()
            wake = min(self._next_tick, self._arriving[0][0]) if self._arriving else self._next_tick
            timeout = max(0.0, min(wake - now, 0.05))
            master = self._master
            data = b""
            if master is not None:
                try:
                    readable, _, _ = select.select([master], [], [], timeout)
                    if readable:
                        data = os.read(master, 4096)
                except (OSError, ValueError):
                    data = b""  # the port was closed under us (port loss)
            else:
                time.sleep(timeout)
            now = time.monotonic()
            data = self._delayed(data, now)
            with self._lock:
                if data:
                    # the motion up to now happened under the old command
                    self._integrate(now)
                    for command in self._parser.feed(data):
                        self.received.append((now - self._t0, command))
                        self._handle(command, now)
                if now >= self._next_tick:
                    self._physics(now)
                    self._emit_tick(now)
                    self._robot.stalled = False  # a stall is reported for its tick
                    self._next_tick += self.config.stream_period
                    if self._next_tick < now:  # fell behind: skip, do not burst
                        self._next_tick = now + self.config.stream_period

    def _delayed(self, data: bytes, now: float) -> bytes:
        """The received bytes the robot acts on now: all of them without a command
        latency, else those that arrived at least ``command_latency`` ago."""
        latency = self.config.command_latency
        if latency <= 0.0:
            return data
        if data:
            self._arriving.append((now + latency, data))
        due = bytearray()
        while self._arriving and self._arriving[0][0] <= now:
            due += self._arriving.popleft()[1]
        return bytes(due)

    # ------------------------------------------------------------------ commands

    def _handle(self, command: Command, now: float) -> None:
        r = self._robot
        op, data = command.opcode, command.data
        if r.asleep:
            return
        r.last_activity = now
        if op == Opcode.RESET:
            self._reset(now)
            return
        if r.mode == OIMode.OFF:
            if op == Opcode.START:
                r.mode = OIMode.PASSIVE
            return  # Off listens for Start only
        if op == Opcode.START:
            self._enter_passive()
        elif op == Opcode.STOP:
            self._stop_motors()
            r.mode = OIMode.OFF
            r.stream_active = False
        elif op == Opcode.BAUD:
            if data[0] in BAUD_CODES:
                r.baud = BAUD_CODES[data[0]]
        elif op in (Opcode.SAFE, Opcode.CONTROL):
            r.mode = OIMode.SAFE
            r.leds = (0, 0, 0)
        elif op == Opcode.FULL:
            r.mode = OIMode.FULL
        elif op == Opcode.POWER:
            self._enter_passive()
            r.asleep = True  # powered down until a button press
            r.stream_active = False
        elif op in (Opcode.SPOT, Opcode.CLEAN, Opcode.MAX, Opcode.SEEK_DOCK):
            self._enter_passive()
        elif op == Opcode.SONG:
            r.songs[data[0]] = bytes(data[2:])
        elif op == Opcode.SENSORS:
            self._reply(data[:1])
        elif op == Opcode.QUERY_LIST:
            self._reply(data[1:])
        elif op == Opcode.STREAM:
            ids = tuple(data[1:])
            if all(i in PACKETS or i in GROUPS for i in ids):
                r.stream_ids = ids
                r.stream_active = bool(ids)
        elif op == Opcode.PAUSE_RESUME_STREAM:
            r.stream_active = bool(data[0]) and bool(r.stream_ids)
        elif r.mode in (OIMode.SAFE, OIMode.FULL):
            self._actuate(op, data, now)
        # actuator commands in Passive are ignored (their data bytes were consumed)

    def _actuate(self, op: int, data: bytes, now: float) -> None:
        r = self._robot
        lim = MAX_WHEEL_SPEED_MM_S
        if op == Opcode.DRIVE:
            velocity = int.from_bytes(data[0:2], "big", signed=True)
            radius = int.from_bytes(data[2:4], "big", signed=True)
            velocity = max(-lim, min(lim, velocity))
            r.requested_velocity, r.requested_radius = velocity, radius
            r.cmd_left, r.cmd_right = self._drive_wheels(velocity, radius)
        elif op == Opcode.DRIVE_DIRECT:
            right = max(-lim, min(lim, int.from_bytes(data[0:2], "big", signed=True)))
            left = max(-lim, min(lim, int.from_bytes(data[2:4], "big", signed=True)))
            r.requested_right, r.requested_left = right, left
            r.cmd_left, r.cmd_right = float(left), float(right)
        elif op == Opcode.DRIVE_PWM:
            right = max(-255, min(255, int.from_bytes(data[0:2], "big", signed=True)))
            left = max(-255, min(255, int.from_bytes(data[2:4], "big", signed=True)))
            r.cmd_left, r.cmd_right = left / 255 * lim, right / 255 * lim
        elif op == Opcode.LEDS:
            r.leds = (data[0], data[1], data[2])
        elif op == Opcode.PLAY:
            song = r.songs.get(data[0])
            if song:
                r.song_playing = data[0]
                r.song_end = now + sum(song[1::2]) / 64.0

    def _drive_wheels(self, velocity: int, radius: int) -> tuple[float, float]:
        """Wheel speeds (left, right), mm/s, for Drive (velocity, radius)."""
        half = 500.0 * self.config.wheel_base  # half the wheel base in mm
        if radius in (RADIUS_STRAIGHT, RADIUS_STRAIGHT_ALT) or radius == 0:
            return float(velocity), float(velocity)
        if radius == RADIUS_TURN_CW:
            return float(velocity), float(-velocity)
        if radius == RADIUS_TURN_CCW:
            return float(-velocity), float(velocity)
        left = velocity * (radius - half) / radius
        right = velocity * (radius + half) / radius
        peak = max(abs(left), abs(right))
        if peak > MAX_WHEEL_SPEED_MM_S:  # both scaled: the radius is kept
            left, right = (v * MAX_WHEEL_SPEED_MM_S / peak for v in (left, right))
        return left, right

    def _enter_passive(self) -> None:
        self._stop_motors()
        self._robot.mode = OIMode.PASSIVE

    def _stop_motors(self) -> None:
        r = self._robot
        r.cmd_left = r.cmd_right = 0.0
        r.requested_velocity = r.requested_left = r.requested_right = 0
        r.requested_radius = 0

    def _reset(self, now: float) -> None:
        r = self._robot
        self._stop_motors()
        r.mode = OIMode.OFF
        r.stream_active = False
        r.stream_ids = ()
        r.songs.clear()
        self._parser.clear()
        banner = "".join(line + "\r\n" for line in self.config.banner)
        self._transmit(banner.encode("ascii"), now, raw=True)

    def _reset_state(self, pose: tuple[float, float, float]) -> None:
        r = self._robot
        r.x, r.y, r.theta = pose
        r.charge = self.config.battery_charge

    def _reply(self, ids: bytes) -> None:
        """Answer Sensors / Query List with the raw data of ``ids``."""
        try:
            for packet_id in ids:
                members(packet_id)
        except RobotError:
            return  # the robot ignores a request for an unknown packet
        values = self._values()
        self._transmit(encode_packets(ids, values), time.monotonic(), raw=True)
        self._after_report(ids)

    def _after_report(self, ids: tuple[int, ...] | bytes) -> None:
        flat = {m for packet_id in ids for m in members(packet_id)}
        if 19 in flat:
            self._robot.distance_mm = 0.0
        if 20 in flat:
            self._robot.angle_deg = 0.0

    # ------------------------------------------------------------------ physics

    def _physics(self, now: float) -> None:
        self._integrate(now)
        self._sense(now)
        self._safety(now)
        self._battery(now, self.config.stream_period)

    def _integrate(self, now: float) -> None:
        """Move the robot from the last integration time to ``now`` with the current command."""
        elapsed = now - self._last_physics
        if elapsed <= 0.0:
            return
        self._last_physics = now
        step = self.config.stream_period
        # equal sub-steps of at most one period (a late tick is caught up, not skipped)
        count = max(1, math.ceil(elapsed / step - 1e-9))
        dt = elapsed / count
        for k in range(count):
            self._physics_step(dt, now - elapsed + (k + 1) * dt)

    def _physics_step(self, dt: float, now: float) -> None:
        r = self._robot
        cfg = self.config
        cmd_left, cmd_right = r.cmd_left / 1000.0, r.cmd_right / 1000.0
        if r.mode not in (OIMode.SAFE, OIMode.FULL) or r.asleep:
            cmd_left = cmd_right = 0.0
        # the motor ramp: both wheels reach the command together
        previous = (r.v_left, r.v_right)
        command = (cmd_left, cmd_right)
        segments = ramp_segments(previous, command, cfg.max_wheel_accel, dt)
        r.v_left, r.v_right = limit_wheel_accel(previous, command, cfg.max_wheel_accel, dt)
        travel_left = travel_right = 0.0
        blocked = False
        for duration, mean_left, mean_right in segments:
            v = 0.5 * (mean_left + mean_right)
            omega = (mean_right - mean_left) / cfg.wheel_base
            start = (r.x, r.y, r.theta)
            fraction = 1.0
            if self.world is not None and (mean_left != 0.0 or mean_right != 0.0):
                fraction = self._free_fraction(start, v, omega, duration, now)
            r.x, r.y, r.theta = integrate_arc(start, v, omega, duration * fraction)
            travel_left += mean_left * duration * fraction
            travel_right += mean_right * duration * fraction
            if fraction < 1.0:
                blocked = True
                break
        if blocked:
            r.stalled = True
            r.v_left = r.v_right = 0.0  # the wheels stall against the obstacle
        self._count(travel_left, travel_right, cmd_left, cmd_right)

    def _clearance(self, x: float, y: float, now: float) -> float:
        assert self.world is not None
        distances, _ = self.world(x, y, now - self._t0)
        return float(np.min(distances)) if len(distances) else math.inf

    def _free_fraction(
        self, start: tuple[float, float, float], v: float, omega: float, dt: float, now: float
    ) -> float:
        """The fraction of this step the robot can move before it touches an obstacle."""
        end = integrate_arc(start, v, omega, dt)
        d_end = self._clearance(end[0], end[1], now)
        if d_end > 0.0:
            return 1.0
        d_start = self._clearance(start[0], start[1], now)
        if d_end > d_start:
            return 1.0  # already in contact (a moving obstacle) and getting free
        lo, hi = 0.0, 1.0  # free at lo, in contact at hi
        for _ in range(8):  # 1/256 of a step: < 0.03 mm at 0.5 m/s
            mid = 0.5 * (lo + hi)
            p = integrate_arc(start, v, omega, dt * mid)
            if self._clearance(p[0], p[1], now) > 0.0:
                lo = mid
            else:
                hi = mid
        return lo

    def _count(
        self, travel_left: float, travel_right: float, cmd_left: float, cmd_right: float
    ) -> None:
        """Encoder counts: square-wave encoders count in the commanded direction ([SPEC] p. 30)."""
        r = self._robot
        mpc = self.config.metres_per_count
        sign_left = -1.0 if cmd_left < 0 else 1.0
        sign_right = -1.0 if cmd_right < 0 else 1.0
        r.left_fraction += sign_left * abs(travel_left) / mpc
        r.right_fraction += sign_right * abs(travel_right) / mpc
        whole_left = math.trunc(r.left_fraction)
        whole_right = math.trunc(r.right_fraction)
        r.left_fraction -= whole_left
        r.right_fraction -= whole_right
        r.left_counts += whole_left
        r.right_counts += whole_right
        r.distance_mm += 500.0 * (travel_left + travel_right)
        r.angle_deg += math.degrees((travel_right - travel_left) / self.config.wheel_base)

    def _sense(self, now: float) -> None:
        """Bumper and light bumper from the world."""
        r = self._robot
        before = r.bumps
        self._sense_world(now)
        if r.bumps and not before:
            r.bump_onset = now - self._t0

    def _sense_world(self, now: float) -> None:
        r = self._robot
        r.bumps = 0
        r.light_signals = [0] * 6
        if self.world is None:
            return
        distances, points = self.world(r.x, r.y, now - self._t0)
        cfg = self.config
        for d, point in zip(
            np.asarray(distances, dtype=np.float64), np.asarray(points, dtype=np.float64)
        ):
            if d > cfg.light_range:
                continue
            bearing = wrap_angle(math.atan2(point[1] - r.y, point[0] - r.x) - r.theta)
            if d <= cfg.contact_tolerance and abs(bearing) <= math.pi / 2:
                # the bumper spans the front half; a hit near the middle closes both switches
                if bearing >= -math.radians(20.0):
                    r.bumps |= BUMP_LEFT
                if bearing <= math.radians(20.0):
                    r.bumps |= BUMP_RIGHT
            nearest = min(
                range(6), key=lambda k: abs(wrap_angle(bearing - LIGHT_BUMPER_BEARINGS[k]))
            )
            if abs(wrap_angle(bearing - LIGHT_BUMPER_BEARINGS[nearest])) <= math.radians(20.0):
                signal = round(4095 * max(0.0, 1.0 - max(d, 0.0) / cfg.light_range))
                r.light_signals[nearest] = max(r.light_signals[nearest], signal)

    def _safety(self, now: float) -> None:
        """Safe mode's reversion to Passive ([SPEC] p. 7), and the Passive sleep."""
        r = self._robot
        if r.mode == OIMode.SAFE:
            v = 0.5 * (r.cmd_left + r.cmd_right)  # mm/s
            omega = (r.cmd_right - r.cmd_left) / (1000.0 * self.config.wheel_base)  # rad/s
            moving = r.cmd_left != 0.0 or r.cmd_right != 0.0
            radius = abs(v / omega) / 1000.0 if omega else math.inf  # metres
            tight = radius < self.config.robot_radius
            cliff_trip = any(r.cliffs) and moving and (v > 0 or tight)
            if r.wheel_drop_left or r.wheel_drop_right or cliff_trip or r.charger:
                self._enter_passive()
        if (
            r.mode == OIMode.PASSIVE
            and not r.charger
            and now - r.last_activity > self.config.sleep_after
        ):
            r.asleep = True
            r.stream_active = False

    def _battery(self, now: float, dt: float) -> None:
        r = self._robot
        cfg = self.config
        charging = r.charger and r.mode in (OIMode.PASSIVE, OIMode.OFF)
        if charging:
            r.current = 1.5 if r.charge < cfg.battery_capacity else 0.05
        else:
            r.current = -(0.2 + 1.2 * (abs(r.v_left) + abs(r.v_right)))
        r.charge = min(cfg.battery_capacity, max(0.0, r.charge + r.current * dt / 3600.0))
        if charging and cfg.charging_text and now >= self._next_text:
            self._next_text = now + 1.0
            line = (
                f"bat:   min {int((now - self._t0) // 60)}  sec {int((now - self._t0) % 60)}  "
                f"mV {self._voltage_mv()}  mA {int(r.current * 1000)}  tenths-deg-C 250  "
                f"mAH {int(r.charge * 1000)}  state {self._charging_state()}\r\n"
            )
            self._pending_text += line.encode("ascii")

    def _voltage_mv(self) -> int:
        fraction = self._robot.charge / self.config.battery_capacity
        return int(13400 + 3000 * fraction)

    def _charging_state(self) -> int:
        r = self._robot
        if not r.charger or r.mode in (OIMode.SAFE, OIMode.FULL):
            return 0
        return 3 if r.charge >= self.config.battery_capacity else 2

    # ------------------------------------------------------------------ sensor values and output

    def _values(self) -> dict[int, int]:
        r = self._robot
        bumps = r.bumps
        if r.wheel_drop_right:
            bumps |= WHEEL_DROP_RIGHT
        if r.wheel_drop_left:
            bumps |= WHEEL_DROP_LEFT
        light_bits = sum(1 << k for k, s in enumerate(r.light_signals) if s >= 100)
        cliff_signals = [50 if c else 2800 for c in r.cliffs]
        song_playing = r.song_playing is not None and time.monotonic() < r.song_end
        values = {
            7: bumps,
            8: int(r.light_signals[5] >= 100),
            9: int(r.cliffs[0]),
            10: int(r.cliffs[1]),
            11: int(r.cliffs[2]),
            12: int(r.cliffs[3]),
            13: 0,
            14: 0b11000 if r.stalled else 0,
            15: 0,
            16: 0,
            17: 0,
            18: 0,
            19: _clamp16(round(r.distance_mm)),
            20: _clamp16(round(r.angle_deg)),
            21: self._charging_state(),
            22: self._voltage_mv(),
            23: _clamp16(round(r.current * 1000)),
            24: 25,
            25: round(r.charge * 1000),
            26: round(self.config.battery_capacity * 1000),
            27: r.light_signals[5] // 4,
            28: cliff_signals[0],
            29: cliff_signals[1],
            30: cliff_signals[2],
            31: cliff_signals[3],
            32: 0,
            33: 0,
            34: 1 if r.charger else 0,
            35: int(r.mode) + self.config.mode_report_offset,
            36: r.song_playing or 0,
            37: int(song_playing),
            38: len(r.stream_ids),
            39: r.requested_velocity,
            40: _clamp16(r.requested_radius),
            41: r.requested_right,
            42: r.requested_left,
            43: _s16(r.left_counts),
            44: _s16(r.right_counts),
            45: light_bits,
            46: r.light_signals[0],
            47: r.light_signals[1],
            48: r.light_signals[2],
            49: r.light_signals[3],
            50: r.light_signals[4],
            51: r.light_signals[5],
            52: 0,
            53: 0,
            54: round(200 * abs(r.v_left) / 0.5) if not r.stalled else 900,
            55: round(200 * abs(r.v_right) / 0.5) if not r.stalled else 900,
            56: 0,
            57: 0,
            58: 1 if (abs(r.v_left) + abs(r.v_right)) > 0.01 and not r.stalled else 0,
        }
        return values

    def _emit_tick(self, now: float) -> None:
        r = self._robot
        if self._pending_text:
            text = bytes(self._pending_text)
            self._pending_text.clear()
            self._transmit(text, now, raw=False)
        if r.asleep or r.mode == OIMode.OFF or not r.stream_active or not r.stream_ids:
            return
        frame = bytearray(encode_stream_frame(r.stream_ids, self._values()))
        self._after_report(r.stream_ids)
        if self._corrupt_frames > 0:
            self._corrupt_frames -= 1
            k = int(self._rng.integers(1, len(frame)))
            frame[k] ^= int(self._rng.integers(1, 256))
        if self._drop_frames > 0:
            self._drop_frames -= 1
            del frame[int(self._rng.integers(0, len(frame)))]
        self.frames_sent += 1
        self._transmit(bytes(frame), now, raw=False)

    def _transmit(self, data: bytes, now: float, *, raw: bool) -> None:
        """Write to the pty; faults apply unless ``raw``; a full buffer drops bytes."""
        if self._master is None or now < self._stall_until:
            self.bytes_lost += len(data)
            return
        if not raw and (self._drop_rate > 0 or self._corrupt_rate > 0):
            buf = bytearray()
            for byte in data:
                if self._rng.random() < self._drop_rate:
                    continue
                if self._rng.random() < self._corrupt_rate:
                    byte ^= 1 << int(self._rng.integers(0, 8))
                buf.append(byte)
            data = bytes(buf)
        try:
            written = os.write(self._master, data)
        except (BlockingIOError, OSError):
            written = 0
        self.bytes_lost += len(data) - written

    def snapshot(self) -> dict[str, Any]:
        """The robot's state for display: pose, wheels, mode, counts."""
        with self._lock:
            r = self._robot
            return {
                "t": self.time,
                "pose": (r.x, r.y, r.theta),
                "wheels": (r.v_left, r.v_right),
                "mode": (OIMode.OFF if r.asleep else r.mode).name,
                "counts": (_s16(r.left_counts), _s16(r.right_counts)),
                "bumps": self.bumps,
                "frames_sent": self.frames_sent,
            }


def _s16(value: int) -> int:
    """An unbounded count as the robot's signed 16-bit counter."""
    return ((value + 32768) & 0xFFFF) - 32768


def _clamp16(value: int) -> int:
    return max(-32768, min(32767, int(value)))


__all__ = [
    "DEFAULT_BANNER",
    "LIGHT_BUMPER_BEARINGS",
    "Create2Emulator",
    "EmulatorConfig",
    "EmulatorError",
    "WorldFn",
]
