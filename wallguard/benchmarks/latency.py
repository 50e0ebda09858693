"""``wallguard bench latency``: perception-to-force latency of the loop, per stage and per
resolution, with Open3D's reference pipeline in the same run.

For each resolution (320x240, 640x480, 1280x720 by default) depth frames are rendered
beforehand (the perception benchmark's room, ``wallguard.benchmarks.perception``; or with
``--scene`` a drive through a scene by ``wallguard.runtime.frame_sources.SceneCamera``), then fed
through the loop
(``wallguard.runtime.loop.Loop``: perception -> impedance model -> tracker -> a simulated robot),
each frame stamped as it arrives. Reported: p50, p95, p99 and max, in milliseconds, of
``perception_to_force`` (arrival -> force) and of every stage. The Open3D reference
(``wallguard.benchmarks.perception``: ``create_from_depth_image``, ``voxel_down_sample``,
``segment_plane``, ``cluster_dbscan``, nearest point per cluster) runs on the same frames,
followed by the same model step, so its perception-to-force is comparable.

Writes a histogram PNG (``--png``, default ``latency_histogram.png``) and, with
``--json FILE``, the figures. A benchmark, never a timed test: the machine is shared.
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


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "latency",
        help="perception-to-force latency per stage at three resolutions, vs Open3D",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.add_argument(
        "--png", type=Path, default=Path("latency_histogram.png"), help="histogram image"
    )
    parser.add_argument("--scene", default="office", help="scene rendered (default: office)")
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


def room_frames(width: int, height: int, n: int, seed: int = 0) -> list[Any]:
    """``n`` frames of the perception benchmark's room (a floor and six obstacles, Kinect
    noise; ``wallguard.benchmarks.perception``) at ``width`` x ``height``, 30 fps, the
    same horizontal field of view at every resolution."""
    from interfaces.frames import DepthFrame
    from wallguard.benchmarks.perception import render_room, room_sensor

    focal = 525.0 * width / 640.0
    sensor = room_sensor(width, height, focal)
    images = render_room(sensor, min(n, 8), seed=seed)  # a few noisy frames, cycled
    return [
        DepthFrame(timestamp=k / 30.0, depth=images[k % len(images)], sensor=sensor, index=k)
        for k in range(n)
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


def time_loop(frames: list[Any], params: Any, warmup: int, threads: int = 1) -> dict[str, Any]:
    """Run the frames through the loop; the latency percentiles of the timed frames."""
    from perception.params import PerceptionParams
    from wallguard.runtime import stamps as latency
    from wallguard.runtime.loop import Loop, LoopParams
    from wallguard.runtime.operators import ConstantOperator
    from wallguard.runtime.perceivers import PipelinePerceiver
    from wallguard.runtime.robot_backends import RecordedRobot

    sensor = frames[0].sensor
    perceiver = PipelinePerceiver.for_sensor(sensor, PerceptionParams(threads=threads))
    perceiver.warm_up()
    robot = RecordedRobot()
    loop = Loop(
        perceiver, params, ConstantOperator((0.3, 0.0), frame="base"), robot, settings=LoopParams()
    )
    times = []
    obstacles = []
    for k, frame in enumerate(frames):
        robot.observe(frame)
        arrival = time.monotonic()
        tick = loop.tick(frame, arrival)
        if k >= warmup:
            times.append(tick.times)
            obstacles.append(len(tick.obstacles))
    table = latency.duration_table(times)
    return {
        "frames": len(times),
        "obstacles_per_frame": float(np.mean(obstacles)) if obstacles else 0.0,
        "latency_ms": {name: latency.percentiles(values) for name, values in table.items()},
        "samples_ms": table["perception_to_force"],
    }


def time_reference(frames: list[Any], params: Any, warmup: int) -> dict[str, Any]:
    """Open3D's reference pipeline (``wallguard.benchmarks.perception.Open3DReference``) on
    the same frames, then the same model step: its perception-to-force."""
    from avoidance import ImpedanceController
    from wallguard.benchmarks.perception import Open3DReference
    from wallguard.runtime import stamps as latency

    reference = Open3DReference(frames[0].sensor)
    controller = ImpedanceController(params, speed_limit=0.5)
    samples, perception_ms, obstacles = [], [], []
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
    return {
        "frames": len(samples),
        "obstacles_per_frame": float(np.mean(obstacles)) if obstacles else 0.0,
        "latency_ms": {
            "perception": latency.percentiles(perception_ms),
            "perception_to_force": latency.percentiles(samples),
        },
        "samples_ms": np.asarray(samples),
    }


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
        results[name] = entry
    histogram(results, args.png)
    _print_table(results)
    print(f"histogram: {args.png}", file=sys.stderr)
    print(
        f"load average (1 min) {load_before:.2f} before, {os.getloadavg()[0]:.2f} after, on {os.cpu_count()} CPUs: "
        "a shared machine's figures spread; compare medians and the ratio",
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
            "machine": {
                "python": sys.version.split()[0],
                "platform": platform.platform(),
                "cpus": os.cpu_count(),
                "load_average_1min_before_after": [load_before, os.getloadavg()[0]],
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
            out[key] = {k: v for k, v in value.items() if k != "samples_ms"}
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
