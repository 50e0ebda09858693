"""``wallguard bench hazards``: new obstacles brake at once, noise never does.

Per depth preset (``ideal``, ``kinect``, ``realsense-d435``, ``realsense-d455``), a
corridor 2.4 m wide seen by the preset's camera (its mount, its noise model, plus
``--speckles`` speckle blobs a frame on top of its own), at ``--width`` x 3/4 pixels:

* appears-to-hazard: the pipeline runs on the empty corridor for 5 frames, then a
  pillar (r = 0.15 m, 0.5 m tall) pops into view 0.5, 1, 2 or 3 m ahead; the figure is
  the number of frames until the first hazard (``PerceptionResult.hazards``) within
  0.1 m of the pillar's exact nearest point (1 = the first frame it is seen; target 1),
  and the frames until it is a confirmed obstacle (``tracking.confirm_frames``);
* false hazards: ``--frames`` noisy frames of the empty corridor from a few poses; a
  frame counts when it has a hazard nearer than ``--stop-distance`` (target: none); the
  false drop-off detections of the same frames are counted too;
* cost: perception per frame with the drop-off search and the hazard gate on and off,
  interleaved, on ``wallguard bench perception``'s room at 640 x 480 (p50 wall clock
  and thread CPU time, ms), so the difference is what the two add.

A benchmark, never a timed test: the machine is shared, so compare within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.files import write_json_atomic

DISTANCES = (0.5, 1.0, 2.0, 3.0)
WALLS = [
    {"kind": "box", "center": [4.0, 1.2], "size": [10.0, 0.1], "height": 1.0},
    {"kind": "box", "center": [4.0, -1.2], "size": [10.0, 0.1], "height": 1.0},
]
PILLAR_RADIUS = 0.15
PILLAR_Y = 0.2


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "hazards",
        help="frames from an obstacle appearing to the first hazard; false hazards in noise",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "--frames", type=int, default=1000, help="noisy empty-corridor frames per preset (1000)"
    )
    parser.add_argument("--width", type=int, default=320, help="image width, px (default 320)")
    parser.add_argument(
        "--speckles", type=float, default=2.0, help="extra speckle blobs per frame (default 2)"
    )
    parser.add_argument(
        "--stop-distance",
        type=float,
        default=1.5,
        help="a false hazard counts nearer than this, m (default 1.5)",
    )
    parser.add_argument(
        "--cost-frames", type=int, default=200, help="timed frames of the cost comparison (200)"
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def _corridor(extra: list[dict[str, Any]] | None = None) -> Any:
    from datasets.scene import scene_from_dict

    return scene_from_dict({"robot": {"goal": [8.0, 0.0]}, "obstacles": WALLS + (extra or [])})


def _camera(scene: Any, preset: str, width: int, speckles: float, seed: int) -> Any:
    from datasets.sensor_models import DepthNoise, load_preset
    from wallguard.runtime.frame_sources import SceneCamera

    camera = SceneCamera(scene, preset, width=width, height=width * 3 // 4, seed=seed)
    base = camera.noise if camera.noise is not None else load_preset("ideal").noise
    assert isinstance(base, DepthNoise)  # a depth preset
    camera.noise = dataclasses.replace(base, speckles=base.speckles + speckles)
    return camera


def appears_to_hazard(preset: str, distance: float, width: int, speckles: float) -> dict[str, Any]:
    """Frames from the pillar's first frame to its first hazard and to its confirmation."""
    from perception.pipeline import Pipeline

    centre = np.array([distance + PILLAR_RADIUS, PILLAR_Y])
    exact = centre * (1.0 - PILLAR_RADIUS / float(np.hypot(*centre)))
    pillar = {
        "kind": "circle",
        "center": centre.tolist(),
        "radius": PILLAR_RADIUS,
        "height": 0.5,
    }
    empty = _camera(_corridor(), preset, width, speckles, seed=1)
    full = _camera(_corridor([pillar]), preset, width, speckles, seed=2)
    pipeline = Pipeline(empty.sensor)
    for k in range(5):
        pipeline.process(empty.frame((0.0, 0.0, 0.0), k / 30, k))
    first_hazard = first_obstacle = None
    for n in range(1, 11):
        k = 4 + n
        result = pipeline.process(full.frame((0.0, 0.0, 0.0), k / 30, k))

        def near(points: Any) -> bool:
            return any(np.hypot(*(np.array(o.nearest) - exact)) < 0.1 for o in points)

        if first_hazard is None and (near(result.hazards) or near(result.obstacles)):
            first_hazard = n
        if first_obstacle is None and near(result.obstacles):
            first_obstacle = n
        if first_hazard is not None and first_obstacle is not None:
            break
    return {"distance_m": distance, "hazard_frames": first_hazard, "track_frames": first_obstacle}


def false_hazards(
    preset: str, frames: int, width: int, speckles: float, stop_distance: float
) -> dict[str, Any]:
    """Frames of the empty corridor with a hazard nearer than ``stop_distance``."""
    from perception.pipeline import Pipeline

    camera = _camera(_corridor(), preset, width, speckles, seed=3)
    pipeline = Pipeline(camera.sensor)
    hazard_frames = dropoff_frames = 0
    nearest = math.inf
    for k in range(frames):
        pose = (0.25 * ((k // 100) % 8), 0.0, 0.0)
        result = pipeline.process(camera.frame(pose, k / 30, k))
        d = min((float(np.hypot(*h.nearest)) for h in result.hazards), default=math.inf)
        nearest = min(nearest, d)
        hazard_frames += d < stop_distance
        dropoff_frames += bool(result.dropoff_detections) or bool(result.dropoffs)
    return {
        "frames": frames,
        "false_hazard_frames": hazard_frames,
        "false_dropoff_frames": dropoff_frames,
        "nearest_hazard_m": None if math.isinf(nearest) else nearest,
    }


def added_cost(frames: int) -> dict[str, Any]:
    """Perception per frame with drop-offs and hazards on and off (interleaved blocks)."""
    from perception.dropoffs import DropoffParams
    from perception.hazards import HazardParams
    from perception.params import PerceptionParams
    from wallguard.benchmarks.perception import render_room, room_sensor, time_ours

    sensor = room_sensor(640, 480, 525.0)
    depth = render_room(sensor, 5)
    on = PerceptionParams()
    off = PerceptionParams(
        dropoffs=DropoffParams(enabled=False), hazards=HazardParams(enabled=False)
    )
    runs: dict[str, list[dict[str, Any]]] = {"on": [], "off": []}
    block = max(1, frames // 4)
    for _ in range(4):
        runs["off"].append(time_ours(sensor, off, depth, block))
        runs["on"].append(time_ours(sensor, on, depth, block))
    out: dict[str, Any] = {}
    for key, items in runs.items():
        out[key] = {
            "p50_ms": float(np.median([r["p50_ms"] for r in items])),
            "cpu_p50_ms": float(np.median([r["cpu_p50_ms"] for r in items])),
            "found_all": all(r["found_all"] for r in items),
        }
    out["added_p50_ms"] = out["on"]["p50_ms"] - out["off"]["p50_ms"]
    out["added_cpu_p50_ms"] = out["on"]["cpu_p50_ms"] - out["off"]["cpu_p50_ms"]
    return out


def run(args: argparse.Namespace) -> int:
    from datasets.sensor_models import load_preset, preset_names
    from perception.errors import ParameterError

    if args.frames < 1 or args.width < 32 or args.stop_distance <= 0 or args.cost_frames < 4:
        message = (
            "--frames >= 1, --width >= 32, --stop-distance > 0 and --cost-frames >= 4, got "
            f"{args.frames}, {args.width}, {args.stop_distance}, {args.cost_frames}"
        )
        raise ParameterError(message)
    if not (math.isfinite(args.speckles) and args.speckles >= 0):
        message = f"--speckles must be a finite number >= 0, got {args.speckles!r}"
        raise ParameterError(message)
    presets = [n for n in preset_names() if load_preset(n).sensor.kind == "depth"]
    load_before = os.getloadavg()[0]
    doc: dict[str, Any] = {"presets": {}, "width": args.width, "speckles_added": args.speckles}
    print(
        f"hazards benchmark: corridor 2.4 m wide, {args.width}x{args.width * 3 // 4}, "
        f"+{args.speckles:g} speckles/frame, false = a hazard nearer than {args.stop_distance} m"
    )
    print(
        " preset            appears->hazard frames (0.5/1/2/3 m)  ->track   false hazards  false drop-offs"
    )
    for preset in presets:
        pops = [appears_to_hazard(preset, d, args.width, args.speckles) for d in DISTANCES]
        noise = false_hazards(preset, args.frames, args.width, args.speckles, args.stop_distance)
        doc["presets"][preset] = {"appears": pops, "empty_corridor": noise}
        hz = "/".join(str(p["hazard_frames"]) for p in pops)
        tr = "/".join(str(p["track_frames"]) for p in pops)
        print(
            f" {preset:<17} {hz:<36} {tr:<9} "
            f"{noise['false_hazard_frames']}/{noise['frames']:<12} "
            f"{noise['false_dropoff_frames']}/{noise['frames']}"
        )
    cost = added_cost(args.cost_frames)
    doc["cost_640x480"] = cost
    print(
        "perception per frame, 640x480 room, p50 ms (cpu): "
        f"on {cost['on']['p50_ms']:.3f} ({cost['on']['cpu_p50_ms']:.3f}), "
        f"off {cost['off']['p50_ms']:.3f} ({cost['off']['cpu_p50_ms']:.3f}), "
        f"added {cost['added_p50_ms']:.3f} ({cost['added_cpu_p50_ms']:.3f})"
    )
    doc["machine"] = {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "note": "shared machine: compare within one run",
    }
    print(f"(load average {load_before:.1f} before, {doc['machine']['load_after']:.1f} after)")
    if args.json:
        write_json_atomic(args.json, doc)
        print(f"wrote {args.json}")
    return 0
