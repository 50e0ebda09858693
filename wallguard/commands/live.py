"""``wallguard live``: obstacle avoidance in real time, from a depth sensor to a robot.

    wallguard live --sensor synthetic:corridor_doorway --robot emulator --rerun run.rrd
    wallguard live --sensor realsense --robot create2:/dev/ttyUSB0 --nominal keys

The loop (``wallguard.runtime.loop``) reads a frame, perceives its obstacles, corrects the
operator's nominal velocity with the impedance model, and writes wheel speeds to the
robot. A sensor that delivers no frame within ``--stall-timeout`` stops the robot; so does
a lost serial port (the driver stops it on reconnect), a bump or a cliff; Ctrl-C, SIGTERM,
SIGHUP and every other catchable signal stop it and leave the Create 2 in Passive; on a
real port the driver runs in a supervisor process that stops the robot if this process is
killed outright. A robot link that does not come back is exit status 3 and a warning.

``run`` is assembled from parts that can each be read and tested alone: the options
(:func:`check_args`, :func:`load_inputs`, :func:`session_options`), the recording
(:func:`open_viewer`, :func:`open_outputs`), the fault injection
(:class:`PortLossInjection`), and the summary (:class:`LiveSummary`, which keeps running
aggregates rather than every tick, :func:`safety_figures`, :func:`build_summary`,
:func:`exit_status`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Exit status when the robot link was lost and did not come back (a real robot may
#: still be moving); 128 + N after signal N (130 for Ctrl-C), 0 otherwise.
EXIT_ROBOT_LOST = 3


def say(line: str) -> None:
    """A line on stderr; a terminal that is gone (the reason the run ended, perhaps) is
    not an error: the summary on stdout matters more."""
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


def register(sub: Any) -> None:
    from wallguard.commands.process import _set_help
    from wallguard.commands.sim import add_model_arguments, add_profile_argument
    from wallguard.runtime.help_texts import SPEC_HELP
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
    parser.add_argument("--sensor", required=True, action="append", help=SENSOR_HELP)
    parser.add_argument("--robot", default="sim", help=f"{ROBOT_HELP} (default: sim)")
    parser.add_argument(
        "--nominal",
        help=f"the operator's intent: {SPEC_HELP}; default: the scene's for synthetic sensors, else keys",
    )
    add_model_arguments(parser)  # --params, --be, --layering, --damping
    add_profile_argument(parser, default_text="the scene's [robot] profile, else create2")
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
        "--link-timeout",
        type=float,
        default=5.0,
        help="end the run when a lost robot link has not come back for this long, seconds (default 5)",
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


# -- options -----------------------------------------------------------------------------


def check_args(args: argparse.Namespace) -> None:
    """Every numeric option in its range, before anything starts (SessionError naming it)."""
    from interfaces.validation import check_integer, check_number
    from wallguard.runtime.session import SessionError

    check_integer("--width", args.width, low=8, high=4096, error=SessionError)
    check_integer("--height", args.height, low=8, high=4096, error=SessionError)
    check_number("--rate (frames per second)", args.rate, low=0.1, high=1000.0, error=SessionError)
    check_number(
        "--speed-limit (m/s)",
        args.speed_limit,
        low=0.0,
        low_open=True,
        high=5.0,
        error=SessionError,
    )
    check_number(
        "--stall-timeout (s)",
        args.stall_timeout,
        low=0.0,
        low_open=True,
        high=10.0,
        error=SessionError,
    )
    check_number(
        "--link-timeout (s)",
        args.link_timeout,
        low=0.0,
        low_open=True,
        high=600.0,
        error=SessionError,
    )
    check_number(
        "--replay-speed", args.replay_speed, low=0.0, low_open=True, high=1000.0, error=SessionError
    )
    if args.duration is not None:
        check_number(
            "--duration (s)",
            args.duration,
            low=0.0,
            low_open=True,
            allow_inf=True,
            error=SessionError,
        )
    if args.stall_at is not None:
        check_number("--stall-at (s)", args.stall_at, low=0.0, error=SessionError)
    check_number("--stall-for (s)", args.stall_for, low=0.0, allow_inf=True, error=SessionError)
    if args.lose_port_at is not None:
        check_number("--lose-port-at (s)", args.lose_port_at, low=0.0, error=SessionError)
    check_number(
        "--lose-port-for (s)", args.lose_port_for, low=0.0, high=3600.0, error=SessionError
    )


@dataclass(frozen=True, slots=True)
class LiveInputs:
    """What the options name, loaded: the sensors, the robot, the scene (synthetic
    sensors), the model and the perception parameters."""

    sensors: tuple[Any, ...]
    robot: Any
    scene: Any
    params: Any
    perception_params: Any


def load_inputs(args: argparse.Namespace) -> LiveInputs:
    """Parse ``--sensor`` (repeated) and ``--robot``; load the scene and the parameters."""
    from wallguard.commands.sim import resolve_model
    from wallguard.runtime.session import RobotBackendSpec, SensorSpec, SessionError

    texts = args.sensor if isinstance(args.sensor, list) else [args.sensor]
    sensors = tuple(SensorSpec.parse(text) for text in texts)
    robot = RobotBackendSpec.parse(args.robot)
    if args.lose_port_at is not None and robot.kind != "emulator":
        message = "--lose-port-at needs --robot emulator (it pulls the emulated robot's cable)"
        raise SessionError(message)
    scene = None
    if sensors[0].kind == "synthetic":
        from datasets.scene import load_scene

        scene = load_scene(sensors[0].argument)
    params = resolve_model(args, scene.params if scene is not None else "paper-exp2")
    perception_params = None
    if args.perception_params is not None:
        from perception.params import PerceptionParams

        perception_params = PerceptionParams.load(args.perception_params)
    return LiveInputs(sensors, robot, scene, params, perception_params)


def session_options(args: argparse.Namespace, inputs: LiveInputs) -> Any:
    """The session's options from the command line."""
    from wallguard.runtime.loop import LoopParams
    from wallguard.runtime.session import SessionOptions

    synthetic = inputs.sensors[0].kind == "synthetic"
    return SessionOptions(
        params=inputs.params,
        nominal=args.nominal,
        perception=args.perception,
        camera=args.camera,
        width=args.width,
        height=args.height,
        rate=args.rate,
        noise=not args.no_noise,
        seed=args.seed,
        sensor_file=args.sensor_file,
        perception_params=inputs.perception_params,
        loop=LoopParams(
            speed_limit=args.speed_limit,
            stall_timeout=args.stall_timeout,
            link_timeout=args.link_timeout,
            frame_period=1.0 / args.rate if synthetic else 1.0 / 30.0,
        ),
        stall_at=args.stall_at,
        stall_for=args.stall_for,
        replay_speed=args.replay_speed,
        virtual_time=bool(args.fast),
        profile=getattr(args, "profile", None),
    )


def run_duration(args: argparse.Namespace, scene: Any) -> float:
    """``--duration``, else the scene's, else until stopped."""
    if args.duration is not None:
        return float(args.duration)
    return float(scene.duration) if scene is not None else math.inf


# -- recording ---------------------------------------------------------------------------


def open_viewer(args: argparse.Namespace) -> Any:
    """The rerun recording of ``--rerun FILE`` or ``--rerun-serve`` (None without)."""
    from wallguard import rerun_log

    if args.rerun is not None:
        return rerun_log.to_file(args.rerun)
    if args.rerun_serve:
        recording, url, web = rerun_log.serve()
        say(f"rerun: view the run with `rerun --connect {url}` or in a browser at {web}")
        return recording
    return None


def open_outputs(args: argparse.Namespace, inputs: LiveInputs) -> Any:
    """The ``--out`` folder's writer (None without)."""
    if args.out is None:
        return None
    from wallguard.outputs import RunOutputs

    identity = {
        "command": "live",
        "sensor": args.sensor if len(args.sensor) > 1 else args.sensor[0],
        "robot": args.robot,
        "params": inputs.params.name,
    }
    return RunOutputs(args.out, identity, len(inputs.params.layers), overwrite=args.overwrite)


# -- fault injection ---------------------------------------------------------------------


class PortLossInjection:
    """``--lose-port-at T --lose-port-for D``: the emulated robot's cable is pulled T
    seconds after :meth:`start` for D seconds; :attr:`lost_at` is when (monotonic)."""

    def __init__(self, at: float | None, duration: float) -> None:
        self.at = at
        self.duration = duration
        self.lost_at: list[float] = []
        self._timer: threading.Timer | None = None

    def start(self, emulator: Any) -> None:
        if self.at is None or emulator is None:
            return

        def pull_the_cable() -> None:
            self.lost_at.append(time.monotonic())
            emulator.lose_port(self.duration)

        self._timer = threading.Timer(self.at, pull_the_cable)
        self._timer.daemon = True
        self._timer.start()

    def cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()


# -- the summary -------------------------------------------------------------------------


class LiveSummary:
    """Running aggregates of a live run: a bounded amount of memory however long it runs.

    Call it with every tick. :meth:`figures` gives the figures of the one summary schema
    (:func:`wallguard.runs.summarise`, docs/outputs.md: goal, contact, clearance, stop,
    path length, peak speed, acceleration and jerk, and the safety figures of the executed
    motion, :class:`wallguard.figures.RunningMotionFigures`) as
    :func:`wallguard.runtime.session.closed_loop_summary` computes them from a list of
    every tick, plus the frame count, the final speed and wheel speeds, and what the
    velocity guard did. The clearance is the profile's footprint's
    (:func:`wallguard.runs.clearances`), computed for :data:`CLEARANCE_BATCH` ticks at a
    time.
    """

    #: below this speed (m/s) the robot counts as at rest (``wallguard.runs.REST_SPEED``)
    REST_SPEED = 0.01
    #: ticks whose footprint clearances are computed together (one scene set-up each)
    CLEARANCE_BATCH = 32

    def __init__(self, scene: Any = None, profile: Any = None) -> None:
        self.scene = scene
        self.frames = 0
        self.last_speed = 0.0
        self.last_wheels = (0.0, 0.0)
        self.last_t = 0.0
        self.min_clearance = math.inf
        self.last_clearance: float | None = None
        self.time_to_goal: float | None = None
        self.path_length = 0.0
        self.max_speed = 0.0
        self.max_accel = 0.0
        self.max_jerk = 0.0
        self.nominal_clipped = False
        self.limited = 0
        self.emergencies = 0
        self.max_cut = 0.0
        self.reasons: dict[str, int] = {}
        self._first_t: float | None = None
        self._last_xy: tuple[float, float] | None = None
        self._last_v: tuple[float, float] | None = None
        self._last_accel: tuple[float, float] | None = None
        self._rest_since: float | None = None
        self._pending: list[tuple[float, float, float, float]] = []  # t, x, y, theta
        self.profile: Any = None
        from wallguard.figures import RunningMotionFigures

        # the safety figures of every run's summary, from the motion it made
        self.safety = RunningMotionFigures()
        if scene is not None:
            from wallguard.runtime.guarding import resolve_profile

            self.profile = resolve_profile(profile, scene)

    def _flush(self) -> None:
        """The clearances of the ticks waiting for theirs."""
        if not self._pending or self.scene is None:
            self._pending.clear()
            return
        import numpy as np

        from wallguard.runs import clearances

        rows = np.array(self._pending, dtype=np.float64)
        self._pending.clear()
        c = clearances(self.scene, self.profile, rows[:, 1:4], rows[:, 0])
        finite = c[np.isfinite(c)]
        if finite.size:
            self.min_clearance = min(self.min_clearance, float(finite.min()))
        self.last_clearance = float(c[-1]) if math.isfinite(c[-1]) else None

    def __call__(self, tick: Any) -> None:
        import numpy as np

        t = round(float(tick.t), 9)
        vx, vy = (float(v) for v in tick.velocity)
        speed = math.hypot(vx, vy)
        pose = tick.true_pose if tick.true_pose is not None else tick.pose
        self.frames += 1
        self.safety(tick)
        self.last_speed = float(tick.speed)
        self.last_wheels = (float(tick.wheels[0]), float(tick.wheels[1]))
        self.max_speed = max(self.max_speed, speed)
        self.nominal_clipped = self.nominal_clipped or bool(getattr(tick, "nominal_clipped", False))
        reason = str(getattr(tick, "guard_reason", "off"))
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        self.limited += bool(getattr(tick, "limited", False))
        self.emergencies += bool(getattr(tick, "emergency", False))
        model = getattr(tick, "model_velocity", None)
        if model is not None:
            self.max_cut = max(self.max_cut, float(np.hypot(*model)) - float(tick.speed))
        if self._last_xy is not None:
            self.path_length += math.hypot(pose[0] - self._last_xy[0], pose[1] - self._last_xy[1])
        if self._last_v is not None:
            dt = t - self.last_t
            accel = ((vx - self._last_v[0]) / dt, (vy - self._last_v[1]) / dt)
            self.max_accel = max(self.max_accel, math.hypot(*accel))
            if self._last_accel is not None:
                jerk = (
                    (accel[0] - self._last_accel[0]) / dt,
                    (accel[1] - self._last_accel[1]) / dt,
                )
                self.max_jerk = max(self.max_jerk, math.hypot(*jerk))
            self._last_accel = accel
        if speed >= self.REST_SPEED:
            self._rest_since = None
        elif self._rest_since is None:
            self._rest_since = t
        self._last_xy = (float(pose[0]), float(pose[1]))
        self._last_v = (vx, vy)
        self.last_t = t
        if self._first_t is None:
            self._first_t = t
        if self.scene is None:
            return
        robot = self.scene.robot
        if (
            self.time_to_goal is None
            and robot.mode == "goal"
            and robot.goal is not None
            and math.hypot(pose[0] - robot.goal[0], pose[1] - robot.goal[1]) <= robot.goal_tolerance
        ):
            self.time_to_goal = t
        self._pending.append((t, float(pose[0]), float(pose[1]), float(pose[2])))
        if len(self._pending) >= self.CLEARANCE_BATCH:
            self._flush()

    def figures(self, end: str) -> dict[str, Any]:
        """The summary's figures (strict JSON: None, never NaN or Infinity)."""
        self._flush()
        reached = self.time_to_goal is not None
        stop = self._rest_since  # at rest from then on (None: moving at the end)
        stopped = stop is not None and not reached and self.last_t - stop >= 1.0
        finite = math.isfinite(self.min_clearance)
        n = max(self.frames, 1)
        out: dict[str, Any] = {
            "frames": self.frames,
            "end": end,
            "final_speed_mps": self.last_speed,
            "nominal_clipped": self.nominal_clipped,
            "guard": {
                "intervention_fraction": self.limited / n,
                "emergency_frames": self.emergencies,
                "max_speed_cut_mps": self.max_cut,
                "reasons": dict(self.reasons),
            }
            if set(self.reasons) - {"off"}
            else None,
            **self.safety.figures(),
        }
        if self.scene is None or self.frames == 0:
            return out
        out.update(
            {
                "scene": self.scene.name,
                "reached_goal": reached,
                "collided": bool(finite and self.min_clearance < 0.0),
                "min_clearance_m": self.min_clearance if finite else None,
                "final_clearance_m": self.last_clearance,
                "time_s": self.last_t,
                "time_to_goal_s": self.time_to_goal,
                "stopped": bool(stopped),
                "stop_time_s": stop if stopped else None,
                "path_length_m": self.path_length,
                "max_speed_mps": self.max_speed,
                "max_accel_mps2": self.max_accel,
                "max_jerk_mps3": self.max_jerk,
            }
        )
        return out


def safety_figures(session: Any, injection: PortLossInjection) -> dict[str, Any]:
    """With the emulator: seconds from a stall or a pulled cable to the robot receiving
    its stop command (from the emulator's log of Drive Direct commands)."""
    if session.emulator is None:
        return {}
    from wallguard.runtime.robot_backends import emulator_drive_log, first_stop_after

    figures: dict[str, Any] = {}
    log = emulator_drive_log(session.emulator)
    stalled_at = getattr(session.source, "stalled_at", None)
    if stalled_at is not None:
        # from the moment the first missing frame was due to the robot receiving the stop
        stop = first_stop_after(log, stalled_at)
        figures["stall_stop_s"] = None if stop is None else stop - stalled_at
    if injection.lost_at:
        stop = first_stop_after(log, injection.lost_at[0])
        figures["port_loss_stop_s"] = None if stop is None else stop - injection.lost_at[0]
    return figures


def robot_mode_at_exit(session: Any) -> str | None:
    """The Create 2's OI mode after the run: the emulator's own, or the last reported."""
    if session.emulator is not None:
        return str(session.emulator.mode.name)
    driver = getattr(session.robot, "driver", None)
    mode = getattr(driver, "mode", None) if driver is not None else None
    return None if mode is None else str(mode.name)


def build_summary(
    args: argparse.Namespace,
    inputs: LiveInputs,
    report: Any,
    end: str,
    running: LiveSummary,
) -> dict[str, Any]:
    """The run's summary: how it ended, its counts, and the scene's figures."""
    summary: dict[str, Any] = {
        "sensor": args.sensor if len(args.sensor) > 1 else args.sensor[0],
        "robot": args.robot,
        "params": inputs.params.name,
        "end": end,
        "frames": running.frames,
        "stalls": report.stalls if report is not None else None,
        "link_losses": report.link_losses if report is not None else None,
        "duration_s": report.duration if report is not None else None,
        "last_command_mps": list(running.last_wheels),
    }
    if report is not None and report.detail:
        summary["detail"] = report.detail
    summary.update({k: v for k, v in running.figures(end).items() if k not in summary})
    return summary


def exit_status(summary: dict[str, Any], signal_stop: Any) -> tuple[int, list[str]]:
    """The exit status and the lines to warn with: 128 + N after signal N, 3 when the
    robot link was lost (a real robot may still be moving), 0 otherwise."""
    mode = summary.get("robot_mode_at_exit")
    left = f", left in {mode}" if mode else ""
    if signal_stop is not None:
        name = signal_stop.name
        what = "interrupted" if name == "SIGINT" else f"{name} received"
        return signal_stop.exit_status, [f"wallguard live: {what}; robot stopped{left}"]
    if summary.get("end") == "robot-lost":
        wheels = summary.get("last_command_mps") or [0.0, 0.0]
        return EXIT_ROBOT_LOST, [
            "wallguard live: WARNING: the robot link was lost and did not come back within "
            "--link-timeout.",
            f"wallguard live: WARNING: the last wheel speeds sent were {wheels[0]:+.2f} / "
            f"{wheels[1]:+.2f} m/s and no stop could be sent since: a real robot may still be "
            "moving. Stop it by hand (the power button) before anything else.",
        ]
    return 0, []


# -- the command -------------------------------------------------------------------------


def _close_all(closers: list[Any]) -> list[str]:
    """Run every closer (each even if another fails); the failures in words."""
    problems = []
    for close in closers:
        try:
            close()
        except Exception as exc:  # the summary must still be printed
            problems.append(f"{type(exc).__name__}: {exc}")
    return problems


def run(args: argparse.Namespace) -> int:
    from wallguard import rerun_log
    from wallguard.runtime.session import Session
    from wallguard.runtime.signals import StopSignal, stop_on_signals

    check_args(args)
    inputs = load_inputs(args)
    options = session_options(args, inputs)
    duration = run_duration(args, inputs.scene)
    running = LiveSummary(inputs.scene, options.profile)
    injection = PortLossInjection(args.lose_port_at, args.lose_port_for)
    report = None
    signal_stop: StopSignal | None = None
    session = None
    problems: list[str] = []
    operator_fault: str | None = None
    with stop_on_signals():
        recording = outputs = logger = None
        try:
            recording = open_viewer(args)
            outputs = open_outputs(args, inputs)
            sinks = [outputs] if outputs is not None else []
            session = Session(
                inputs.sensors, inputs.robot, options, scene=inputs.scene, sinks=sinks
            )
            start = session.clock.now()

            def on_event(name: str, t: float) -> None:
                say(f"wallguard live: {name} at t = {t - start:.2f} s")

            supervisor = getattr(getattr(session.robot, "driver", None), "pid", None)
            if supervisor is not None:
                say(
                    f"wallguard live: the Create 2 driver runs in supervisor process {supervisor} "
                    "(it stops the robot if this process dies)"
                )
            injection.start(session.emulator)
            if recording is not None:
                radius = inputs.scene.robot.radius if inputs.scene is not None else 0.17
                logger = rerun_log.RerunLogger(
                    recording, inputs.params, robot_radius=radius, scene=inputs.scene
                )
                session.loop.sinks.append(logger)
            say(
                f"wallguard live: {' + '.join(args.sensor)} -> {args.robot}, params "
                f"{inputs.params.name}, stall timeout {args.stall_timeout:g} s "
                "(Ctrl-C stops the robot)"
            )
            report = session.run(duration, on_tick=running, on_event=on_event)
        except StopSignal as exc:
            signal_stop = exc
        except KeyboardInterrupt:
            signal_stop = StopSignal(2)
        finally:
            injection.cancel()
            if session is not None:
                operator_fault = getattr(session.operator, "fault", None)
            closers = [c.close for c in (session, logger, outputs) if c is not None]
            problems = _close_all(closers)
    if session is None:
        return signal_stop.exit_status if signal_stop is not None else 1
    end = (
        "interrupted"
        if signal_stop is not None
        else (report.reason if report is not None else "error")
    )
    summary = build_summary(args, inputs, report, end, running)
    summary["profile"] = session.profile.name
    if signal_stop is not None:
        summary["signal"] = signal_stop.name
    summary.update(safety_figures(session, injection))
    mode = robot_mode_at_exit(session)
    if mode is not None:
        summary["robot_mode_at_exit"] = mode
    if problems:
        summary["close_errors"] = problems
    if operator_fault is not None:
        summary["operator_fault"] = operator_fault
        warnings_before = [
            f"wallguard live: the operator's input was lost ({operator_fault}); the robot was stopped"
        ]
    else:
        warnings_before = []
    if outputs is not None and running.frames and signal_stop is None:
        from wallguard.outputs import summarise_files

        # the files' figures are the commanded ones; the run's own (from its motion) win
        outputs.finish({**summarise_files(outputs.partial, len(inputs.params.layers)), **summary})
    print(json.dumps(summary, indent=2, default=str))
    status, warnings = exit_status(summary, signal_stop)
    closing = [f"wallguard live: while closing: {p}" for p in problems]
    for line in [*closing, *warnings_before, *warnings]:
        say(line)
    return status
