"""``wallguard drive --port PORT``: check a Create 2 by hand.

Connects, prints the battery and the sensors, drives a short square on odometry
(printing the pose as it goes) and leaves the robot in Passive so that it charges.
Works the same against ``wallguard emulate create2``.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any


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
        "--mode-offset",
        type=int,
        choices=(0, 1),
        default=0,
        help="1 for Roomba 6xx units that report the OI mode + 1",
    )
    parser.set_defaults(handler=run)


def _flags(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "none"


def run(args: argparse.Namespace) -> int:
    from robot.create2 import (
        Create2Driver,
        DriverConfig,
        ManeuverParams,
        OdometryEstimate,
        OIMode,
        drive_square,
    )
    from robot.errors import ParameterError

    if not (math.isfinite(args.side) and 0 < args.side <= 5):
        message = f"--side must be in (0, 5] metres, got {args.side!r}"
        raise ParameterError(message)
    params = ManeuverParams(speed=args.speed, turn_speed=args.turn_speed, decel=args.decel)
    config = DriverConfig(
        baudrate=args.baud,
        mode_offset=args.mode_offset,
        watchdog_timeout=args.watchdog,
        stale_timeout=args.stale_timeout,
    )
    with Create2Driver(args.port, config) as robot:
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
            f"odometry (start = 0, 0, 0):"
        )
        t0 = time.monotonic()
        last = [-math.inf]

        def progress(phase: str, odo: OdometryEstimate) -> None:
            now = time.monotonic()
            if now - last[0] >= args.print_every:
                last[0] = now
                print(
                    f"  t={now - t0:6.2f} s  {phase:<5}  x={odo.x:+.3f} m  y={odo.y:+.3f} m  "
                    f"theta={math.degrees(odo.theta):+6.1f} deg  v={odo.v:+.2f} m/s"
                )

        end = drive_square(robot, args.side, params, progress)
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
