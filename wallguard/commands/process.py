"""``wallguard process SOURCE --out DIR``: a recording through the avoidance loop, offline.

    wallguard process seq/corridor --out runs/corridor --rerun runs/corridor.rrd
    wallguard process ../shared/data/real/d435_one_frame.bag --out runs/d435

SOURCE is anything the ``datasets`` readers open (a TUM-layout sequence folder, a depth
image or a folder of them, a RealSense ``.bag``, a ROS bag with scans, clouds or depth
images). Every frame goes through the same loop as a live run, with the robot absent:
its pose is the recording's own where it has one (rendered sequences, TUM ground
truth), else fixed at the origin. Writes ``obstacles.jsonl``, ``commands.csv``,
``latency.csv`` and ``summary.json`` (see :mod:`wallguard.outputs`), atomically, with
checkpoints that ``--resume`` continues from.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any

from interfaces.validation import check_integer

#: Write a checkpoint at least this often (frames) ...
CHECKPOINT_FRAMES = 100
#: ... and at least this often (seconds of processing).
CHECKPOINT_SECONDS = 5.0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        message = f"expected a whole number >= 1, got {text!r}"
        raise argparse.ArgumentTypeError(message)
    return value


def register(sub: Any) -> None:
    from wallguard.commands.sim import add_model_arguments, add_profile_argument
    from wallguard.runtime.help_texts import SPEC_HELP

    parser = sub.add_parser(
        "process",
        help="run a recorded sequence through perception and the impedance model",
        description=(
            "Process a recording offline: per frame the obstacles (obstacles.jsonl), the forces, "
            "corrected velocities and wheel speeds (commands.csv), the per-stage latency "
            "(latency.csv), and summary.json. Files appear in --out only when the run is "
            "complete; an interrupted run continues with --resume."
        ),
    )
    parser.add_argument(
        "source",
        nargs="+",
        help="TUM sequence folder, depth image(s) (several files make one sequence), "
        "RealSense .bag, or ROS bag",
    )
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    add_model_arguments(parser)  # --params, --be, --layering, --damping
    _set_help(
        parser,
        "--params",
        "impedance parameter preset (paper-exp1, paper-exp2) or TOML file (default: paper-exp2)",
    )
    parser.add_argument(
        "--nominal",
        help=f"the operator's intent: {SPEC_HELP}, or recorded (the recording's own motion); "
        "default: recorded where the recording has poses, else forward:0.2",
    )
    parser.add_argument(
        "--sensor",
        type=Path,
        help="sensor description TOML overriding the recording's (e.g. to give the mount)",
    )
    parser.add_argument(
        "--topic",
        help="read only this ROS bag topic (default: every frame topic; several sensors are merged)",
    )
    parser.add_argument("--perception-params", type=Path, help="perception parameter TOML file")
    parser.add_argument(
        "--perception",
        choices=("pipeline", "truth"),
        default="pipeline",
        help="pipeline: perception on the frames (default); truth: a rendered sequence's "
        "ground-truth obstacles that the camera sees (the oracle to compare with)",
    )
    parser.add_argument(
        "--speed-limit", type=float, default=0.5, help="largest corrected speed, m/s (default 0.5)"
    )
    add_profile_argument(parser, default_text="create2")
    parser.add_argument(
        "--rerun", type=Path, metavar="FILE.rrd", help="also record the run for the rerun viewer"
    )
    parser.add_argument(
        "--rerun-every",
        type=_positive_int,
        default=1,
        metavar="N",
        help="log the depth image and point cloud of every N-th frame only (default 1: all; "
        "a 640x480 frame costs about 0.8 MB of recording)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue an interrupted run in --out"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a complete or interrupted run in --out"
    )
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="skip (and count) unreadable frames instead of failing",
    )
    parser.add_argument("--limit", type=int, help="process at most this many frames")
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=CHECKPOINT_FRAMES,
        help=f"frames between checkpoints (default {CHECKPOINT_FRAMES}; also every {CHECKPOINT_SECONDS:g} s)",
    )
    parser.add_argument(
        "--each",
        action="store_true",
        help="every SOURCE is a recording of its own, processed into --out/NAME/ (NAME: the "
        "source's file or folder name) on one Dask engine: --workers local processes, or "
        "--scheduler's cluster",
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--workers", type=int, help="with --each: local worker processes (default: CPU count)"
    )
    group.add_argument(
        "--scheduler", help="with --each: address of a running Dask scheduler, tcp://HOST:PORT"
    )
    parser.set_defaults(handler=run)


def _set_help(parser: argparse.ArgumentParser, option: str, text: str) -> None:
    for action in parser._actions:
        if option in action.option_strings:
            action.help = text


def open_recording(args: argparse.Namespace) -> Any:
    """The ``datasets`` reader for SOURCE (with --sensor, --topic and --skip-bad)."""
    from datasets.factory import open_source
    from interfaces.sensor import SensorDescription
    from wallguard.outputs import OutputError

    sensor = SensorDescription.load(args.sensor) if args.sensor is not None else None
    if len(args.source) > 1:
        from datasets.images import IMAGE_SUFFIXES, ImageSource

        others = [s for s in args.source if Path(s).suffix.lower() not in IMAGE_SUFFIXES]
        if others:
            message = (
                f"several SOURCEs must all be depth images ({', '.join(IMAGE_SUFFIXES)}); "
                f"not one: {others[0]!r}"
            )
            raise OutputError(message)
        return ImageSource(
            [Path(s) for s in args.source], sensor=sensor, skip_bad=bool(args.skip_bad)
        )
    kwargs: dict[str, Any] = {"skip_bad": bool(args.skip_bad)}
    if sensor is not None:
        kwargs["sensor"] = sensor
    if args.topic:
        kwargs["topic"] = args.topic
    return open_source(args.source[0], **kwargs)


def _identity(args: argparse.Namespace, params: Any, recording_id: str) -> dict[str, Any]:
    return {
        "command": "process",
        "source": [str(Path(s).resolve()) for s in args.source],
        "params": params.to_dict(),
        "nominal": args.nominal,
        "sensor": str(args.sensor.resolve()) if args.sensor else None,
        "topic": args.topic,
        "perception_params": str(args.perception_params.resolve())
        if args.perception_params
        else None,
        "speed_limit": args.speed_limit,
        "limit": args.limit,
        "rerun": str(args.rerun.resolve()) if args.rerun else None,
        "recording_id": recording_id,
        # a run with another profile is another run (absent: the default, as before)
        **({"profile": args.profile} if getattr(args, "profile", None) else {}),
    }


@dataclass
class Prepared:
    """What a run needs once its options are checked: the model, its output folder, the
    open recording and its first frame (see :func:`prepare`)."""

    params: Any
    recording_id: str
    outputs: Any
    perception_params: Any
    reader: Any
    first: Any
    rest: Iterator[Any]
    source_name: str


@dataclass
class Wired:
    """The loop of a run and what it was built from (see :func:`wire_loop`)."""

    loop: Any
    robot: Any
    nominal: str
    has_poses: bool
    logger: Any = None
    recording: Any = None


def each_recording(args: argparse.Namespace) -> list[argparse.Namespace]:
    """With ``--each``: one set of options per SOURCE, its output in --out/NAME/."""
    from interfaces.errors import ValidationError

    names = [Path(source).name or Path(source).resolve().name for source in args.source]
    doubles = sorted({n for n in names if names.count(n) > 1})
    if doubles:
        message = f"--each: two recordings would write the same folder {doubles}; rename one"
        raise ValidationError(message)
    if args.rerun is not None:
        message = "--each: --rerun records one run; record the recordings one at a time"
        raise ValidationError(message)
    return [
        argparse.Namespace(
            **{**vars(args), "source": [source], "out": args.out / name, "each": False}
        )
        for source, name in zip(args.source, names, strict=True)
    ]


def _process_one(options: argparse.Namespace) -> dict[str, Any]:
    """A worker's task: one recording's run (plain options in, the summary out)."""
    summary, _ = process(options)
    return summary


def process_each(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Process every SOURCE as its own recording on one engine: in this process for one
    worker, else a Dask LocalCluster of ``--workers`` processes (or ``--scheduler``'s).
    Each run publishes its own folder atomically, so a lost worker's run is run again
    (``--resume`` continues from its checkpoint)."""
    import os

    runs = each_recording(args)
    for options in runs:
        check_options(options)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if args.scheduler is None and (workers <= 1 or len(runs) == 1):
        return {str(o.source[0]): _process_one(o) for o in runs}
    from distributed import Client, LocalCluster

    cluster = None
    if args.scheduler is not None:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(
            n_workers=min(workers, len(runs)),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        client = Client(cluster)
    try:
        futures = [
            client.submit(_process_one, o, key=f"wallguard-process-{o.out.name}", pure=False)
            for o in runs
        ]
        return {str(o.source[0]): f.result() for o, f in zip(runs, futures, strict=True)}
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run(args: argparse.Namespace) -> int:
    if getattr(args, "each", False):
        summaries = process_each(args)
        for source, summary in summaries.items():
            frames = summary.get("frames")
            print(f"{source}: {frames} frames -> {args.out / Path(source).name}")
        return 0
    summary, paths = process(args)
    print(
        json.dumps({k: v for k, v in summary.items() if k != "latency_ms"}, indent=2, default=str)
    )
    shown = ", ".join(str(p) for p in paths.values())
    print(f"wrote {shown}" + (f" and {args.rerun}" if args.rerun else ""), file=sys.stderr)
    return 0


def process(args: argparse.Namespace, reader: Any = None) -> tuple[dict[str, Any], dict[str, Path]]:
    """The whole run: check the options, open the output folder and the recording (or
    use ``reader``), wire the loop, drive every frame through it with checkpoints, and
    publish the files; returns the summary and the files' paths."""
    check_options(args)
    prepared = prepare(args, reader)
    started = time.perf_counter()
    wired: Wired | None = None
    try:
        wired = wire_loop(args, prepared)
        drive(args, prepared, wired)
        summary = finish_run(args, prepared, wired, time.perf_counter() - started)
        paths = prepared.outputs.finish(
            summary, rerun_target=args.rerun, recording_id=prepared.recording_id
        )
    except BaseException:
        # leave .partial as it is (the last checkpoint stays valid) and close what is open
        if wired is not None and wired.logger is not None:
            wired.logger.flush()
        prepared.outputs.close()
        raise
    finally:
        prepared.reader.close()
    return summary, paths


def check_options(args: argparse.Namespace) -> None:
    """Refuse option values the run cannot use, before anything is opened."""
    from wallguard.outputs import OutputError

    if args.limit is not None:
        check_integer("--limit (frames)", args.limit, low=1, error=OutputError)
    check_integer("--checkpoint-every (frames)", args.checkpoint_every, low=1, error=OutputError)


def recording_id_for(args: argparse.Namespace) -> str:
    """A new rerun recording id, or the interrupted run's (a resumed run keeps its id,
    so the parts merge into one recording)."""
    from wallguard.outputs import PARTIAL

    recording_id = str(uuid.uuid4())
    run_file = args.out / PARTIAL / "run.json"
    if args.resume and run_file.exists():
        try:
            recording_id = json.loads(run_file.read_text(encoding="utf-8")).get(
                "recording_id", recording_id
            )
        except (json.JSONDecodeError, UnicodeDecodeError):
            pass  # RunOutputs reports the broken file
    return recording_id


def prepare(args: argparse.Namespace, reader: Any = None) -> Prepared:
    """The model, the output folder (new, resumed or to be replaced), the perception
    parameters, and the recording with its first frame."""
    from wallguard.commands.sim import resolve_model
    from wallguard.outputs import OutputError, RunOutputs

    params = resolve_model(args, "paper-exp2")
    recording_id = recording_id_for(args)
    outputs = RunOutputs(
        args.out,
        _identity(args, params, recording_id),
        len(params.layers),
        resume=args.resume,
        overwrite=args.overwrite,
    )
    perception_params = None
    if args.perception_params is not None:
        from perception.params import PerceptionParams

        perception_params = PerceptionParams.load(args.perception_params)
    source_name = " ".join(args.source)
    reader = open_recording(args) if reader is None else reader
    try:
        rest = iter(reader)
        # the first frame tells whether the recording carries poses (for --nominal
        # recorded), and carries the sensor description (an image reader guesses it)
        first = next(rest, None)
        if first is None:
            message = f"{source_name}: no frames to process"
            raise OutputError(message)
    except BaseException:
        outputs.close()
        reader.close()
        raise
    return Prepared(
        params, recording_id, outputs, perception_params, reader, first, rest, source_name
    )


def choose_operator(
    args: argparse.Namespace, robot: Any, has_poses: bool, source: str
) -> tuple[str, Any]:
    """``--nominal`` (default: the recording's own motion where it has poses) and its
    operator."""
    from wallguard.outputs import OutputError
    from wallguard.runtime.operators import operator_from_spec
    from wallguard.runtime.robot_backends import RecordedVelocityOperator

    nominal = args.nominal or ("recorded" if has_poses else "forward:0.2")
    if nominal != "recorded":
        return nominal, operator_from_spec(nominal)
    if not has_poses:
        message = f"--nominal recorded: {source} carries no robot or camera poses"
        raise OutputError(message)
    return nominal, RecordedVelocityOperator(robot)


def choose_perceiver(
    args: argparse.Namespace, reader: Any, sensor: Any, params: Any, footprint: Any = None
) -> Any:
    """``--perception``: the ground truth, one pipeline, or one per sensor merged; the
    guard's points are ranged from ``footprint`` (the run's profile's)."""
    from wallguard.runtime.perceivers import MultiSensorPerceiver, PipelinePerceiver, TruthPerceiver

    if args.perception == "truth":
        return TruthPerceiver()
    if len(getattr(reader, "sensors", {})) > 1:
        return MultiSensorPerceiver(params, footprint=footprint)  # e.g. front and rear scanners
    return PipelinePerceiver.for_sensor(sensor, params, footprint=footprint)


def wire_loop(args: argparse.Namespace, prepared: Prepared) -> Wired:
    """The loop (perception -> model -> the recorded robot), writing into the output
    files and, with ``--rerun``, a recording; restored from the checkpoint on
    ``--resume``."""
    from wallguard import rerun_log
    from wallguard.commands.sim import resolve_run_profile
    from wallguard.runtime.guarding import guarding_for
    from wallguard.runtime.loop import Loop, LoopParams
    from wallguard.runtime.multisensor import seen_sectors
    from wallguard.runtime.robot_backends import RecordedRobot

    robot = RecordedRobot()
    has_poses = robot.observe(prepared.first)
    nominal, operator = choose_operator(args, robot, has_poses, prepared.source_name)
    profile = resolve_run_profile(args)
    perceiver = choose_perceiver(
        args,
        prepared.reader,
        prepared.first.sensor,
        prepared.perception_params,
        footprint=profile.footprint,
    )
    outputs = prepared.outputs
    # the robot profile: the command clipped to it, the footprint, the safety layer
    guarding = guarding_for(profile, speed_limit=args.speed_limit, wheel_base=0.235)
    sensors = getattr(prepared.reader, "sensors", None) or {}
    known = list(sensors.values()) if isinstance(sensors, dict) else []
    settings = guarding.loop_settings(LoopParams(speed_limit=args.speed_limit))
    loop = Loop(
        perceiver,
        prepared.params,
        operator,
        robot,
        settings=settings,
        sinks=[outputs],
        seen_sectors=seen_sectors(known or [prepared.first.sensor]),
        **guarding.loop_arguments(),
    )
    wired = Wired(loop, robot, nominal, has_poses)
    if args.rerun is not None:
        wired.recording = rerun_log.to_file(outputs.rerun_part(), prepared.recording_id)
        wired.logger = rerun_log.RerunLogger(
            wired.recording,
            prepared.params,
            settings=rerun_log.RerunSettings(depth_every=args.rerun_every),
        )
        loop.sinks.append(wired.logger)
    state = outputs.loop_state()
    if state is not None:
        loop.restore(state["loop"])
        if wired.logger is not None and state.get("trajectory") is not None:
            wired.logger.restore_trajectory(state["trajectory"])
    wired.robot = loop.robot  # the restored RecordedRobot
    return wired


def frames_to_do(
    args: argparse.Namespace, prepared: Prepared, done: int
) -> tuple[Iterator[Any], int | None]:
    """The frames still to process (after the ``done`` ones of earlier sessions, at most
    ``--limit`` in all) and the run's total where known."""
    try:
        total: int | None = len(prepared.reader)
    except TypeError:
        total = None
    if args.limit is not None:
        total = min(total, args.limit) if total is not None else args.limit
    stream: Iterator[Any] = _chain_first(prepared.first, prepared.rest)
    if done:
        stream = islice(stream, done, None)  # frames written by earlier sessions
    if total is not None:
        stream = islice(stream, max(0, total - done))
    return stream, total


def drive(args: argparse.Namespace, prepared: Prepared, wired: Wired) -> int:
    """Every remaining frame through the loop, a checkpoint every ``--checkpoint-every``
    frames or :data:`CHECKPOINT_SECONDS`, and one at the end; returns the frames done."""
    from tqdm import tqdm

    outputs = prepared.outputs
    done = outputs.frames_done
    stream, total = frames_to_do(args, prepared, done)
    last_checkpoint = time.perf_counter()
    since = 0
    with tqdm(
        total=total, initial=done, unit=" frames", dynamic_ncols=True, disable=None, file=sys.stderr
    ) as bar:
        for frame in stream:
            wired.robot.observe(frame)
            wired.loop.tick(frame)
            done += 1
            since += 1
            bar.update(1)
            now = time.perf_counter()
            if since >= args.checkpoint_every or now - last_checkpoint >= CHECKPOINT_SECONDS:
                outputs.save_checkpoint(done, _checkpoint(wired), rerun=wired.recording)
                last_checkpoint = now
                since = 0
    outputs.save_checkpoint(done, _checkpoint(wired), rerun=wired.recording)
    return done


def finish_run(
    args: argparse.Namespace, prepared: Prepared, wired: Wired, wall_time: float
) -> dict[str, Any]:
    """Close the recording and the files; the run's summary (without ``complete``)."""
    from wallguard.commands.sim import resolve_run_profile
    from wallguard.outputs import summarise_files

    if wired.logger is not None:
        wired.logger.close()
        wired.logger = None
    outputs = prepared.outputs
    outputs.close()
    reader = prepared.reader
    sensor = prepared.first.sensor
    skipped = getattr(reader, "skipped", [])
    summary: dict[str, Any] = {
        "source": prepared.source_name,
        "reader": getattr(reader, "kind", type(reader).__name__),
        "sensor": ", ".join(getattr(reader, "sensors", {})) or sensor.name or sensor.kind,
        "params": prepared.params.name,
        "profile": resolve_run_profile(args).name,
        "perception": args.perception,
        "nominal": wired.nominal,
        "robot_poses": "recorded" if wired.has_poses else "fixed at the origin",
        "sessions": outputs.sessions,
        "skipped_frames": len(skipped),
        "skipped": [str(s) for s in skipped[:20]],
        "wall_time_s": wall_time,
    }
    summary.update(summarise_files(outputs.partial, len(prepared.params.layers)))
    return summary


def _chain_first(first: Any, rest: Any) -> Any:
    yield first
    yield from rest


def _checkpoint(wired: Wired) -> dict[str, Any]:
    return {
        "loop": wired.loop.checkpoint(),
        "trajectory": wired.logger.trajectory_state() if wired.logger is not None else None,
    }
