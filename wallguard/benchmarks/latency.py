"""``wallguard bench latency``: perception-to-force latency of the loop, per stage and per
resolution, with Open3D's reference pipeline in the same run, and how many frames and
milliseconds pass from an obstacle appearing to the first change of the command.

For each resolution (320x240, 640x480, 1280x720 by default) depth frames are rendered
beforehand (the perception benchmark's room, ``wallguard.benchmarks.perception``: a
floor and six obstacles, Kinect-like noise; or with ``--scene NAME`` a drive through a
shipped scene by ``wallguard.runtime.frame_sources.SceneCamera``), then fed through the
loop (``wallguard.runtime.loop.Loop``: perception -> impedance model -> tracker -> a
simulated robot), each frame stamped as it arrives. Reported: p50, p95, p99 and max, in
milliseconds, of ``perception_to_force`` (arrival -> force) and of every stage. The
Open3D reference (``wallguard.benchmarks.perception.Open3DReference`` with
``segment_plane``) runs on the same frames, followed by the same model step, so its
perception-to-force is comparable; ``same_obstacles`` says whether both found the same
obstacles in every timed frame (the room: both exactly the room's six, as the
perception benchmark checks; a scene: the same obstacles within :data:`COMPARE_RANGE`,
nearest points paired within two voxels plus three noise sigmas).

Appears -> command: the room without an obstacle for :data:`SETTLE_FRAMES` frames, then
with a cylinder 0.5 m ahead (inside the outer wall of the exp-2 model) from frame
``appears_at`` on, through the same loop; reported are the frames from that frame to
the first one whose command differs from the settled one (0: that very frame), and the
milliseconds: those frame periods plus that frame's arrival-to-command latency.

Writes a histogram PNG beside ``--json FILE`` (or into ``--out DIR``, or at ``--png``)
and, with ``--json FILE``, the figures. A benchmark, never a timed test: the machine is
shared.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.files import write_json_atomic

DEFAULT_RESOLUTIONS = ("320x240", "640x480", "1280x720")
HISTOGRAM = "latency_histogram.png"
#: Frames of the room without the new obstacle before it appears (the command settles).
SETTLE_FRAMES = 20
#: Frames with it (the reaction must come within these).
REACT_FRAMES = 15
#: A command change smaller than this (m/s, either axis) is no change.
COMMAND_EPSILON = 1e-6
#: Scenes: obstacles are compared within this distance of the robot, metres (farther,
#: depth noise and the support filters decide what either pipeline keeps).
COMPARE_RANGE = 3.0


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "latency",
        help="perception-to-force latency per stage at three resolutions, vs Open3D",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.add_argument(
        "--out",
        type=Path,
        help=f"folder for {HISTOGRAM} (default: beside --json; none without either)",
    )
    parser.add_argument("--png", type=Path, help="histogram image path (overrides --out)")
    parser.add_argument(
        "--scene",
        help="drive through this shipped scene or scene file instead of the perception "
        "benchmark's room (default: the room)",
    )
    parser.add_argument(
        "--camera", default="realsense-d435", help="camera preset (default: realsense-d435)"
    )
    parser.add_argument(
        "--params", default="paper-exp2", help="impedance parameters (default: paper-exp2)"
    )
    parser.add_argument(
        "--frames", type=int, default=200, help="timed frames per resolution (default 200)"
    )
    parser.add_argument("--warmup", type=int, default=10, help="untimed frames first (default 10)")
    parser.add_argument(
        "--resolutions",
        nargs="+",
        default=list(DEFAULT_RESOLUTIONS),
        help="WIDTHxHEIGHT list (default: 320x240 640x480 1280x720)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads of perception's compiled passes (default 1, as bench perception: "
        "predictable on a shared machine; 0 = all cores)",
    )
    parser.add_argument("--no-reference", action="store_true", help="skip the Open3D reference")
    parser.set_defaults(handler=run)


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x480"`` -> (640, 480)."""
    from wallguard.outputs import OutputError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        w = h = 0
    if w <= 0 or h <= 0:
        message = f"--resolutions: {text!r} is not WIDTHxHEIGHT with positive integers"
        raise OutputError(message)
    return w, h


def room_frames(
    width: int, height: int, n: int, seed: int = 0, room: Any = None, start: int = 0
) -> list[Any]:
    """``n`` frames of the perception benchmark's room (a floor and six obstacles, Kinect
    noise; ``wallguard.benchmarks.perception``; or the obstacles ``room``) at ``width`` x
    ``height``, 30 fps from frame ``start``, the same horizontal field of view at every
    resolution."""
    from interfaces.frames import DepthFrame
    from wallguard.benchmarks.perception import ROOM, render_room, room_sensor

    focal = 525.0 * width / 640.0
    sensor = room_sensor(width, height, focal)
    obstacles = ROOM if room is None else room
    images = render_room(sensor, min(n, 8), seed=seed, room=obstacles)  # a few, cycled
    return [
        DepthFrame(timestamp=k / 30.0, depth=images[k % len(images)], sensor=sensor, index=k)
        for k in range(start, start + n)
    ]


def scene_frames(
    scene: Any, camera: str, width: int, height: int, n: int, seed: int = 0
) -> list[Any]:
    """``n`` noisy depth frames of ``scene`` along its start heading at 0.3 m/s, 30 fps."""
    from wallguard.runtime.frame_sources import SceneCamera

    cam = SceneCamera(scene, camera, width=width, height=height, noise=True, seed=seed)
    r = scene.robot
    frames = []
    for k in range(n):
        t = k / 30.0
        d = 0.3 * t
        pose = (r.x + d * math.cos(r.theta), r.y + d * math.sin(r.theta), r.theta)
        frames.append(cam.frame(pose, t, k))
    return frames


def _loop(sensor: Any, params: Any, threads: int) -> tuple[Any, Any]:
    """The loop of the benchmark (perception -> model -> tracker -> a recorded robot at
    the origin, the operator asking 0.3 m/s forward) and its robot."""
    from perception.params import PerceptionParams
    from wallguard.runtime.loop import Loop, LoopParams
    from wallguard.runtime.operators import ConstantOperator
    from wallguard.runtime.perceivers import PipelinePerceiver
    from wallguard.runtime.robot_backends import RecordedRobot

    perceiver = PipelinePerceiver.for_sensor(sensor, PerceptionParams(threads=threads))
    perceiver.warm_up()
    robot = RecordedRobot()
    loop = Loop(
        perceiver, params, ConstantOperator((0.3, 0.0), frame="base"), robot, settings=LoopParams()
    )
    return loop, robot


def time_loop(frames: list[Any], params: Any, warmup: int, threads: int = 1) -> dict[str, Any]:
    """Run the frames through the loop; the latency percentiles of the timed frames and
    the nearest point of each obstacle the model was given (``nearest``, per frame)."""
    from wallguard.runtime import stamps as latency

    loop, robot = _loop(frames[0].sensor, params, threads)
    times = []
    obstacles = []
    nearest = []
    for k, frame in enumerate(frames):
        robot.observe(frame)
        arrival = time.monotonic()
        tick = loop.tick(frame, arrival)
        if k >= warmup:
            times.append(tick.times)
            obstacles.append(len(tick.obstacles))
            nearest.append([np.asarray(o.nearest, dtype=np.float64) for o in tick.obstacles])
    table = latency.duration_table(times)
    return {
        "frames": len(times),
        "obstacles_per_frame": float(np.mean(obstacles)) if obstacles else 0.0,
        "latency_ms": {name: latency.percentiles(values) for name, values in table.items()},
        "samples_ms": table["perception_to_force"],
        "nearest": nearest,
    }


def time_reference(frames: list[Any], params: Any, warmup: int) -> dict[str, Any]:
    """Open3D's reference pipeline (``wallguard.benchmarks.perception.Open3DReference``,
    floor by ``segment_plane``) on the same frames, then the same model step: its
    perception-to-force, and its nearest points per frame (``nearest``)."""
    from avoidance import ImpedanceController
    from wallguard.benchmarks.perception import Open3DReference
    from wallguard.runtime import stamps as latency

    reference = Open3DReference(frames[0].sensor)
    controller = ImpedanceController(params, speed_limit=0.5)
    samples, perception_ms, obstacles, found = [], [], [], []
    nominal = np.array([0.3, 0.0])
    for k, frame in enumerate(frames):
        arrival = time.monotonic()
        nearest_list, _ = reference(frame.depth)
        perceived = time.monotonic()
        nearest = np.array(nearest_list, dtype=np.float64).reshape(-1, 2)
        controller.step(np.zeros(2), nearest, nominal, 1.0 / 30.0)
        done = time.monotonic()
        if k >= warmup:
            samples.append((done - arrival) * 1e3)
            perception_ms.append((perceived - arrival) * 1e3)
            obstacles.append(len(nearest_list))
            found.append(list(nearest))
    return {
        "frames": len(samples),
        "obstacles_per_frame": float(np.mean(obstacles)) if obstacles else 0.0,
        "latency_ms": {
            "perception": latency.percentiles(perception_ms),
            "perception_to_force": latency.percentiles(samples),
        },
        "samples_ms": np.asarray(samples),
        "nearest": found,
    }


def same_nearest(a: list[Any], b: list[Any], reach: float = COMPARE_RANGE) -> bool:
    """Whether two frames' obstacle lists are the same obstacles within ``reach`` metres
    of the robot: as many there, and paired (least total distance) within two voxels plus
    three noise sigmas at their distance."""
    from scipy.optimize import linear_sum_assignment

    from wallguard.benchmarks.perception import VOXEL, kinect_sigma

    a = [p for p in a if float(np.linalg.norm(p)) <= reach]
    b = [p for p in b if float(np.linalg.norm(p)) <= reach]
    if len(a) != len(b):
        return False
    if not a:
        return True
    pa = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    pb = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    cost = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    tolerance = [2 * VOXEL + 3 * kinect_sigma(float(np.linalg.norm(p))) for p in pa[rows]]
    return bool(np.all(cost[rows, cols] <= np.array(tolerance)))


def compare_obstacles(
    ours: dict[str, Any], reference: dict[str, Any], room: bool
) -> dict[str, Any]:
    """``same_obstacles`` of the two runs over the timed frames (see the module
    docstring) and in how many frames each check held."""
    from wallguard.benchmarks.perception import matches_truth

    if room:
        ours_ok = [matches_truth(n) for n in ours["nearest"]]
        ref_ok = [matches_truth(n) for n in reference["nearest"]]
        same = [x and y for x, y in zip(ours_ok, ref_ok)]
        out: dict[str, Any] = {
            "check": "both found exactly the room's obstacles",
            "ours_found_all": all(ours_ok),
            "reference_found_all": all(ref_ok),
        }
    else:
        same = [same_nearest(x, y) for x, y in zip(ours["nearest"], reference["nearest"])]
        out = {
            "check": f"the same obstacles within {COMPARE_RANGE:g} m, nearest points paired",
        }
    out.update({"same_obstacles": all(same), "same_frames": int(sum(same)), "frames": len(same)})
    return out


def appears_to_command(width: int, height: int, params: Any, threads: int = 1) -> dict[str, Any]:
    """Frames and milliseconds from an obstacle appearing to the first change of the
    command, through the loop (see the module docstring)."""
    from wallguard.benchmarks.perception import ROOM, RoomObstacle

    newcomer = RoomObstacle("cylinder", (0.6, 0.0), 0.7, radius=0.1)
    before = room_frames(width, height, SETTLE_FRAMES, seed=1)
    after = room_frames(
        width, height, REACT_FRAMES, seed=2, room=(*ROOM, newcomer), start=SETTLE_FRAMES
    )
    loop, robot = _loop(before[0].sensor, params, threads)
    ticks = []
    for frame in [*before, *after]:
        robot.observe(frame)
        ticks.append(loop.tick(frame, time.monotonic()))
    settled = ticks[SETTLE_FRAMES - 1].velocity
    drift = max(
        float(np.max(np.abs(t.velocity - settled)))
        for t in ticks[SETTLE_FRAMES // 2 : SETTLE_FRAMES]
    )
    period = 1.0 / 30.0
    out: dict[str, Any] = {
        "appears_at_frame": SETTLE_FRAMES,
        "obstacle": "cylinder r = 0.1 m, nearest point 0.5 m ahead (inside the 0.6 m outer wall)",
        "frame_period_ms": period * 1e3,
        "settled": drift <= COMMAND_EPSILON,
        "frames": None,
        "ms": None,
    }
    for k in range(SETTLE_FRAMES, len(ticks)):
        if float(np.max(np.abs(ticks[k].velocity - settled))) > COMMAND_EPSILON:
            lag = k - SETTLE_FRAMES
            own = ticks[k].times.durations_ms()["arrival_to_command"]
            out.update(
                {
                    "frames": lag,
                    "ms": lag * period * 1e3 + own,
                    "reacting_frame_arrival_to_command_ms": own,
                    "command_before": [float(v) for v in settled],
                    "command_after": [float(v) for v in ticks[k].velocity],
                    "confirmed_obstacles_when_reacting": len(ticks[k].obstacles),
                }
            )
            break
    return out


def histogram(results: dict[str, Any], path: Path) -> None:
    """Perception-to-force histograms, one panel per resolution, ours vs Open3D (log x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, axes = plt.subplots(len(names), 1, figsize=(7.0, 2.2 * len(names) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        entry = results[name]
        ours = np.asarray(entry["ours"]["samples_ms"])
        ref = entry.get("open3d_reference")
        ref_samples = np.asarray(ref["samples_ms"]) if ref is not None else np.zeros(0)
        all_samples = np.concatenate([ours, ref_samples]) if ref_samples.size else ours
        lo = max(1e-3, float(all_samples.min()) * 0.8)
        hi = float(all_samples.max()) * 1.25
        bins = np.geomspace(lo, hi, 60)
        ax.hist(ours, bins=bins, alpha=0.75, label=f"WallGuard (p50 {np.median(ours):.2f} ms)")
        if ref_samples.size:
            ax.hist(
                ref_samples,
                bins=bins,
                alpha=0.6,
                label=f"Open3D reference (p50 {np.median(ref_samples):.1f} ms)",
            )
        ax.set_xscale("log")
        ax.set_ylabel("frames")
        ax.set_title(f"{name}: frame arrival -> virtual force", fontsize=10)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("latency (ms, log scale)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def histogram_path(args: argparse.Namespace) -> Path | None:
    """Where the histogram goes: ``--png``, else into ``--out``, else beside ``--json``,
    else nowhere (never the current directory by default)."""
    if args.png is not None:
        return Path(args.png)
    if args.out is not None:
        return Path(args.out) / HISTOGRAM
    if args.json is not None:
        return Path(args.json).parent / HISTOGRAM
    return None


def run(args: argparse.Namespace) -> int:
    from avoidance import resolve_params
    from datasets.scene import load_scene
    from wallguard.outputs import OutputError

    if args.frames <= 0 or args.warmup < 0 or args.threads < 0:
        message = (
            f"--frames must be > 0, --warmup and --threads >= 0, got {args.frames!r}, "
            f"{args.warmup!r} and {args.threads!r}"
        )
        raise OutputError(message)
    resolutions = [parse_resolution(r) for r in args.resolutions]
    png = histogram_path(args)
    load_before = os.getloadavg()[0]
    scene = load_scene(args.scene) if args.scene else None
    params = resolve_params(args.params)
    results: dict[str, Any] = {}
    for width, height in resolutions:
        name = f"{width}x{height}"
        print(
            f"rendering {args.frames + args.warmup} frames at {name} ...",
            file=sys.stderr,
            flush=True,
        )
        n = args.frames + args.warmup
        if scene is None:
            frames = room_frames(width, height, n)
        else:
            frames = scene_frames(scene, args.camera, width, height, n)
        entry: dict[str, Any] = {"ours": time_loop(frames, params, args.warmup, args.threads)}
        if not args.no_reference:
            ref = time_reference(frames, params, args.warmup)
            entry["open3d_reference"] = ref
            ours_p50 = entry["ours"]["latency_ms"]["perception_to_force"]["p50"]
            entry["speedup_p50"] = ref["latency_ms"]["perception_to_force"]["p50"] / ours_p50
            entry["comparison"] = compare_obstacles(entry["ours"], ref, room=scene is None)
            entry["same_obstacles"] = entry["comparison"]["same_obstacles"]
        entry["appears_to_command"] = appears_to_command(width, height, params, args.threads)
        results[name] = entry
    if png is not None:
        histogram(results, png)
    _print_table(results)
    if png is not None:
        print(f"histogram: {png}", file=sys.stderr)
    else:
        print("no histogram written (give --json, --out or --png)", file=sys.stderr)
    load_after = os.getloadavg()[0]
    print(
        f"load average (1 min) {load_before:.2f} before, {load_after:.2f} after, on "
        f"{os.cpu_count()} CPUs: a shared machine's figures spread; compare medians and the ratio",
        file=sys.stderr,
    )
    if args.json is not None:
        out = {
            "benchmark": "latency",
            "scene": args.scene or "perception benchmark room",
            "camera": args.camera if args.scene else "room sensor (Kinect-like noise)",
            "params": args.params,
            "frames": args.frames,
            "threads": args.threads,
            "histogram": str(png) if png is not None else None,
            "machine": {
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "cpus": os.cpu_count(),
                "load_average_1min_before_after": [load_before, load_after],
            },
            "note": "wall-clock on a shared machine: quote medians and ratios",
            "resolutions": {k: _strip_samples(v) for k, v in results.items()},
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.json, out)
    return 0


def _strip_samples(entry: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in entry.items():
        if isinstance(value, dict):
            out[key] = {k: v for k, v in value.items() if k not in ("samples_ms", "nearest")}
        else:
            out[key] = value
    return out


def _print_table(results: dict[str, Any]) -> None:
    from wallguard.runtime import stamps as latency

    rows = ["perception_to_force", *latency.STAGES, "force", "command"]
    for name, entry in results.items():
        ours = entry["ours"]["latency_ms"]
        print(
            f"\n{name}  ({entry['ours']['frames']} frames, {entry['ours']['obstacles_per_frame']:.1f} obstacles/frame)"
        )
        print(f"  {'ms':<22}{'p50':>9}{'p95':>9}{'p99':>9}{'max':>9}")
        for row in rows:
            p = ours[row]
            print(f"  {row:<22}{p['p50']:9.3f}{p['p95']:9.3f}{p['p99']:9.3f}{p['max']:9.3f}")
        ref = entry.get("open3d_reference")
        if ref is not None:
            p = ref["latency_ms"]["perception_to_force"]
            print(
                f"  {'open3d perception_to_force':<22}{p['p50']:9.3f}{p['p95']:9.3f}{p['p99']:9.3f}{p['max']:9.3f}"
            )
            print(f"  speed-up at p50: {entry['speedup_p50']:.1f}x")
            c = entry["comparison"]
            print(
                f"  same obstacles ({c['check']}): {'yes' if c['same_obstacles'] else 'NO'} "
                f"({c['same_frames']} of {c['frames']} frames)"
            )
        a = entry["appears_to_command"]
        if a["frames"] is None:
            print(f"  obstacle appears -> command: no change within {REACT_FRAMES} frames")
        else:
            print(
                f"  obstacle appears -> first change of command: {a['frames']} frames, "
                f"{a['ms']:.1f} ms ({a['frames']} x {a['frame_period_ms']:.1f} ms + "
                f"{a['reacting_frame_arrival_to_command_ms']:.2f} ms that frame's arrival to command)"
            )
