"""``wallguard drive --port PORT``: check a Create 2 by hand.

Connects, prints the battery and the sensors, drives a short square on odometry
(printing the pose as it goes) and leaves the robot in Passive so that it charges.
Works the same against ``wallguard emulate create2``.

Failing safe: the driver runs in a supervisor process (``robot.create2.supervisor``) that
stops the robot if this process is killed outright; SIGTERM, SIGHUP and every other
catchable signal stop it as Ctrl-C does (exit 128 + the signal's number). A port that
goes away is waited for, up to ``--link-timeout``, and the square goes on from where the
robot is; one that does not come back is exit status 3 and a warning that a real robot
may still be moving.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

#: Exit status when the robot was lost (its port did not come back within --link-timeout).
EXIT_ROBOT_LOST = 3


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "drive",
        help="connect to a Create 2, show battery and sensors, drive a short square",
        description=(
            "Connect to an iRobot Create 2 (or the emulator's pty), print battery and "
            "sensors, drive a square on odometry printing the pose, and leave the robot "
            "in Passive mode. Put the robot on the floor with 1 m of free space around it."
        ),
    )
    parser.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    parser.add_argument("--baud", type=int, default=115200, help="baud rate (default 115200)")
    parser.add_argument(
        "--side", type=float, default=0.5, help="side of the square, m (default 0.5)"
    )
    parser.add_argument("--speed", type=float, default=0.2, help="cruise speed, m/s (default 0.2)")
    parser.add_argument(
        "--turn-speed", type=float, default=0.15, help="wheel speed in turns, m/s (default 0.15)"
    )
    parser.add_argument(
        "--decel",
        type=float,
        default=0.8,
        help="planned braking before each corner, m/s^2 (default 0.8)",
    )
    parser.add_argument(
        "--mode",
        choices=("safe", "full"),
        default="safe",
        help="OI mode for driving: safe keeps the robot's own cliff/wheel-drop stop (default)",
    )
    parser.add_argument(
        "--no-move", action="store_true", help="only connect and print battery and sensors"
    )
    parser.add_argument(
        "--print-every", type=float, default=0.25, help="seconds between odometry lines"
    )
    parser.add_argument(
        "--watchdog", type=float, default=0.5, help="command watchdog, s (default 0.5)"
    )
    parser.add_argument(
        "--stale-timeout",
        type=float,
        default=0.1,
        help="stop when no sensor frame came for this long, s (default 0.1; the robot sends one every 15 ms)",
    )
    parser.add_argument(
        "--link-timeout",
        type=float,
        default=5.0,
        help="wait this long for a lost port to come back before giving up, s (default 5)",
    )
    parser.add_argument(
        "--no-supervisor",
        action="store_true",
        help="run the driver in this process (a kill then leaves the robot on its last command)",
    )
    parser.add_argument(
        "--mode-offset",
        type=int,
        choices=(0, 1),
        default=0,
        help="1 for Roomba 6xx units that report the OI mode + 1",
    )
    parser.set_defaults(handler=run)


def _flags(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "none"


class RobotLost(Exception):
    """The link to the robot did not come back within the link timeout."""

    def __init__(self, port: str, waited: float, last_command: tuple[float, float]) -> None:
        self.port = port
        self.waited = waited
        self.last_command = last_command
        super().__init__(f"the robot on {port!r} did not come back within {waited:.1f} s")


def _link_down(robot: Any) -> bool:
    return bool(not robot.connected or robot.stale)


def _link_events(robot: Any) -> tuple[int, int, int]:
    """The driver's counts of port losses, stale streams and reconnects: a step that
    failed while one of them changed failed because of the link (after a reconnect the
    robot is in Passive until the driver has restored its mode)."""
    stats = robot.stats
    return (stats.port_losses, stats.stale_events, stats.reconnects)


def with_link_retry(
    robot: Any,
    step: Callable[[], T],
    link_timeout: float,
    say: Callable[[str], None] = print,
) -> T:
    """Run one manoeuvre ``step``; when it fails because the link is down (the port
    went, the stream is stale), wait up to ``link_timeout`` seconds for the driver to
    reconnect and restore its mode, then run the step again from where the robot is.

    Raises:
        RobotLost: the link did not come back in time.
        DriverError: any other failure (a hazard, a time-out of the manoeuvre itself).
    """
    from robot import OIMode
    from robot.errors import DriverError

    while True:
        last = getattr(robot, "command", (0.0, 0.0))
        events = _link_events(robot)
        try:
            return step()
        except DriverError:
            lost_at = time.monotonic()
            link = _link_events(robot) != events or _wait_for(lambda: _link_down(robot), 0.2)
            if robot.safety_stop is not None or not link:
                raise  # not the link: a hazard, a manoeuvre that timed out
            say(f"  link to the robot lost; waiting up to {link_timeout:g} s for it to come back")

            def back() -> bool:
                return not _link_down(robot) and robot.mode in (OIMode.SAFE, OIMode.FULL)

            if not _wait_for(back, link_timeout):
                raise RobotLost(robot.port, time.monotonic() - lost_at, last) from None
            say(f"  link back after {time.monotonic() - lost_at:.2f} s; going on from here")


def _wait_for(predicate: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def drive_square_retrying(
    robot: Any, side: float, params: Any, progress: Any, link_timeout: float
) -> Any:
    """``robot.create2.drive_square`` leg by leg, each leg retried after a link loss (the
    corners are fixed at the start, so a leg resumed after a reconnect ends where it
    would have)."""
    from robot.create2 import drive_to, turn_to

    start = robot.odometry
    x0, y0, th0 = start.x, start.y, start.theta
    corners_local = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    c, s = math.cos(th0), math.sin(th0)
    corners = [(x0 + c * a - s * b, y0 + s * a + c * b) for a, b in corners_local]
    for corner in corners:

        def leg(corner: tuple[float, float] = corner) -> Any:
            odo = robot.odometry
            heading = math.atan2(corner[1] - odo.y, corner[0] - odo.x)
            turn_to(robot, heading, params, progress)
            return drive_to(robot, corner, params, progress)

        with_link_retry(robot, leg, link_timeout)
    return with_link_retry(robot, lambda: turn_to(robot, th0, params, progress), link_timeout)


def run(args: argparse.Namespace) -> int:
    from robot.errors import ParameterError
    from wallguard.runtime.signals import StopSignal, stop_on_signals

    if not (math.isfinite(args.side) and 0 < args.side <= 5):
        message = f"--side must be in (0, 5] metres, got {args.side!r}"
        raise ParameterError(message)
    from interfaces.validation import check_number

    check_number("--link-timeout (s)", args.link_timeout, low=0.0, high=600.0, error=ParameterError)
    try:
        with stop_on_signals():
            return _drive(args)
    except StopSignal as exc:
        what = "interrupted" if exc.name == "SIGINT" else f"{exc.name} received"
        print(f"wallguard drive: {what}; robot stopped, left in PASSIVE", file=sys.stderr)
        return exc.exit_status
    except RobotLost as exc:
        left, right = exc.last_command
        print(
            f"wallguard drive: WARNING: {exc}. The last wheel speeds sent were {left:+.2f} / "
            f"{right:+.2f} m/s and no stop could be sent since: a real robot may still be "
            "moving. Stop it by hand (the power button).",
            file=sys.stderr,
        )
        return EXIT_ROBOT_LOST


def _drive(args: argparse.Namespace) -> int:
    from robot.create2 import (
        Create2Driver,
        DriverConfig,
        ManeuverParams,
        OdometryEstimate,
        OIMode,
    )
    from robot.create2.supervisor import SupervisedDriver

    params = ManeuverParams(speed=args.speed, turn_speed=args.turn_speed, decel=args.decel)
    config = DriverConfig(
        baudrate=args.baud,
        mode_offset=args.mode_offset,
        watchdog_timeout=args.watchdog,
        stale_timeout=args.stale_timeout,
        reconnect_interval=0.1,
    )
    driver: Any = (
        Create2Driver(args.port, config)
        if args.no_supervisor
        else SupervisedDriver(args.port, config)
    )
    with driver as robot:
        state = robot.wait_for_frame(timeout=1.0)
        print(f"port {args.port}: connected, OI mode {state.oi_mode.name}")
        print(
            f"battery {state.voltage:.2f} V  {state.current:+.2f} A  "
            f"{state.charge:.2f}/{state.capacity:.2f} Ah ({100 * state.battery_fraction:.0f} %)  "
            f"{state.charging_state_name}  {state.temperature:.0f} degC"
        )
        drops = tuple(n for n in state.hazards() if n.startswith("wheel_drop"))
        bumps = tuple(n for n in state.hazards() if n.startswith("bump"))
        cliffs = tuple(n for n in state.hazards() if n.startswith("cliff"))
        print(
            f"bumps: {_flags(bumps)}   wheel drops: {_flags(drops)}   cliffs: {_flags(cliffs)}   "
            f"light bumper: {_flags(state.light_bumper_names())}"
        )
        print(f"encoders: left {state.left_counts}  right {state.right_counts} counts")
        for line in list(robot.messages)[-3:]:
            print(f"robot says: {line}")
        if args.no_move:
            return 0
        mode = OIMode.SAFE if args.mode == "safe" else OIMode.FULL
        robot.set_mode(mode)
        robot.reset_odometry()
        robot.wait_for_frame()
        print(
            f"driving a {args.side:.2f} m square at {args.speed:.2f} m/s in {mode.name} mode; "
            f"odometry (start = 0, 0, 0):",
            flush=True,
        )
        t0 = time.monotonic()
        last = [-math.inf]

        def progress(phase: str, odo: OdometryEstimate) -> None:
            now = time.monotonic()
            if now - last[0] >= args.print_every:
                last[0] = now
                print(
                    f"  t={now - t0:6.2f} s  {phase:<5}  x={odo.x:+.3f} m  y={odo.y:+.3f} m  "
                    f"theta={math.degrees(odo.theta):+6.1f} deg  v={odo.v:+.2f} m/s",
                    flush=True,
                )

        end = drive_square_retrying(robot, args.side, params, progress, args.link_timeout)
        print(
            f"end after {time.monotonic() - t0:.1f} s: x={end.x:+.4f} m  y={end.y:+.4f} m  "
            f"theta={math.degrees(end.theta):+.2f} deg"
        )
        stats = robot.stats
        print(
            f"stream: {stats.frames} frames, {stats.bad_checksum} bad checksums, "
            f"{stats.bad_layout} resyncs, {stats.skipped_bytes} bytes of text/noise skipped"
        )
    print("robot left in PASSIVE mode (it charges on the dock)")
    return 0
