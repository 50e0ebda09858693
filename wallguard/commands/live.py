"""``wallguard live``: obstacle avoidance in real time, from a depth sensor to a robot.

    wallguard live --sensor synthetic:corridor_doorway --robot emulator --rerun run.rrd
    wallguard live --sensor realsense --robot create2:/dev/ttyUSB0 --nominal keys

The loop (``wallguard.runtime.loop``) reads a frame, perceives its obstacles, corrects the
operator's nominal velocity with the impedance model, and writes wheel speeds to the
robot. A sensor that delivers no frame within ``--stall-timeout`` stops the robot; so does
a lost serial port (the driver stops it on reconnect), a bump or a cliff; Ctrl-C stops it
and leaves the Create 2 in Passive.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    from wallguard.commands.process import _set_help
    from wallguard.commands.sim import add_model_arguments
    from wallguard.runtime.operators import SPEC_HELP
    from wallguard.runtime.session import ROBOT_HELP, SENSOR_HELP

    parser = sub.add_parser(
        "live",
        help="avoid obstacles in real time with a depth sensor and a robot",
        description=(
            "Run the avoidance loop in real time: frames from --sensor, wheel speeds to --robot. "
            "With --sensor synthetic:SCENE and --robot emulator it runs entirely on this machine "
            "(the emulated Create 2's pose drives the renderer)."
        ),
    )
    parser.add_argument("--sensor", required=True, help=SENSOR_HELP)
    parser.add_argument("--robot", default="sim", help=f"{ROBOT_HELP} (default: sim)")
    parser.add_argument(
        "--nominal",
        help=f"the operator's intent: {SPEC_HELP}; default: the scene's for synthetic sensors, else keys",
    )
    add_model_arguments(parser)  # --params, --be, --layering, --damping
    _set_help(
        parser,
        "--params",
        "impedance parameter preset (paper-exp1, paper-exp2) or TOML file (default: the scene's, else paper-exp2)",
    )
    parser.add_argument(
        "--perception",
        choices=("depth", "oracle"),
        default="depth",
        help="depth: the perception pipeline (default); oracle: the synthetic scene's exact obstacles",
    )
    parser.add_argument("--perception-params", type=Path, help="perception parameter TOML file")
    parser.add_argument(
        "--sensor-file",
        type=Path,
        help="sensor description TOML (mount, range limits, ground) for realsense, bag and seq sources",
    )
    parser.add_argument(
        "--camera",
        default="realsense-d435",
        help="synthetic camera preset or TOML (default: realsense-d435)",
    )
    parser.add_argument(
        "--width", type=int, default=320, help="synthetic render width, pixels (default 320)"
    )
    parser.add_argument(
        "--height", type=int, default=240, help="synthetic render height, pixels (default 240)"
    )
    parser.add_argument(
        "--rate", type=float, default=15.0, help="synthetic frames per second (default 15)"
    )
    parser.add_argument(
        "--no-noise", action="store_true", help="render exact depth (no sensor noise model)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic noise")
    parser.add_argument(
        "--duration", type=float, help="seconds to run (default: the scene's, else until Ctrl-C)"
    )
    parser.add_argument(
        "--speed-limit", type=float, default=0.5, help="largest corrected speed, m/s (default 0.5)"
    )
    parser.add_argument(
        "--stall-timeout",
        type=float,
        default=0.15,
        help="stop the robot when no frame came for this long, seconds (default 0.15)",
    )
    parser.add_argument(
        "--stall-at",
        type=float,
        help="fault injection: the synthetic sensor stops delivering this many seconds in",
    )
    parser.add_argument(
        "--stall-for", type=float, default=math.inf, help="... for this long (default: for good)"
    )
    parser.add_argument(
        "--lose-port-at",
        type=float,
        help="fault injection with --robot emulator: the serial port disappears this many seconds in",
    )
    parser.add_argument(
        "--lose-port-for",
        type=float,
        default=0.05,
        help="... for this long, seconds (default 0.05: a USB glitch)",
    )
    parser.add_argument(
        "--replay-speed", type=float, default=1.0, help="bag/seq replay speed (1 = real time)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="with --robot sim and a synthetic sensor: run on a virtual clock, as fast as it goes",
    )
    view = parser.add_mutually_exclusive_group()
    view.add_argument(
        "--rerun", type=Path, metavar="FILE.rrd", help="record the run for the rerun viewer"
    )
    view.add_argument(
        "--rerun-serve",
        action="store_true",
        help="serve the run live to a rerun web viewer (the URL is printed)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="also write obstacles.jsonl, commands.csv, latency.csv, summary.json here",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace a complete run in --out")
    parser.set_defaults(handler=run)


def _check_args(args: argparse.Namespace) -> None:
    from wallguard.runtime.session import SessionError

    checks = [
        ("--width", args.width, args.width > 0),
        ("--height", args.height, args.height > 0),
        ("--rate", args.rate, math.isfinite(args.rate) and args.rate > 0),
        (
            "--speed-limit",
            args.speed_limit,
            math.isfinite(args.speed_limit) and args.speed_limit > 0,
        ),
        (
            "--stall-timeout",
            args.stall_timeout,
            math.isfinite(args.stall_timeout) and args.stall_timeout > 0,
        ),
        (
            "--replay-speed",
            args.replay_speed,
            math.isfinite(args.replay_speed) and args.replay_speed > 0,
        ),
    ]
    if args.duration is not None:
        checks.append(("--duration", args.duration, args.duration > 0))
    for name, value, ok in checks:
        if not ok:
            message = f"{name} must be a number > 0, got {value!r}"
            raise SessionError(message)


def run(args: argparse.Namespace) -> int:
    from wallguard import rerun_log
    from wallguard.commands.sim import resolve_model
    from wallguard.runtime.loop import LoopParams
    from wallguard.runtime.session import (
        RobotBackendSpec,
        SensorSpec,
        Session,
        SessionError,
        SessionOptions,
        closed_loop_summary,
    )

    _check_args(args)
    sensor = SensorSpec.parse(args.sensor)
    robot = RobotBackendSpec.parse(args.robot)
    scene = None
    if sensor.kind == "synthetic":
        from datasets.scene import load_scene

        scene = load_scene(sensor.argument)
    params = resolve_model(args, scene.params if scene is not None else "paper-exp2")
    perception_params = None
    if args.perception_params is not None:
        from perception.params import PerceptionParams

        perception_params = PerceptionParams.load(args.perception_params)
    options = SessionOptions(
        params=params,
        nominal=args.nominal,
        perception=args.perception,
        camera=args.camera,
        width=args.width,
        height=args.height,
        rate=args.rate,
        noise=not args.no_noise,
        seed=args.seed,
        sensor_file=args.sensor_file,
        perception_params=perception_params,
        loop=LoopParams(
            speed_limit=args.speed_limit,
            stall_timeout=args.stall_timeout,
            frame_period=1.0 / args.rate if sensor.kind == "synthetic" else 1.0 / 30.0,
        ),
        stall_at=args.stall_at,
        stall_for=args.stall_for,
        replay_speed=args.replay_speed,
        virtual_time=bool(args.fast),
    )
    duration = (
        args.duration
        if args.duration is not None
        else (scene.duration if scene is not None else math.inf)
    )

    sinks: list[Any] = []
    logger = None
    recording = None
    if args.rerun is not None:
        recording = rerun_log.to_file(args.rerun)
    elif args.rerun_serve:
        recording, url, web = rerun_log.serve()
        print(
            f"rerun: view the run with `rerun --connect {url}` or in a browser at {web}",
            file=sys.stderr,
            flush=True,
        )
    outputs = None
    if args.out is not None:
        from wallguard.outputs import RunOutputs

        identity = {
            "command": "live",
            "sensor": args.sensor,
            "robot": args.robot,
            "params": params.name,
        }
        outputs = RunOutputs(args.out, identity, len(params.layers), overwrite=args.overwrite)
        sinks.append(outputs)
    ticks: list[Any] = []
    events: list[tuple[str, float]] = []

    def on_event(name: str, t: float) -> None:
        events.append((name, t))
        print(f"wallguard live: {name} at t = {t - start:.2f} s", file=sys.stderr, flush=True)

    if args.lose_port_at is not None and robot.kind != "emulator":
        message = "--lose-port-at needs --robot emulator (it pulls the emulated robot's cable)"
        raise SessionError(message)
    session = Session(sensor, robot, options, scene=scene, sinks=sinks)
    start = session.clock.now()
    port_lost_at: list[float] = []
    if args.lose_port_at is not None:
        import threading
        import time

        def pull_the_cable() -> None:
            port_lost_at.append(time.monotonic())
            session.emulator.lose_port(args.lose_port_for)

        timer = threading.Timer(args.lose_port_at, pull_the_cable)
        timer.daemon = True
        timer.start()
    if recording is not None:
        radius = scene.robot.radius if scene is not None else 0.17
        logger = rerun_log.RerunLogger(recording, params, robot_radius=radius, scene=scene)
        session.loop.sinks.append(logger)
    report = None
    interrupted = False
    try:
        print(
            f"wallguard live: {args.sensor} -> {args.robot}, params {params.name}, "
            f"stall timeout {args.stall_timeout:g} s (Ctrl-C stops the robot)",
            file=sys.stderr,
            flush=True,
        )
        report = session.run(duration, on_tick=ticks.append, on_event=on_event)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        session.close()
        if logger is not None:
            logger.close()
        if outputs is not None:
            outputs.close()
    final_mode = None
    safety: dict[str, Any] = {}
    if session.emulator is not None:
        from wallguard.runtime.robot_backends import emulator_drive_log, first_stop_after

        final_mode = session.emulator.mode.name
        log = emulator_drive_log(session.emulator)
        stalled_at = getattr(session.source, "stalled_at", None)
        if stalled_at is not None:
            # from the moment the first missing frame was due to the robot receiving the stop
            stop = first_stop_after(log, stalled_at)
            safety["stall_stop_s"] = None if stop is None else stop - stalled_at
        if port_lost_at:
            stop = first_stop_after(log, port_lost_at[0])
            safety["port_loss_stop_s"] = None if stop is None else stop - port_lost_at[0]
    summary: dict[str, Any] = {
        "sensor": args.sensor,
        "robot": args.robot,
        "params": params.name,
        "end": "interrupted" if interrupted else (report.reason if report is not None else "error"),
        "frames": len(ticks),
        "stalls": report.stalls if report is not None else None,
        "link_losses": report.link_losses if report is not None else None,
        "duration_s": report.duration if report is not None else None,
    }
    if report is not None and report.detail:
        summary["detail"] = report.detail
    if scene is not None and ticks and report is not None:
        summary.update(
            {k: v for k, v in closed_loop_summary(scene, ticks, report).items() if k not in summary}
        )
    summary.update(safety)
    if final_mode is not None:
        summary["robot_mode_at_exit"] = final_mode
    if outputs is not None and ticks and not interrupted:
        from wallguard.outputs import summarise_files

        outputs.finish({**summary, **summarise_files(outputs.partial, len(params.layers))})
    print(json.dumps(summary, indent=2, default=str))
    if interrupted:
        print(
            "wallguard live: interrupted; robot stopped"
            + (f", left in {final_mode}" if final_mode else ""),
            file=sys.stderr,
        )
        return 130
    return 0
