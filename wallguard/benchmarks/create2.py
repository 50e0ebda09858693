"""``wallguard bench create2``: the Create 2 stack's speed and its safety reaction times.

* framer: stream frames parsed per second, clean and with 1 % of the bytes corrupted;
* tracker: time per eqs. 11-13 tracker call (the control loop's robot step);
* reactions, driver against the emulator on a pty: watchdog overshoot (zero command
  reaching the robot after the watchdog deadline), bumper closing -> zero command at
  the robot (the emulator sends its frame in the tick the bumper closes; a real robot
  adds up to one 15 ms stream period), stream stall -> zero command,
  port back -> driver reconnected; stream inter-arrival at the driver;
* accuracy: closed-loop 1 m squares, the emulator's true end pose against the start.

Medians (p50) and p95 over the trials; a benchmark, never a timed test: the machine is
shared and its figures are noisy.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.files import write_json_atomic


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "create2",
        help="Create 2 framer/tracker speed, driver safety reaction times, square accuracy",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--trials", type=int, default=10, help="trials per reaction (default 10)")
    parser.add_argument(
        "--squares", type=int, default=2, help="1 m squares driven (default 2; ~13 s each)"
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def _stats(values: list[float], scale: float = 1.0) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64) * scale
    return {
        "p50": float(np.percentile(a, 50)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "n": len(a),
    }


def _framer_figures() -> dict[str, Any]:
    from robot.create2 import protocol as oi
    from robot.create2.sensors import STREAM_PACKETS

    rng = np.random.default_rng(0)
    frames = []
    for _ in range(2000):
        values = {p: int(rng.integers(0, 2)) for p in STREAM_PACKETS}
        values[43] = int(rng.integers(-32768, 32768))
        values[44] = int(rng.integers(-32768, 32768))
        frames.append(oi.encode_stream_frame(STREAM_PACKETS, values))
    clean = b"".join(frames)
    noisy = bytearray(clean)
    hits = rng.random(len(noisy)) < 0.01
    for index in np.flatnonzero(hits):
        noisy[int(index)] ^= int(rng.integers(1, 256))
    out: dict[str, Any] = {}
    for name, data in (("clean", clean), ("corrupt_1pct", bytes(noisy))):
        rates = []
        got = 0
        for _ in range(5):
            framer = oi.StreamFramer(STREAM_PACKETS)
            start = time.perf_counter()
            for offset in range(0, len(data), 64):  # 64-byte reads, as from a serial port
                framer.feed(data[offset : offset + 64])
            rates.append(len(frames) / (time.perf_counter() - start))
            got = framer.stats.frames
        out[name] = {
            "frames_per_s_p50": float(np.median(rates)),
            "frames_recovered": got,
            "frames_sent": len(frames),
        }
    return out


def _tracker_figures() -> dict[str, Any]:
    from robot import Tracker

    tracker = Tracker()
    rng = np.random.default_rng(1)
    velocities = rng.uniform(-0.5, 0.5, size=(5000, 2))
    times = []
    for vx, vy in velocities:
        start = time.perf_counter()
        tracker.wheel_speeds((0.0, 0.0, 0.3), (float(vx), float(vy)), 0.02)
        times.append(time.perf_counter() - start)
    return {"call_us": _stats(times, 1e6)}


def _zero_after(emulator: Any, t_from: float) -> float | None:
    """Emulator time of the first Drive Direct (0, 0) received at or after ``t_from``."""
    for t, command in list(emulator.received):
        if t >= t_from and command.opcode == 145 and command.data == b"\x00\x00\x00\x00":
            return t
    return None


def _wait(predicate: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.001)
    return False


def _reaction_figures(trials: int, link_dir: Path) -> dict[str, Any]:
    from robot.create2 import Create2Driver, Create2Emulator, DriverConfig, EmulatorConfig, OIMode
    from robot.errors import RobotError

    def wall(x: float, y: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.6 - x - 0.17]), np.array([[0.6, y]])

    watchdog: list[float] = []
    bump: list[float] = []
    stall: list[float] = []
    reconnect: list[float] = []
    arrival: list[float] = []
    config = DriverConfig(
        watchdog_timeout=0.2, stale_timeout=0.1, restart_after=0.3, reconnect_interval=0.05
    )

    def trial(emulator: Any, driver: Any) -> None:
        driver.set_mode(OIMode.SAFE)
        # stream inter-arrival
        stamps = []
        count = driver.frame_count
        for _ in range(40):
            driver.wait_for_frame(after=count)
            count = driver.frame_count
            stamps.append(time.monotonic())
        arrival.extend(np.diff(stamps).tolist())
        # watchdog: one command, then silence
        driver.drive_direct(0.05, 0.05)
        sent = emulator.time
        _wait(lambda: emulator.commanded == (0.05, 0.05), 1.0)
        _wait(lambda: emulator.commanded == (0.0, 0.0), 2.0)
        t_zero = _zero_after(emulator, sent)
        if t_zero is not None:
            watchdog.append(t_zero - (sent + config.watchdog_timeout))
        # bump: drive into the wall, time from contact to the zero command at the robot
        driver.set_mode(OIMode.FULL)
        emulator.set_pose(0.6 - 0.17 - 0.03, 0.0, 0.0)
        deadline = time.monotonic() + 3.0
        while not any(emulator.bumps) and time.monotonic() < deadline:
            with contextlib.suppress(RobotError):  # refused once the bump has latched
                driver.drive_direct(0.2, 0.2)  # feeds the watchdog
            time.sleep(0.02)
        _wait(lambda: driver.safety_stop is not None and emulator.commanded == (0.0, 0.0), 2.0)
        t_bump = emulator.bump_onset
        t_zero = _zero_after(emulator, t_bump) if t_bump is not None else None
        if t_bump is not None and t_zero is not None:
            bump.append(t_zero - t_bump)
        driver.clear_safety_stop()
        emulator.set_pose(0.0, 0.0, 0.0)
        # stall: time from the robot falling silent to the zero command
        driver.drive_direct(-0.05, -0.05)
        time.sleep(0.05)
        t_stall = emulator.time
        emulator.stall(0.4)
        _wait(lambda: emulator.commanded == (0.0, 0.0), 2.0)
        t_zero = _zero_after(emulator, t_stall)
        if t_zero is not None:
            stall.append(t_zero - t_stall)
        _wait(lambda: not driver.stale, 3.0)
        # port loss: time from the port's return to the driver's reconnection
        generation = emulator.port_generation
        emulator.lose_port(0.2)
        _wait(lambda: not driver.connected, 2.0)
        _wait(lambda: emulator.port_generation > generation, 2.0)
        t_back = time.monotonic()
        if _wait(lambda: driver.connected, 5.0):
            reconnect.append(time.monotonic() - t_back)

    for k in range(trials):
        emulator = Create2Emulator(EmulatorConfig(), world=wall, link=link_dir / f"c{k}").start()
        try:
            with Create2Driver(emulator.port, config) as driver:
                trial(emulator, driver)
        finally:
            emulator.close()
    return {
        "stream_interarrival_ms": _stats(arrival, 1e3),
        "watchdog_overshoot_ms": _stats(watchdog, 1e3) if watchdog else None,
        "bump_to_zero_command_ms": _stats(bump, 1e3) if bump else None,
        "stall_to_zero_command_ms": _stats(stall, 1e3) if stall else None,
        "port_back_to_reconnected_ms": _stats(reconnect, 1e3) if reconnect else None,
        "settings": {
            "watchdog_timeout_s": config.watchdog_timeout,
            "stale_timeout_s": config.stale_timeout,
            "reconnect_interval_s": config.reconnect_interval,
        },
    }


def _square_figures(count: int, link_dir: Path) -> dict[str, Any]:
    from robot.create2 import Create2Driver, Create2Emulator, ManeuverParams, OIMode, drive_square

    position, heading, odo_position, odo_heading, durations = [], [], [], [], []
    for k in range(count):
        with (
            Create2Emulator(link=link_dir / f"s{k}") as emulator,
            Create2Driver(emulator.port) as driver,
        ):
            driver.set_mode(OIMode.SAFE)
            driver.reset_odometry()
            driver.wait_for_frame()
            start = time.monotonic()
            end = drive_square(driver, 1.0, ManeuverParams(speed=0.5, turn_speed=0.4, decel=1.2))
            durations.append(time.monotonic() - start)
            x, y, theta = emulator.pose
            position.append(math.hypot(x, y))
            heading.append(abs(math.degrees(theta)))
            odo_position.append(math.hypot(end.x - x, end.y - y))
            odo_heading.append(abs(math.degrees(math.remainder(end.theta - theta, 2 * math.pi))))
    return {
        "true_end_position_error_mm": _stats(position, 1e3),
        "true_end_heading_error_deg": _stats(heading),
        "odometry_vs_truth_mm": _stats(odo_position, 1e3),
        "odometry_vs_truth_deg": _stats(odo_heading),
        "duration_s": _stats(durations),
    }


def _fmt(entry: dict[str, float] | None, unit: str) -> str:
    if entry is None:
        return "n/a"
    return f"p50 {entry['p50']:.3g} {unit}  p95 {entry['p95']:.3g} {unit}  max {entry['max']:.3g} {unit}  (n={entry['n']})"


def run(args: argparse.Namespace) -> int:
    from robot.errors import ParameterError

    if args.trials < 1 or args.squares < 0:
        message = f"--trials must be >= 1 and --squares >= 0, got {args.trials}, {args.squares}"
        raise ParameterError(message)
    figures: dict[str, Any] = {
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "note": "shared, noisy",
        }
    }
    print("framer (2000 frames of 47 bytes, 64-byte reads) ...", flush=True)
    figures["framer"] = _framer_figures()
    for name, entry in figures["framer"].items():
        print(
            f"  {name:<13} {entry['frames_per_s_p50']:10.0f} frames/s  "
            f"({entry['frames_recovered']}/{entry['frames_sent']} frames recovered)"
        )
    figures["tracker"] = _tracker_figures()
    print(f"tracker call   {_fmt(figures['tracker']['call_us'], 'us')}")
    with tempfile.TemporaryDirectory(prefix="wallguard-bench-create2-") as folder:
        print(f"driver reactions against the emulator ({args.trials} trials) ...", flush=True)
        reactions = _reaction_figures(args.trials, Path(folder))
        figures["reactions"] = reactions
        print(f"  stream inter-arrival        {_fmt(reactions['stream_interarrival_ms'], 'ms')}")
        print(f"  watchdog overshoot          {_fmt(reactions['watchdog_overshoot_ms'], 'ms')}")
        print(f"  bump -> zero command        {_fmt(reactions['bump_to_zero_command_ms'], 'ms')}")
        print(f"  stall -> zero command       {_fmt(reactions['stall_to_zero_command_ms'], 'ms')}")
        print(
            f"  port back -> reconnected    {_fmt(reactions['port_back_to_reconnected_ms'], 'ms')}"
        )
        if args.squares:
            print(f"closed-loop 1 m squares ({args.squares}) ...", flush=True)
            squares = _square_figures(args.squares, Path(folder))
            figures["squares"] = squares
            print(
                f"  true end position error     {_fmt(squares['true_end_position_error_mm'], 'mm')}"
            )
            print(
                f"  true end heading error      {_fmt(squares['true_end_heading_error_deg'], 'deg')}"
            )
            print(f"  odometry vs truth at end    {_fmt(squares['odometry_vs_truth_mm'], 'mm')}")
            print(f"                              {_fmt(squares['odometry_vs_truth_deg'], 'deg')}")
            print(f"  duration                    {_fmt(squares['duration_s'], 's')}")
    if args.json is not None:
        write_json_atomic(args.json, figures)
        print(f"wrote {args.json}")
    return 0
