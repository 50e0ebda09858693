"""``wallguard emulate create2 [--scene SCENE]``: a Create 2 on a pseudo-terminal.

Prints the pty's path (and keeps a stable link to it with ``--link``), then runs the
emulated robot until Ctrl-C or ``--duration``. With a scene, the robot starts at the
scene's start pose and its bumper closes when it meets one of the scene's obstacles
(exact signed distances from ``datasets.geometry.Clearance``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "emulate",
        help="emulate a robot at byte level on a pseudo-terminal",
        description=(
            "Open a pseudo-terminal that behaves like an iRobot Create 2 on its serial "
            "cable (modes, commands, 15 ms sensor stream, wheels, encoders, bumper, faults). "
            "Point `wallguard drive --port` or any Create 2 driver at the printed path."
        ),
    )
    parser.add_argument("robot", choices=("create2",), help="the robot to emulate")
    parser.add_argument(
        "--scene", help="scene file or shipped scene name: obstacles and start pose"
    )
    parser.add_argument(
        "--link", help="keep a symlink to the pty here (stable across --port-loss faults)"
    )
    parser.add_argument(
        "--duration", type=float, default=math.inf, help="seconds to run (default: until Ctrl-C)"
    )
    parser.add_argument(
        "--pose", type=float, nargs=3, metavar=("X", "Y", "THETA"), help="start pose (m, m, rad)"
    )
    parser.add_argument(
        "--drop-rate", type=float, default=0.0, help="probability of dropping each sent byte"
    )
    parser.add_argument(
        "--corrupt-rate",
        type=float,
        default=0.0,
        help="probability of a bit flip in each sent byte",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    parser.add_argument(
        "--charger", action="store_true", help="start on the charger (charging text, Safe refused)"
    )
    parser.add_argument(
        "--status-every",
        type=float,
        default=0.0,
        help="print pose and mode every N seconds (0: never)",
    )
    parser.set_defaults(handler=run)


def scene_world(scene: Any) -> Any:
    """The emulator's world function for a scene: (x, y, t) -> (distances, nearest points)."""
    from datasets.geometry import Clearance

    clearance = Clearance(scene)

    def world(x: float, y: float, t: float) -> Any:
        return clearance.nearest_points(x, y, t)

    return world


def run(args: argparse.Namespace) -> int:
    from robot.create2 import Create2Emulator, EmulatorConfig
    from robot.errors import ParameterError

    if not args.duration > 0:
        message = f"--duration must be > 0 seconds, got {args.duration!r}"
        raise ParameterError(message)
    world = None
    pose = (0.0, 0.0, 0.0)
    radius = 0.17
    if args.scene:
        from datasets.scene import load_scene

        scene = load_scene(args.scene)
        world = scene_world(scene) if scene.obstacles else None
        pose = (scene.robot.x, scene.robot.y, scene.robot.theta)
        radius = scene.robot.radius
    if args.pose is not None:
        pose = tuple(args.pose)
    config = EmulatorConfig(
        drop_rate=args.drop_rate,
        corrupt_rate=args.corrupt_rate,
        seed=args.seed,
        robot_radius=radius,
    )
    emulator = Create2Emulator(config, world=world, pose=pose, link=args.link)
    emulator.start()
    try:
        emulator.set_charger(bool(args.charger))
        where = f"{emulator.device_path}" + (f" (link {args.link})" if args.link else "")
        print(f"Create 2 emulator on {where}", flush=True)
        if args.scene:
            print(
                f"scene {args.scene}: {len(scene.obstacles)} obstacles, start pose {pose}",
                flush=True,
            )
        deadline = time.monotonic() + args.duration
        next_status = time.monotonic() + args.status_every if args.status_every > 0 else math.inf
        while time.monotonic() < deadline:
            time.sleep(min(0.1, max(0.0, deadline - time.monotonic())))
            if time.monotonic() >= next_status:
                next_status += args.status_every
                snap = emulator.snapshot()
                x, y, theta = snap["pose"]
                print(
                    f"t={snap['t']:7.2f} s  mode {snap['mode']:<7}  x={x:+.3f} y={y:+.3f} "
                    f"theta={math.degrees(theta):+6.1f} deg  bumps={snap['bumps']}",
                    flush=True,
                )
    except KeyboardInterrupt:
        print("emulator stopped", file=sys.stderr)
    finally:
        emulator.close()
    return 0
