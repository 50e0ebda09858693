"""The Create 2 driver in a small process of its own, which stops the robot when its
client goes.

A signal handler cannot run when a process is killed outright (SIGKILL, an out-of-memory
kill) or frozen (SIGSTOP), and a Create 2 keeps executing its last drive command until it
is told otherwise. So the process that owns the serial port is not the one that runs
perception and the model: :class:`SupervisedDriver` starts ``python -m
robot.create2.supervisor`` and talks to it over two pipes; the supervisor runs the real
:class:`~robot.create2.driver.Create2Driver` and

* stops the wheels and leaves the robot in Passive, then exits, as soon as its client's
  pipe closes (the client process died: the kernel closes its end at once, whatever killed
  it);
* does the same when, while the robot is commanded to move, no message came for
  ``heartbeat_timeout`` seconds (the client is frozen, SIGSTOP, or stuck without
  releasing the interpreter); the client's own thread sends a heartbeat every
  ``heartbeat_period``, and its drive commands feed the driver's command watchdog as
  before (a loop that is alive but stuck has its wheels zeroed that way, sooner). A
  robot standing still needs no heartbeat: a client busy starting up (compiling its
  perception kernels) is not a hazard;
* ignores Ctrl-C (SIGINT goes to the whole terminal's process group: the client then
  closes the robot in order) and answers SIGTERM or SIGHUP by stopping the robot, leaving
  it in Passive and exiting. It runs in a session of its own, so closing the terminal
  reaches it only through its client.

It holds nothing that grows: the driver's state, its bounded message log, one request
at a time. :class:`SupervisedDriver` has the driver's interface (``drive_direct``,
``stop``, ``set_mode``, ``wait_for_frame``, ``odometry``, ``connected``, ``stale``,
``mode``, ``safety_stop``, ``close`` ...), so the application uses either.

The wire between the two: each message is a 4-byte big-endian length and a pickle (both
ends are this module, started by the client; nothing else writes to these pipes).
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO, Any

from robot.create2.driver import Create2Driver, DriverConfig, DriverStats
from robot.create2.odometry import OdometryEstimate
from robot.create2.protocol import OIMode
from robot.create2.sensors import SensorState
from robot.errors import DriverError, NotConnectedError, ParameterError

#: Exit status of a supervisor that stopped the robot because its client went silent.
EXIT_HEARTBEAT_LOST = 3

#: Driver methods a client may call (anything else is refused).
_CALLS = frozenset(
    {
        "drive_direct",
        "drive",
        "turn_in_place",
        "stop",
        "set_mode",
        "reset_odometry",
        "clear_safety_stop",
    }
)


@dataclass(frozen=True, slots=True)
class SupervisorConfig:
    """Timing of the supervisor and its client, seconds.

    Attributes:
        heartbeat_period: how often the client's thread says it is alive.
        heartbeat_timeout: while the robot is commanded to move, the supervisor stops
            it, leaves it in Passive and exits after this long without any message (many
            periods: a loaded machine, or a long compiled call that holds the
            interpreter, delays the heartbeat thread; the driver's own command watchdog,
            0.5 s by default, zeroes the wheels sooner when drive commands stop).
        start_timeout: the supervisor must have opened the port by then.
    """

    heartbeat_period: float = 0.05
    heartbeat_timeout: float = 1.0
    start_timeout: float = 20.0

    def __post_init__(self) -> None:
        for name in ("heartbeat_period", "heartbeat_timeout", "start_timeout"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= 60):
                message = f"SupervisorConfig.{name} must be a finite number in (0, 60] seconds, got {value!r}"
                raise ParameterError(message)
        if self.heartbeat_timeout < 3 * self.heartbeat_period:
            message = (
                f"SupervisorConfig.heartbeat_timeout must be at least 3 heartbeat periods "
                f"({3 * self.heartbeat_period:g} s), got {self.heartbeat_timeout!r}"
            )
            raise ParameterError(message)


@dataclass(frozen=True, slots=True)
class DriverSnapshot:
    """The driver's state as the supervisor last sent it."""

    connected: bool
    stale: bool
    mode: OIMode | None
    safety_stop: str | None
    command: tuple[float, float]
    odometry: OdometryEstimate
    sensors: SensorState | None
    frame_count: int
    stats: DriverStats
    messages: tuple[str, ...]


# -- framing -----------------------------------------------------------------------------


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """In the main thread, hold signals back while a message is written: a Python signal
    handler that raises (Ctrl-C, ``wallguard.runtime.signals``) would otherwise cut a
    message in half and garble every later one. They are delivered right after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = signal.valid_signals() - {signal.SIGKILL, signal.SIGSTOP}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _send(stream: IO[bytes], message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack(">I", len(data)) + data)
    stream.flush()


class _Reader:
    """Length-prefixed pickles from a file descriptor, without blocking past ``timeout``."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buffer = bytearray()
        self.eof = False

    def read(self, timeout: float) -> list[Any]:
        """Messages completed within ``timeout`` seconds (``eof`` set when the peer closed)."""
        if not self.eof:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
            if ready:
                try:
                    chunk = os.read(self.fd, 65536)
                except OSError:
                    chunk = b""
                if chunk:
                    self.buffer += chunk
                else:
                    self.eof = True
        out = []
        while len(self.buffer) >= 4:
            (size,) = struct.unpack(">I", self.buffer[:4])
            if len(self.buffer) < 4 + size:
                break
            out.append(pickle.loads(bytes(self.buffer[4 : 4 + size])))
            del self.buffer[: 4 + size]
        return out


# -- the supervisor process --------------------------------------------------------------


class ClientGone(Exception):
    """The client's end of the pipe is closed, or it has stopped reading."""


class _Writer:
    """Non-blocking writes to the client: a client that is gone (EPIPE) or no longer
    reads (its pipe full for ``patience`` seconds, say a forked child holds the read end)
    raises :class:`ClientGone` instead of blocking the supervisor."""

    def __init__(self, fd: int, patience: float = 0.25) -> None:
        self.fd = fd
        self.patience = patience
        self.lock = threading.Lock()
        os.set_blocking(fd, False)

    def send(self, message: Any) -> None:
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        with self.lock:  # the publisher thread and the request loop both write
            self._write(memoryview(struct.pack(">I", len(data)) + data))

    def _write(self, view: memoryview) -> None:
        deadline = time.monotonic() + self.patience
        while view:
            try:
                view = view[os.write(self.fd, view) :]
            except BlockingIOError:
                if time.monotonic() > deadline:
                    message = "the client has stopped reading"
                    raise ClientGone(message) from None
                select.select([], [self.fd], [], 0.01)
            except OSError as exc:  # EPIPE: the client's end is closed
                raise ClientGone(str(exc)) from exc


def _snapshot(driver: Create2Driver) -> DriverSnapshot:
    return DriverSnapshot(
        connected=driver.connected,
        stale=driver.stale,
        mode=driver.mode,
        safety_stop=driver.safety_stop,
        command=driver.command,
        odometry=driver.odometry,
        sensors=driver.sensors,
        frame_count=driver.frame_count,
        stats=DriverStats(**{k: getattr(driver.stats, k) for k in DriverStats.__slots__}),
        messages=tuple(list(driver.messages)[-20:]),
    )


def _leave(driver: Create2Driver | None, why: str) -> None:
    """Stop the wheels and leave the robot in Passive (the driver's close), whatever happens."""
    if driver is None:
        return
    with contextlib.suppress(Exception):
        driver.stop()
    with contextlib.suppress(Exception):
        driver.close(OIMode.PASSIVE)
    print(
        f"create2 supervisor: {why}: robot stopped and left in PASSIVE", file=sys.stderr, flush=True
    )


class _Supervisor:
    """The supervisor's state: the driver (once opened) and the client's pipes."""

    def __init__(self, stdin_fd: int, stdout_fd: int) -> None:
        self.reader = _Reader(stdin_fd)
        self.send = _Writer(stdout_fd).send
        self.driver: Create2Driver | None = None
        self.config = SupervisorConfig()
        self.terminate: list[str] = []
        self.done = threading.Event()
        self.gone: list[str] = []

    def run(self) -> int:
        try:
            return self._loop()
        except ClientGone as exc:
            _leave(self.driver, f"the client is gone ({exc})")
            return 0
        finally:
            self.done.set()

    def _publish(self) -> None:
        """Send the state as soon as each sensor frame has been taken in (odometry is
        then as fresh at the client as at the driver, one pipe hop later)."""
        driver = self.driver
        assert driver is not None
        seen = driver.frame_count
        while not self.done.is_set():
            try:
                driver.wait_for_frame(timeout=0.1, after=seen)
            except DriverError:
                pass  # no frame (port lost, stream stale): send the state anyway
            seen = driver.frame_count
            try:
                self.send(("state", _snapshot(driver)))
            except ClientGone as exc:
                self.gone.append(str(exc))
                return

    def _loop(self) -> int:
        last_heard = time.monotonic()
        while True:
            now = time.monotonic()
            driver = self.driver
            if self.terminate:
                _leave(driver, f"{self.terminate[0]} received")
                return 0
            if self.reader.eof:
                _leave(driver, "the client's pipe closed (the loop process ended)")
                return 0
            if self.gone:
                raise ClientGone(self.gone[0])
            moving = driver is not None and driver.command != (0.0, 0.0)
            if moving and now - last_heard > self.config.heartbeat_timeout:
                _leave(driver, f"no heartbeat from the client for {now - last_heard:.2f} s")
                return EXIT_HEARTBEAT_LOST
            try:
                messages = self.reader.read(0.02)
            except InterruptedError:
                continue
            if messages:
                last_heard = time.monotonic()
            for message in messages:
                status = self._handle(message)
                if status is not None:
                    return status
                last_heard = time.monotonic()  # a call may block (a mode change: 0.5 s)

    def _handle(self, message: Any) -> int | None:
        """Act on one message; an exit status when the supervisor is done."""
        kind = message[0]
        if kind == "heartbeat":
            return None
        if kind == "open":
            _, port, driver_config, self.config = message
            try:
                self.driver = Create2Driver(port, driver_config)
                self.driver.open()
            except BaseException as exc:  # reported to the client, which raises it
                self.driver = None
                self.send(("opened", exc))
                return 2
            self.send(("state", _snapshot(self.driver)))
            self.send(("opened", None))
            threading.Thread(target=self._publish, name="supervisor-state", daemon=True).start()
            return None
        if kind == "close":
            _, leave = message
            if self.driver is not None:
                with contextlib.suppress(Exception):
                    self.driver.close(leave)
            with contextlib.suppress(ClientGone):
                self.send(("closed", None))
            return 0
        if kind == "call" and self.driver is not None:
            _, ident, name, args = message
            result: Any = None
            error: BaseException | None = None
            if name not in _CALLS:
                error = ParameterError(f"supervisor: {name!r} is not a driver call")
            else:
                try:
                    result = getattr(self.driver, name)(*args)
                except Exception as exc:
                    error = exc
            # the state first, so that a caller sees the effect of its call
            self.send(("state", _snapshot(self.driver)))
            self.send(("reply", ident, result, error))
        return None


def serve(stdin_fd: int, stdout_fd: int) -> int:
    """The supervisor (``python -m robot.create2.supervisor``): requests on ``stdin_fd``,
    state and replies on ``stdout_fd``; returns its exit status."""
    supervisor = _Supervisor(stdin_fd, stdout_fd)

    def on_signal(signum: int, frame: Any) -> None:
        supervisor.terminate.append(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(s, on_signal)
    return supervisor.run()


def main() -> int:
    out = os.dup(1)
    os.dup2(2, 1)  # stray prints must not corrupt the message pipe
    return serve(0, out)


# -- the client --------------------------------------------------------------------------


class SupervisedDriver:
    """:class:`~robot.create2.driver.Create2Driver`'s interface, with the driver in a
    supervisor process (see the module docstring).

    Args:
        port: the serial device.
        config: the driver's settings (used in the supervisor).
        supervisor: heartbeat and state timing.
    """

    def __init__(
        self,
        port: str,
        config: DriverConfig | None = None,
        supervisor: SupervisorConfig | None = None,
    ) -> None:
        self.port = str(port)
        self.config = config if config is not None else DriverConfig()
        self.supervisor = supervisor if supervisor is not None else SupervisorConfig()
        self.process: subprocess.Popen[bytes] | None = None
        self.messages: deque[str] = deque(maxlen=200)
        self._cond = threading.Condition()
        self._snapshot: DriverSnapshot | None = None
        self._replies: dict[int, tuple[Any, BaseException | None]] = {}
        self._next_id = 0
        self._opened: list[BaseException | None] = []
        self._closed = False
        self._dead: str | None = None
        self._write_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._stopping = threading.Event()

    # -- life cycle

    def __enter__(self) -> SupervisedDriver:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def pid(self) -> int | None:
        """The supervisor's process id (None before :meth:`open`)."""
        return self.process.pid if self.process is not None else None

    def open(self) -> SupervisedDriver:
        """Start the supervisor and open the port through it (as ``Create2Driver.open``)."""
        if self.process is not None:
            return self
        self.process = subprocess.Popen(
            [sys.executable, "-m", "robot.create2.supervisor"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,  # terminal signals reach it only through this process
        )
        reader = threading.Thread(target=self._read, name="create2-supervisor-in", daemon=True)
        reader.start()
        self._threads.append(reader)
        self._send(("open", self.port, self.config, self.supervisor))
        deadline = time.monotonic() + self.supervisor.start_timeout
        with self._cond:
            while not self._opened and self._dead is None and time.monotonic() < deadline:
                self._cond.wait(timeout=0.05)
            opened = list(self._opened)
        if not opened or opened[0] is not None:
            self._end_process()
            if opened and opened[0] is not None:
                raise opened[0]
            message = f"the Create 2 supervisor for {self.port!r} did not start within {self.supervisor.start_timeout:g} s ({self._dead or 'no answer'})"
            raise DriverError(message)
        beat = threading.Thread(target=self._beat, name="create2-supervisor-beat", daemon=True)
        beat.start()
        self._threads.append(beat)
        return self

    def close(self, leave: OIMode = OIMode.PASSIVE) -> None:
        """Stop the wheels, leave the robot in ``leave`` and end the supervisor."""
        if self.process is None or self._closed:
            return
        self._closed = True
        with contextlib.suppress(NotConnectedError):
            self._send(("close", leave))
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=3.0)
        self._end_process()

    def _end_process(self) -> None:
        self._stopping.set()
        process = self.process
        if process is None:
            return
        if process.poll() is None:
            # closing its input is the supervisor's own signal to stop the robot and exit
            with contextlib.suppress(OSError):
                assert process.stdin is not None
                process.stdin.close()
            try:
                process.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=3.0)
        for stream in (process.stdin, process.stdout):
            with contextlib.suppress(OSError):
                if stream is not None:
                    stream.close()

    # -- threads

    def _send(self, message: Any) -> None:
        process = self.process
        if process is None or process.stdin is None or self._dead is not None:
            raise NotConnectedError(self._gone())
        try:
            with self._write_lock, _signals_held():
                _send(process.stdin, message)
        except (OSError, ValueError) as exc:
            self._mark_dead(f"its pipe failed: {exc}")
            raise NotConnectedError(self._gone()) from exc

    def _beat(self) -> None:
        while not self._stopping.wait(self.supervisor.heartbeat_period):
            try:
                self._send(("heartbeat",))
            except NotConnectedError:
                return

    def _read(self) -> None:
        process = self.process
        assert process is not None and process.stdout is not None
        reader = _Reader(process.stdout.fileno())
        try:
            while not reader.eof:
                for message in reader.read(0.1):
                    self._on_message(message)
        except Exception as exc:  # a garbled pipe: the supervisor cannot be trusted now
            self._mark_dead(f"its messages could not be read: {exc!r}")
            self._end_process()
            return
        code = process.wait()
        self._mark_dead(f"it exited with status {code}")

    def _on_message(self, message: Any) -> None:
        kind = message[0]
        with self._cond:
            if kind == "state":
                snapshot: DriverSnapshot = message[1]
                old = self._snapshot.messages if self._snapshot is not None else ()
                for line in snapshot.messages:
                    if line not in old:
                        self.messages.append(line)
                self._snapshot = snapshot
            elif kind == "reply":
                _, ident, result, error = message
                self._replies[ident] = (result, error)
            elif kind == "opened":
                self._opened.append(message[1])
            self._cond.notify_all()

    def _mark_dead(self, why: str) -> None:
        with self._cond:
            if self._dead is None:
                self._dead = why
            self._cond.notify_all()

    def _gone(self) -> str:
        return f"the Create 2 supervisor for {self.port!r} is gone ({self._dead or 'not started'})"

    def _call(self, name: str, *args: Any) -> Any:
        with self._cond:
            ident = self._next_id
            self._next_id += 1
        self._send(("call", ident, name, args))
        deadline = time.monotonic() + max(2.0, 2 * self.config.mode_timeout + 1.0)
        with self._cond:
            while ident not in self._replies:
                if self._dead is not None:
                    raise NotConnectedError(self._gone())
                if time.monotonic() > deadline:
                    message = f"the Create 2 supervisor did not answer {name}() in time"
                    raise NotConnectedError(message)
                self._cond.wait(timeout=0.05)
            result, error = self._replies.pop(ident)
        if error is not None:
            raise error
        return result

    # -- the driver's interface

    def _state(self) -> DriverSnapshot:
        with self._cond:
            if self._snapshot is None:
                raise NotConnectedError(self._gone())
            return self._snapshot

    @property
    def connected(self) -> bool:
        with self._cond:
            return self._dead is None and self._snapshot is not None and self._snapshot.connected

    @property
    def stale(self) -> bool:
        with self._cond:
            return self._dead is not None or self._snapshot is None or self._snapshot.stale

    @property
    def mode(self) -> OIMode | None:
        with self._cond:
            return self._snapshot.mode if self._snapshot is not None else None

    @property
    def safety_stop(self) -> str | None:
        with self._cond:
            return self._snapshot.safety_stop if self._snapshot is not None else None

    @property
    def command(self) -> tuple[float, float]:
        return self._state().command

    @property
    def odometry(self) -> OdometryEstimate:
        return self._state().odometry

    @property
    def sensors(self) -> SensorState | None:
        with self._cond:
            return self._snapshot.sensors if self._snapshot is not None else None

    @property
    def stats(self) -> DriverStats:
        return self._state().stats

    @property
    def frame_count(self) -> int:
        with self._cond:
            return self._snapshot.frame_count if self._snapshot is not None else 0

    def wait_for_frame(self, timeout: float = 1.0, after: int | None = None) -> SensorState:
        """Block until a frame newer than frame number ``after`` (default: now) arrives."""
        deadline = time.monotonic() + timeout
        with self._cond:
            target = self.frame_count if after is None else after
            while True:
                s = self._snapshot
                if s is not None and s.frame_count > target and s.sensors is not None:
                    return s.sensors
                if self._dead is not None:
                    raise NotConnectedError(self._gone())
                left = deadline - time.monotonic()
                if left <= 0:
                    message = f"no sensor frame from {self.port!r} within {timeout:g} s"
                    raise DriverError(message)
                self._cond.wait(timeout=left)

    def drive_direct(self, v_left: float, v_right: float) -> tuple[float, float]:
        return tuple(self._call("drive_direct", float(v_left), float(v_right)))  # type: ignore[return-value]

    def drive(self, velocity: float, radius: float = math.inf) -> None:
        self._call("drive", float(velocity), float(radius))

    def turn_in_place(self, speed: float) -> None:
        self._call("turn_in_place", float(speed))

    def stop(self) -> None:
        self._call("stop")

    def set_mode(self, mode: OIMode) -> OIMode:
        return OIMode(self._call("set_mode", OIMode(mode)))

    def reset_odometry(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self._call("reset_odometry", tuple(float(v) for v in pose))

    def clear_safety_stop(self) -> None:
        self._call("clear_safety_stop")


__all__ = [
    "EXIT_HEARTBEAT_LOST",
    "DriverSnapshot",
    "SupervisedDriver",
    "SupervisorConfig",
    "serve",
]


if __name__ == "__main__":
    # run the imported module's main, so that what it pickles names robot.create2.supervisor
    from robot.create2 import supervisor as _module

    sys.exit(_module.main())
