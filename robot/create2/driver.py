"""The Create 2 driver: pyserial, a sensor stream, odometry and the safety layer.

One background thread owns the port's read side. It parses the sensor stream
(:class:`~robot.create2.protocol.StreamFramer`: resynchronises after bad checksums,
dropped bytes and text), integrates odometry, and enforces the safety rules:

* **command watchdog**: no drive command for ``watchdog_timeout`` -> zero velocity;
* **stale stream**: no good frame for ``stale_timeout`` -> zero velocity, drive
  commands refused; after ``restart_after`` Start and Stream are sent again, and the
  requested mode is restored once frames flow;
* **hazards**: a bump, cliff or wheel drop appearing -> zero velocity and a latched
  safety stop (:meth:`Create2Driver.clear_safety_stop`); while a bump or cliff persists
  only motion without a forward component is accepted, and none with a wheel dropped;
* **port loss** (USB pulled): commands raise :class:`~robot.errors.NotConnectedError`
  and the port is reopened every ``reconnect_interval``; on reconnect the robot is
  stopped (zero velocity, Start) before the stream and the requested mode come back.
  The robot itself keeps its last command while the cable is out: no host can help
  that, which is why the watchdog alone is not enough and a short ``stale_timeout``
  matters on a robot that carries a person;
* **exit**: zero velocity, then Start, so the robot is left in Passive and charges.

Units: SI at this API (m/s, m, rad, s); mm/s and counts only on the wire.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import serial

from robot.create2.odometry import (
    CommandedDirection,
    Odometry,
    OdometryEstimate,
    OdometryParams,
    to_s16,
)
from robot.create2.protocol import (
    DEFAULT_BAUD,
    MAX_RADIUS_MM,
    MAX_WHEEL_SPEED_MM_S,
    RADIUS_STRAIGHT,
    RADIUS_TURN_CCW,
    RADIUS_TURN_CW,
    OIMode,
    StreamFrame,
    StreamFramer,
    encode_drive,
    encode_drive_direct,
    encode_mode,
    encode_pause_resume_stream,
    encode_start,
    encode_stream,
    max_stream_bytes,
    stream_frame_size,
)
from robot.create2.sensors import STREAM_PACKETS, SensorState, sensor_state
from robot.errors import (
    DriverError,
    ModeChangeError,
    NotConnectedError,
    ParameterError,
    ProtocolError,
    SafetyStopError,
)
from robot.limits import saturate_wheels

# After the driver's own Start (a reconnect, a stale stream), frames that still show the
# requested mode may predate the robot acting on Start; for this long after it the driver
# waits for the Passive frame and restores the mode then.
MODE_RESTORE_WINDOW = 2.0  # s


@dataclass(frozen=True, slots=True)
class DriverConfig:
    """Settings of :class:`Create2Driver` (times in seconds, speeds in m/s).

    Attributes:
        baudrate: 115200 for a Create 2 (19200 after a BRC baud change).
        watchdog_timeout: zero velocity when no drive command came for this long
            (``math.inf`` disables it; create_robot uses 0.2 s, turtlebot 0.6 s).
        stale_timeout: the stream is stale after this long without a good frame (the
            robot sends one every 15 ms).
        restart_after: while stale, re-send Start and Stream this often.
        reconnect_interval: while the port is gone, try to reopen it this often.
        connect_timeout: :meth:`Create2Driver.open` fails without a frame by then.
        mode_timeout: a mode change fails unless the robot reports it by then.
        mode_guard: pause after a mode command (the legacy SCI's 20 ms rule).
        mode_offset: subtracted from the reported OI mode (1 for the Roomba 6xx that
            report mode + 1, create_robot#64).
        max_wheel_speed: wheel speed limit, <= 0.5 m/s; both wheels scaled together.
        stop_on_bump, stop_on_cliff, stop_on_wheel_drop: the hazards that stop the robot.
        read_timeout: the reader thread's serial timeout (its timing granularity).
        odometry: wheel geometry.
        stream_packets: the streamed packet IDs (must include :data:`STREAM_PACKETS`).
    """

    baudrate: int = DEFAULT_BAUD
    watchdog_timeout: float = 0.5
    stale_timeout: float = 0.1
    restart_after: float = 0.5
    reconnect_interval: float = 0.5
    connect_timeout: float = 2.0
    mode_timeout: float = 0.5
    mode_guard: float = 0.02
    mode_offset: int = 0
    max_wheel_speed: float = 0.5
    stop_on_bump: bool = True
    stop_on_cliff: bool = True
    stop_on_wheel_drop: bool = True
    read_timeout: float = 0.005
    odometry: OdometryParams = field(default_factory=OdometryParams)
    stream_packets: tuple[int, ...] = STREAM_PACKETS

    def __post_init__(self) -> None:
        for name in (
            "stale_timeout",
            "restart_after",
            "reconnect_interval",
            "connect_timeout",
            "mode_timeout",
            "read_timeout",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                message = (
                    f"DriverConfig.{name} must be a finite number of seconds > 0, got {value!r}"
                )
                raise ParameterError(message)
        if not self.watchdog_timeout > 0:
            message = f"DriverConfig.watchdog_timeout must be > 0 seconds (inf disables), got {self.watchdog_timeout!r}"
            raise ParameterError(message)
        if not 0 <= self.mode_guard < 1:
            message = f"DriverConfig.mode_guard must be in [0, 1) seconds, got {self.mode_guard!r}"
            raise ParameterError(message)
        if self.mode_offset not in (0, 1):
            message = f"DriverConfig.mode_offset must be 0 or 1, got {self.mode_offset!r}"
            raise ParameterError(message)
        if not 0 < self.max_wheel_speed <= MAX_WHEEL_SPEED_MM_S / 1000:
            message = f"DriverConfig.max_wheel_speed must be in (0, 0.5] m/s, got {self.max_wheel_speed!r}"
            raise ParameterError(message)
        missing = [p for p in STREAM_PACKETS if p not in self.stream_packets]
        if missing:
            message = f"DriverConfig.stream_packets must include {list(STREAM_PACKETS)}; missing {missing}"
            raise ParameterError(message)
        size = stream_frame_size(self.stream_packets)
        budget = max_stream_bytes(self.baudrate)
        if size > budget:
            message = (
                f"DriverConfig.stream_packets: a {size}-byte frame does not fit the "
                f"{budget} bytes one 15 ms slot carries at {self.baudrate} baud"
            )
            raise ParameterError(message)


@dataclass(slots=True)
class DriverStats:
    """Counters of a driver's life (read them; the driver updates them).

    ``rundown_corrections`` counts encoder samples taken as backward travel while a
    wheel ran down after a stop from reverse (see
    :class:`~robot.create2.odometry.CommandedDirection`).
    """

    frames: int = 0
    bad_checksum: int = 0
    bad_layout: int = 0
    skipped_bytes: int = 0
    undecodable: int = 0
    rundown_corrections: int = 0
    watchdog_stops: int = 0
    safety_stops: int = 0
    stale_events: int = 0
    restarts: int = 0
    port_losses: int = 0
    reconnects: int = 0


class Create2Driver:
    """An iRobot Create 2 over a serial port.

    Args:
        port: the serial device (``/dev/ttyUSB0``, a ``/dev/serial/by-id/...`` link, or
            the emulator's pty).
        config: timing, limits and safety settings.

    Use as a context manager (``with Create2Driver(port) as robot: ...``), or call
    :meth:`open` and :meth:`close`. After opening, the robot is in Passive mode and
    streaming; call :meth:`set_mode` with ``OIMode.SAFE`` (or ``FULL``) to drive.
    """

    def __init__(self, port: str, config: DriverConfig | None = None) -> None:
        self.port = str(port)
        self.config = config if config is not None else DriverConfig()
        self.stats = DriverStats()
        self.messages: deque[str] = deque(maxlen=200)
        self._serial: serial.Serial | None = None
        self._write_lock = threading.Lock()
        self._state_lock = threading.Condition()
        self._framer = StreamFramer(self.config.stream_packets)
        self._odometry = Odometry(self.config.odometry)
        self._direction = CommandedDirection()
        self._latest: SensorState | None = None
        self._frame_count = 0
        self._text = bytearray()
        self._thread: threading.Thread | None = None
        self._running = False
        self._connected = False
        self._lost = False
        self._handshake_at = 0.0
        self._handshake_tries = 0
        self._last_frame_at = 0.0
        self._last_restart_at = 0.0
        self._stale = False
        self._last_open_try = 0.0
        self._reconnecting = False
        self._desired_mode = OIMode.PASSIVE
        self._restore_since: float | None = None  # our Start was sent then; mode to restore
        self._restore_sent_at: float | None = None
        self._command = (0, 0)  # last sent (left, right) mm/s
        self._command_at = 0.0
        self._safety: str | None = None
        self._hazards: tuple[str, ...] = ()

    # ------------------------------------------------------------------ life cycle

    def __enter__(self) -> Create2Driver:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> Create2Driver:
        """Open the port, start the OI (Passive) and the stream; wait for the first frame.

        Raises:
            DriverError: the port cannot be opened, or no valid frame arrived within
                ``connect_timeout`` (power, cable or baud rate).
        """
        if self._running:
            return self
        try:
            self._serial = self._open_serial()
        except (serial.SerialException, OSError) as exc:
            message = f"cannot open serial port {self.port!r}: {exc}"
            raise DriverError(message) from exc
        self._send_handshake(time.monotonic())
        self._running = True
        self._thread = threading.Thread(target=self._run, name="create2-driver", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.config.connect_timeout
        with self._state_lock:
            while not self._connected and time.monotonic() < deadline:
                self._state_lock.wait(timeout=0.05)
            connected = self._connected
        if not connected:
            self._shutdown_thread()
            self._close_serial()
            message = (
                f"no valid sensor stream from {self.port!r} within "
                f"{self.config.connect_timeout:g} s: is the robot on, the cable seated, and the "
                f"baud rate {self.config.baudrate} right (115200 for a Create 2, 19200 after a "
                f"BRC baud change)?"
            )
            raise DriverError(message)
        return self

    def close(self, leave: OIMode = OIMode.PASSIVE) -> None:
        """Stop the wheels, leave the robot in ``leave`` (Passive: it charges) and close.

        ``leave`` may be ``OIMode.PASSIVE`` (Start) or ``OIMode.OFF`` (Stop, 173).
        """
        if leave not in (OIMode.PASSIVE, OIMode.OFF):
            message = f"close: leave must be PASSIVE or OFF, got {leave!r}"
            raise ParameterError(message)
        self._shutdown_thread()
        if self._serial is not None:
            with contextlib.suppress(serial.SerialException, OSError, NotConnectedError):
                self._raw_write(
                    encode_drive_direct(right_mm_s=0, left_mm_s=0)
                    + encode_pause_resume_stream(False)
                    + encode_mode(leave)
                )
                self._serial.flush()
        self._close_serial()
        with self._state_lock:
            self._connected = False
            self._command = (0, 0)

    def _shutdown_thread(self) -> None:
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None

    def _open_serial(self) -> serial.Serial:
        port = serial.Serial(
            self.port,
            baudrate=self.config.baudrate,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=self.config.read_timeout,
            write_timeout=0.5,
            xonxoff=False,
            rtscts=False,
            exclusive=True,
        )
        port.reset_input_buffer()
        return port

    def _close_serial(self) -> None:
        # under the write lock: a write from another thread never meets a half-closed port
        with self._write_lock:
            if self._serial is not None:
                with contextlib.suppress(serial.SerialException, OSError):
                    self._serial.close()
            self._serial = None

    # ------------------------------------------------------------------ state

    @property
    def connected(self) -> bool:
        """Whether the port is open and the stream has delivered a frame since (re)opening."""
        with self._state_lock:
            return self._connected

    @property
    def stale(self) -> bool:
        """Whether the stream is stale (no good frame for ``stale_timeout``)."""
        with self._state_lock:
            return self._stale

    @property
    def sensors(self) -> SensorState | None:
        """The latest decoded frame (None before the first)."""
        with self._state_lock:
            return self._latest

    @property
    def odometry(self) -> OdometryEstimate:
        """Pose (x, y, theta) and velocity from the encoders, odometry frame."""
        with self._state_lock:
            return self._odometry.estimate

    @property
    def mode(self) -> OIMode | None:
        """The OI mode the robot last reported; PASSIVE while the driver's own Start (a
        reconnect, a stale stream) has put it there or is about to and the requested mode
        is not back yet (frames from before the robot acted on Start still show the old
        mode)."""
        with self._state_lock:
            if self._latest is None:
                return None
            return OIMode.PASSIVE if self._restoring() else self._latest.oi_mode

    def _restoring(self) -> bool:
        """Whether a mode restore after the driver's own Start is under way (state lock held)."""
        return self._restore_since is not None and self._desired_mode != OIMode.PASSIVE

    @property
    def safety_stop(self) -> str | None:
        """Why the latched safety stop tripped (e.g. ``"bump_left"``), or None."""
        with self._state_lock:
            return self._safety

    @property
    def command(self) -> tuple[float, float]:
        """The wheel speeds (left, right) last sent, m/s."""
        with self._state_lock:
            return (self._command[0] / 1000.0, self._command[1] / 1000.0)

    def reset_odometry(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Restart odometry at ``pose`` from the next frame."""
        with self._state_lock:
            self._odometry.reset(pose)

    def wait_for_frame(self, timeout: float = 1.0, after: int | None = None) -> SensorState:
        """Block until a frame newer than frame number ``after`` (default: now) arrives.

        Raises:
            DriverError: none arrived within ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        with self._state_lock:
            target = self._frame_count if after is None else after
            while self._frame_count <= target or self._latest is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    message = f"no sensor frame from {self.port!r} within {timeout:g} s"
                    raise DriverError(message)
                self._state_lock.wait(timeout=left)
            return self._latest

    @property
    def frame_count(self) -> int:
        """Good frames received so far."""
        with self._state_lock:
            return self._frame_count

    # ------------------------------------------------------------------ modes

    def set_mode(self, mode: OIMode) -> OIMode:
        """Enter Passive, Safe or Full and wait until the robot reports it.

        Raises:
            ModeChangeError: the robot reported another mode for ``mode_timeout``.
        """
        mode = OIMode(mode)
        if mode == OIMode.OFF:
            message = "set_mode: use close(leave=OIMode.OFF) to stop the OI"
            raise ParameterError(message)
        with self._state_lock:
            self._desired_mode = mode
            self._restore_since = None  # the caller's own mode change supersedes a restore
            self._restore_sent_at = None
            after = self._frame_count
        if mode != OIMode.SAFE and mode != OIMode.FULL:
            self._send_zero()
        self._write(encode_mode(mode))
        time.sleep(self.config.mode_guard)
        deadline = time.monotonic() + self.config.mode_timeout
        reported: OIMode | None = None
        while time.monotonic() < deadline:
            try:
                state = self.wait_for_frame(
                    timeout=max(1e-3, deadline - time.monotonic()), after=after
                )
            except DriverError:
                break
            after = self.frame_count
            reported = state.oi_mode
            if reported == mode:
                return reported
        message = (
            f"robot on {self.port!r} did not enter {mode.name} within "
            f"{self.config.mode_timeout:g} s (it reports {reported.name if reported is not None else 'nothing'}"
            f"; a wheel drop, cliff or the charger keeps it out of SAFE)"
        )
        raise ModeChangeError(message)

    # ------------------------------------------------------------------ driving

    def drive_direct(self, v_left: float, v_right: float) -> tuple[float, float]:
        """Set the wheel speeds (m/s, positive forward) with Drive Direct (145).

        Both wheels are scaled by one factor to stay within ``max_wheel_speed`` (the
        curvature is kept), then rounded to mm/s. Feeds the watchdog.

        Returns:
            (v_left, v_right) as sent, m/s.

        Raises:
            SafetyStopError: a safety stop is latched, the stream is stale, or a bump,
                cliff or wheel drop forbids this motion.
            NotConnectedError: the port is gone.
            DriverError: the robot is not in Safe or Full mode.
        """
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            message = f"drive_direct: wheel speeds must be finite, got {v_left!r}, {v_right!r}"
            raise ParameterError(message)
        left, right = saturate_wheels(v_left, v_right, self.config.max_wheel_speed)
        left_mm, right_mm = round(left * 1000), round(right * 1000)
        self._check_motion(left_mm, right_mm)
        self._write(encode_drive_direct(right_mm_s=right_mm, left_mm_s=left_mm))
        with self._state_lock:
            self._command = (left_mm, right_mm)
            self._command_at = time.monotonic()
        return (left_mm / 1000.0, right_mm / 1000.0)

    def drive(self, velocity: float, radius: float = math.inf) -> None:
        """Drive (137): ``velocity`` m/s along a turn of ``radius`` m (positive: left).

        ``radius`` = +-inf drives straight; |radius| is clamped to 2 m (the OI's range).
        Feeds the watchdog. Raises as :meth:`drive_direct` does.
        """
        if not math.isfinite(velocity) or math.isnan(radius):
            message = (
                f"drive: velocity must be finite and radius a number, got {velocity!r}, {radius!r}"
            )
            raise ParameterError(message)
        limit = self.config.max_wheel_speed
        velocity_mm = round(max(-limit, min(limit, velocity)) * 1000)
        if math.isinf(radius):
            radius_mm = RADIUS_STRAIGHT
            left = right = velocity_mm
        else:
            radius_mm = round(max(-MAX_RADIUS_MM, min(MAX_RADIUS_MM, radius * 1000)))
            if radius_mm == 0:
                message = "drive: radius 0 is ambiguous; use turn_in_place() to spin"
                raise ParameterError(message)
            half = 500.0 * self.config.odometry.wheel_base
            left = round(velocity_mm * (radius_mm - half) / radius_mm)
            right = round(velocity_mm * (radius_mm + half) / radius_mm)
        self._check_motion(left, right)
        self._write(encode_drive(velocity_mm, radius_mm))
        with self._state_lock:
            self._command = (left, right)
            self._command_at = time.monotonic()

    def turn_in_place(self, speed: float) -> None:
        """Spin on the spot with wheel speed ``speed`` m/s (positive: counter-clockwise)."""
        limit = self.config.max_wheel_speed
        speed_mm = round(min(limit, abs(speed)) * 1000)
        radius = RADIUS_TURN_CCW if speed >= 0 else RADIUS_TURN_CW
        left, right = (-speed_mm, speed_mm) if speed >= 0 else (speed_mm, -speed_mm)
        self._check_motion(left, right)
        self._write(encode_drive(speed_mm, radius))
        with self._state_lock:
            self._command = (left, right)
            self._command_at = time.monotonic()

    def stop(self) -> None:
        """Zero wheel speeds (always allowed). Raises NotConnectedError without a port."""
        self._write(encode_drive_direct(right_mm_s=0, left_mm_s=0))
        with self._state_lock:
            self._command = (0, 0)
            self._command_at = time.monotonic()

    def clear_safety_stop(self) -> None:
        """Accept motion again after a latched safety stop.

        The continuing guards still apply: while a bump or cliff is present only motion
        without a forward component is accepted, and none while a wheel is dropped.
        """
        with self._state_lock:
            self._safety = None

    def _check_motion(self, left_mm: int, right_mm: int) -> None:
        with self._state_lock:
            if not self._connected:
                message = f"port {self.port!r} is not connected (unplugged?); reconnecting"
                raise NotConnectedError(message)
            if left_mm == 0 and right_mm == 0:
                return
            if self._safety is not None:
                message = f"safety stop latched ({self._safety}); call clear_safety_stop() first"
                raise SafetyStopError(message)
            if self._stale:
                message = (
                    f"sensor stream from {self.port!r} is stale; motion refused until it recovers"
                )
                raise SafetyStopError(message)
            state = self._latest
            restoring = self._restoring()
        if state is None:
            return
        if restoring:
            message = (
                f"the robot is being put back in {self._desired_mode.name} mode after the "
                "driver restarted its OI (reconnect or stale stream); motion refused until then"
            )
            raise DriverError(message)
        if state.oi_mode not in (OIMode.SAFE, OIMode.FULL):
            message = (
                f"the robot is in {state.oi_mode.name} mode: drive commands need SAFE or FULL "
                f"(set_mode); a cliff, wheel drop or the charger returns SAFE to PASSIVE"
            )
            raise DriverError(message)
        cfg = self.config
        if cfg.stop_on_wheel_drop and state.wheel_drop:
            message = "a wheel is dropped: no motion until it is back on the floor"
            raise SafetyStopError(message)
        forward = left_mm + right_mm > 0
        if forward and ((cfg.stop_on_bump and state.bump) or (cfg.stop_on_cliff and state.cliff)):
            what = ", ".join(state.hazards())
            message = f"{what}: only reversing or turning in place is allowed"
            raise SafetyStopError(message)

    # ------------------------------------------------------------------ I/O

    def _raw_write(self, data: bytes) -> None:
        with self._write_lock:
            port = self._serial
            if port is None or not port.is_open:
                message = f"port {self.port!r} is not open"
                raise NotConnectedError(message)
            try:
                port.write(data)
            except (TypeError, AttributeError) as exc:
                # pyserial's descriptor vanished (closed by the OS on unplug)
                message = f"port {self.port!r} closed during a write: {exc}"
                raise serial.SerialException(message) from exc

    def _write(self, data: bytes) -> None:
        """Write from any thread; a failing port marks the connection lost."""
        try:
            self._raw_write(data)
        except (serial.SerialException, OSError) as exc:
            with self._state_lock:
                self._lost = True
                self._connected = False
            message = f"port {self.port!r} failed on write ({exc}); reconnecting"
            raise NotConnectedError(message) from exc

    def _send_zero(self) -> None:
        with contextlib.suppress(NotConnectedError):
            self._write(encode_drive_direct(right_mm_s=0, left_mm_s=0))
        with self._state_lock:
            self._command = (0, 0)

    def _send_handshake(self, now: float) -> None:
        """Stop a robot that kept its last command, Start (Passive), then Stream."""
        self._raw_write(encode_drive_direct(right_mm_s=0, left_mm_s=0) + encode_start())
        with self._state_lock:
            if self._desired_mode != OIMode.PASSIVE:
                self._restore_since = now  # Start puts the robot in Passive: restore after
                self._restore_sent_at = None
        time.sleep(self.config.mode_guard)
        self._raw_write(encode_stream(self.config.stream_packets))
        self._handshake_at = now
        self._handshake_tries += 1

    # ------------------------------------------------------------------ the reader thread

    def _run(self) -> None:
        while self._running:
            now = time.monotonic()
            if self._lost or self._serial is None:
                self._port_gone(now)
                continue
            try:
                port = self._serial
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError):
                # TypeError/AttributeError: pyserial's fd vanished under a concurrent close
                with self._state_lock:
                    self._lost = True
                continue
            now = time.monotonic()
            if data:
                for frame in self._framer.feed(data):
                    self._on_frame(frame, now)
                self._collect_text()
            self._timers(now)

    def _port_gone(self, now: float) -> None:
        if self._serial is not None:
            self._close_serial()
            self._framer.reset()
            with self._state_lock:
                self._connected = False
                self._command = (0, 0)
                self.stats.port_losses += 1
                self._reconnecting = True
                self._state_lock.notify_all()
        if now - self._last_open_try < self.config.reconnect_interval:
            time.sleep(min(self.config.read_timeout * 4, self.config.reconnect_interval))
            return
        self._last_open_try = now
        try:
            self._serial = self._open_serial()
            self._lost = False
            self._handshake_tries = 0
            self._send_handshake(now)
        except (serial.SerialException, OSError, NotConnectedError):
            self._close_serial()
            self._lost = True

    def _on_frame(self, frame: StreamFrame, now: float) -> None:
        try:
            state = sensor_state(frame.values, now, self.config.mode_offset)
        except ProtocolError as exc:
            self.stats.undecodable += 1
            self.messages.append(f"undecodable frame: {exc}")
            return
        restore: OIMode | None = None
        with self._state_lock:
            first = not self._connected
            self._latest = state
            self._frame_count += 1
            self._last_frame_at = now
            left, right = self._direction.update(
                state.left_counts, state.right_counts, self._command[0], self._command[1]
            )
            self._odometry.update(to_s16(left), to_s16(right), now)
            self.stats.rundown_corrections = self._direction.corrected
            if first:
                self._connected = True
                self._handshake_tries = 0
                if self._reconnecting:
                    self.stats.reconnects += 1
                    self._reconnecting = False
            restore = self._mode_to_restore(state.oi_mode, now, first or self._stale)
            self._stale = False
            hazards = self._active_hazards(state)
            new = [h for h in hazards if h not in self._hazards]
            self._hazards = hazards
            stop = bool(new) and self._safety is None
            if stop:
                self._safety = new[0]
                self.stats.safety_stops += 1
            stats = self._framer.stats
            self.stats.frames = stats.frames
            self.stats.bad_checksum = stats.bad_checksum
            self.stats.bad_layout = stats.bad_layout
            self.stats.skipped_bytes = stats.skipped_bytes
            self._state_lock.notify_all()
        if stop:
            self._send_zero()
        if restore is not None:
            with contextlib.suppress(NotConnectedError):
                self._write(encode_mode(restore))
            self._send_zero()

    def _mode_to_restore(self, reported: OIMode, now: float, recovered: bool) -> OIMode | None:
        """The mode to send again after a frame reporting ``reported`` (under the state
        lock), or None.

        The requested mode is restored when the stream has just come back (``recovered``)
        with the robot in another mode, and, after the driver's own Start, on the first
        frame that shows the robot out of that mode (frames from before the robot acted
        on Start still show it; a restore is re-sent at most every ``restart_after``).
        The wait ends once the mode is back, or ``MODE_RESTORE_WINDOW`` after the Start.
        """
        wanted = self._desired_mode
        pending = self._restore_since
        if wanted == OIMode.PASSIVE:
            self._restore_since = None
            return None
        if reported == wanted:
            if pending is not None and (
                self._restore_sent_at is not None or now - pending > MODE_RESTORE_WINDOW
            ):
                self._restore_since = None
                self._restore_sent_at = None
            return None
        if recovered:
            self._restore_sent_at = now
            return wanted
        if pending is None:
            return None  # the robot left the mode by itself (a cliff in Safe): not ours to undo
        sent = self._restore_sent_at
        if sent is not None and now - sent < self.config.restart_after:
            return None
        self._restore_sent_at = now
        return wanted

    def _active_hazards(self, state: SensorState) -> tuple[str, ...]:
        cfg = self.config
        names = []
        for name in state.hazards():
            if name.startswith("bump") and cfg.stop_on_bump:
                names.append(name)
            elif name.startswith("cliff") and cfg.stop_on_cliff:
                names.append(name)
            elif name.startswith("wheel_drop") and cfg.stop_on_wheel_drop:
                names.append(name)
        return tuple(names)

    def _timers(self, now: float) -> None:
        cfg = self.config
        zero = False
        restart = False
        with self._state_lock:
            moving = self._command != (0, 0)
            if moving and now - self._command_at > cfg.watchdog_timeout:
                self.stats.watchdog_stops += 1
                zero = True
            if (
                self._connected
                and not self._stale
                and now - self._last_frame_at > cfg.stale_timeout
            ):
                self._stale = True
                self.stats.stale_events += 1
                self._last_restart_at = now
                zero = True
                self._state_lock.notify_all()
            if self._stale and now - self._last_restart_at > cfg.restart_after:
                self._last_restart_at = now
                self.stats.restarts += 1
                restart = True
            if not self._connected and now - self._handshake_at > cfg.restart_after:
                restart = True
        if zero:
            self._send_zero()
        if restart:
            with contextlib.suppress(NotConnectedError, serial.SerialException, OSError):
                self._send_handshake(now)

    def _collect_text(self) -> None:
        self._text += self._framer.take_text()
        while True:
            cut = self._text.find(b"\n")
            if cut < 0:
                if len(self._text) > 1024:
                    self._text.clear()
                return
            line = bytes(self._text[:cut]).rstrip(b"\r")
            del self._text[: cut + 1]
            printable = line.decode("ascii", errors="replace").strip()
            if printable:
                self.messages.append(printable)


__all__ = ["Create2Driver", "DriverConfig", "DriverStats"]
