"""``wallguard bench datasets``: render time per depth frame and TUM frame read time.

Renders a scene (default ``office``) with a sensor preset (default ``kinect``,
640x480) along the scene's straight path and times, per frame: the exact ray cast
(depth + labels), Open3D's bare ``cast_rays`` of the same rays, the cast with incidence
cosines, the noise model, the ground truth, and a 2-D scan. Then writes the noisy frames
as a TUM sequence in a temporary folder and times reading it back frame by frame
(``datasets.tum.TumSequence``), each frame paired with the PNG decode alone, so the share
of decoding shows (median of the per-frame ratios). Medians (p50), p95 and minima, ms.
A benchmark, never a timed test: the machine is shared, so expect some spread.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.files import write_json_atomic


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "datasets",
        help="render time per depth frame and TUM sequence read time (medians)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--scene", default="office", help="scene rendered (default: office)")
    parser.add_argument("--sensor", default="kinect", help="depth sensor preset (default: kinect)")
    parser.add_argument("--frames", type=int, default=60, help="timed frames (default 60)")
    parser.add_argument("--warmup", type=int, default=5, help="untimed frames first (default 5)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {
        "p50_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "min_ms": float(a.min()),
        "n": len(a),
    }


def run(args: argparse.Namespace) -> int:
    import cv2

    from datasets.errors import RenderError
    from datasets.render import SceneRenderer
    from datasets.scene import load_scene
    from datasets.sensor_models import load_preset
    from datasets.synthetic import write_sequence
    from datasets.trajectory import resample, straight_trajectory
    from datasets.truth import GroundTruth
    from datasets.tum import TumSequence

    if args.frames < 1 or args.warmup < 0:
        message = f"--frames must be >= 1 and --warmup >= 0, got {args.frames} and {args.warmup}"
        raise RenderError(message)
    scene = load_scene(args.scene)
    preset = load_preset(args.sensor)
    sensor = preset.sensor
    if sensor.kind != "depth" or sensor.intrinsics is None:
        message = f"--sensor {args.sensor!r} is not a depth camera"
        raise RenderError(message)
    path = straight_trajectory(scene, fps=30.0)
    total = args.frames + args.warmup
    states = resample(path, np.linspace(path[0].t, path[-1].t, total))
    renderer = SceneRenderer(scene)
    truth = GroundTruth(scene)
    rng = np.random.default_rng(0)
    scan = load_preset("hokuyo-urg04lx").sensor
    timings: dict[str, list[float]] = {
        k: [] for k in ("render", "cast_rays", "render_incidence", "noise", "truth", "scan")
    }
    raycaster = renderer.raycasting_scene()
    for i, state in enumerate(states):
        t0 = time.perf_counter()
        exact = renderer.depth(sensor, state, incidence=False)
        t1 = time.perf_counter()
        with_cos = renderer.depth(sensor, state, incidence=True)
        t2 = time.perf_counter()
        preset.noise.apply(with_cos.depth, sensor, rng, with_cos.incidence_cos)  # type: ignore[arg-type, call-arg]
        t3 = time.perf_counter()
        truth.frame(state, i, exact.labels)
        t4 = time.perf_counter()
        renderer.scan(scan, state)
        t5 = time.perf_counter()
        rays = _rays(sensor, state)
        t6 = time.perf_counter()
        raycaster.cast_rays(rays)
        t7 = time.perf_counter()
        if i >= args.warmup:
            timings["render"].append(t1 - t0)
            timings["render_incidence"].append(t2 - t1)
            timings["noise"].append(t3 - t2)
            timings["truth"].append(t4 - t3)
            timings["scan"].append(t5 - t4)
            timings["cast_rays"].append(t7 - t6)
    read: list[float] = []
    decode: list[float] = []
    with tempfile.TemporaryDirectory(prefix="wallguard-bench-") as tmp:
        sequence = Path(tmp) / "seq"
        write_sequence(sequence, scene, preset, states, seed=0)
        files = sorted((sequence / "depth").glob("*.png"))
        blobs = [f.read_bytes() for f in files]
        with TumSequence(sequence) as frames:
            iterator = iter(frames)
            for blob in blobs:  # paired samples: decode alone, then the reader's next frame
                t0 = time.perf_counter()
                cv2.imdecode(np.frombuffer(blob, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
                t1 = time.perf_counter()
                next(iterator)
                t2 = time.perf_counter()
                decode.append(t1 - t0)
                read.append(t2 - t1)
        png_bytes = float(np.mean([len(b) for b in blobs]))
    figures: dict[str, Any] = {name: _stats(values) for name, values in timings.items()}
    figures["tum_read"] = _stats(read)
    figures["png_decode"] = _stats(decode)
    figures["decode_share_of_read"] = float(np.median(np.asarray(decode) / np.asarray(read)))
    figures["render_over_cast_rays"] = figures["render"]["p50_ms"] / figures["cast_rays"]["p50_ms"]
    intr = sensor.intrinsics
    figures["setup"] = {
        "scene": scene.name,
        "sensor": sensor.name,
        "resolution": f"{intr.width}x{intr.height}",
        "frames": args.frames,
        "mean_png_bytes": png_bytes,
        "cpus": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }
    rows = [
        ("render depth + labels (exact)", "render"),
        ("  of which Open3D cast_rays alone", "cast_rays"),
        ("render + incidence cosines", "render_incidence"),
        ("noise model", "noise"),
        ("ground truth (fcl)", "truth"),
        (f"scan ({scan.scan.n_beams if scan.scan else 0} beams)", "scan"),
        ("TUM frame read (file + checks + decode)", "tum_read"),
        ("PNG decode alone", "png_decode"),
    ]
    print(
        f"wallguard bench datasets: {scene.name}, {sensor.name} {intr.width}x{intr.height}, "
        f"{args.frames} frames, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} "
        "(shared machine: expect spread)"
    )
    print(f"{'step':44s} {'p50 ms':>8s} {'p95 ms':>8s} {'min ms':>8s}")
    for label, key in rows:
        f = figures[key]
        print(f"{label:44s} {f['p50_ms']:8.2f} {f['p95_ms']:8.2f} {f['min_ms']:8.2f}")
    print(
        f"render / bare cast_rays = {figures['render_over_cast_rays']:.2f}; "
        f"PNG decode is {100 * figures['decode_share_of_read']:.0f} % of a TUM frame read "
        f"(mean PNG {png_bytes / 1024:.0f} KiB)"
    )
    if args.json is not None:
        write_json_atomic(args.json, figures)
    return 0


def _rays(sensor: Any, state: Any) -> Any:
    """The renderer's camera rays at ``state`` (to time ``cast_rays`` alone)."""
    import open3d as o3d

    from datasets.render import optical2world

    intr = sensor.intrinsics
    k = np.array([[intr.fx, 0.0, intr.cx + 0.5], [0.0, intr.fy, intr.cy + 0.5], [0.0, 0.0, 1.0]])
    world2cam = np.linalg.inv(optical2world(sensor, state))
    tensor: Any = o3d.core.Tensor
    return o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        tensor(k), tensor(world2cam), intr.width, intr.height
    )
