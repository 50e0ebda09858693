"""``wallguard perceive INPUT --sensor FILE [--json OUT]``: one frame -> obstacles as JSON.

    wallguard perceive ../shared/data/real/tum_open3d_depth.png --sensor tum.toml
    wallguard perceive scan.pcd --sensor lidar.toml --json obstacles.json

INPUT is a depth image (PNG/TIFF/PGM uint16 raw units, or NPY/TIFF float metres) or a
point cloud (.pcd/.ply). The frame runs through the perception pipeline (tracking
confirms at once: a single frame has no history) and the obstacles, the floor plane and
the stage timings are printed as JSON, or written atomically to ``--json OUT`` with a
short table on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from wallguard.files import write_atomic


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "perceive",
        help="find the obstacles in one depth image or point cloud (JSON)",
        description=(
            "Run one frame (a depth image: PNG/TIFF/PGM/NPY, or a point cloud: PCD/PLY) through "
            "the perception pipeline and print the obstacles, the floor plane and the stage "
            "timings as JSON (or write them to --json OUT). The sensor description file says "
            'what the numbers mean and where the sensor sits; with ground = "auto" the floor '
            "is estimated from the frame."
        ),
    )
    parser.add_argument(
        "input", type=Path, help="depth image (.png/.tif/.tiff/.pgm/.npy) or cloud (.pcd/.ply)"
    )
    parser.add_argument(
        "--sensor", required=True, type=Path, help="sensor description TOML (see the README)"
    )
    parser.add_argument(
        "--json", type=Path, dest="json_out", help="write the JSON here (atomically)"
    )
    parser.add_argument(
        "--params", type=Path, help="perception parameter TOML (default: the built-in defaults)"
    )
    parser.add_argument(
        "--cloud-frame",
        choices=("body", "optical"),
        default="body",
        help="frame of a cloud's points: body (x forward, y left, z up; default) or optical "
        "(z forward, x right, y down)",
    )
    parser.set_defaults(handler=run)


def perceive_file(
    path: Path, sensor_path: Path, params_path: Path | None = None, cloud_frame: str = "body"
) -> dict[str, Any]:
    """The JSON document of one frame file (see the README's ``wallguard perceive``)."""
    from dataclasses import replace

    import numpy as np

    from interfaces.frames import DepthFrame
    from perception.io import load_sensor
    from perception.params import PerceptionParams
    from perception.pipeline import Pipeline

    sensor = load_sensor(sensor_path)
    params = PerceptionParams.load(params_path) if params_path is not None else PerceptionParams()
    # One frame has no history: report tracks at once.
    params = replace(params, tracking=replace(params.tracking, confirm_frames=1))
    frame = _load_frame(path, sensor, sensor_path, cloud_frame)
    # Load (or compile) the kernels on a blank frame first, so that the reported stage
    # timings are those of a running pipeline, not of its start-up.
    warm = Pipeline(sensor, params)
    if isinstance(frame, DepthFrame):
        warm.process(replace(frame, depth=np.zeros_like(frame.depth)))
    else:
        warm.process(replace(frame, points=np.full((1, 3), np.nan)))
    result = Pipeline(sensor, params).process(frame)
    return {
        "input": str(path),
        "sensor": str(sensor_path),
        "obstacles": [
            {
                "id": o.id,
                "nearest": list(o.nearest),
                "centroid": list(o.centroid),
                "extent": list(o.extent),
                "height": o.height,
                "n_points": o.n_points,
            }
            for o in result.obstacles
        ],
        "ground_plane": list(result.ground_plane) if result.ground_plane is not None else None,
        "ground_status": result.ground_status,
        "body2base": result.body2base.tolist(),
        "n_valid": result.n_valid,
        "timings_ms": {k: v * 1e3 for k, v in result.timings.items()},
    }


def _load_frame(path: Path, sensor: Any, sensor_path: Path, cloud_frame: str) -> Any:
    """The frame of one file. Depth images go through the strict readers of
    :mod:`datasets.images` (TIFF and PNG decoding checked, 16-bit PGM); an image whose
    size differs from the sensor's is refused naming both files."""
    from datasets.errors import RecordingError
    from datasets.images import IMAGE_SUFFIXES, read_depth_image
    from interfaces.frames import DepthFrame
    from perception.errors import InputFileError
    from perception.io import load_frame

    if path.suffix.lower() not in IMAGE_SUFFIXES:
        return load_frame(path, sensor, cloud_frame=cloud_frame)  # type: ignore[arg-type]
    if sensor.kind != "depth":
        message = f"{path} is a depth image but {sensor_path} has kind {sensor.kind!r}"
        raise InputFileError(message)
    try:
        depth = read_depth_image(path)
    except RecordingError as exc:
        raise InputFileError(str(exc)) from exc
    intr = sensor.intrinsics
    if intr is not None and depth.shape != (intr.height, intr.width):
        message = (
            f"{path}: the image is {depth.shape[1]}x{depth.shape[0]} pixels (WxH) but "
            f"{sensor_path} [intrinsics] says {intr.width}x{intr.height}"
        )
        raise InputFileError(message)
    return DepthFrame(0.0, depth, sensor, meta={"file": str(path)})


def run(args: argparse.Namespace) -> int:
    doc = perceive_file(args.input, args.sensor, args.params, args.cloud_frame)
    text = json.dumps(doc, indent=2) + "\n"
    if args.json_out is None:
        sys.stdout.write(text)
        return 0
    write_atomic(args.json_out, text)
    obstacles = doc["obstacles"]
    print(
        f"{args.input}: {len(obstacles)} obstacle(s), floor {doc['ground_status']}, "
        f"{doc['timings_ms']['total']:.2f} ms"
    )
    if obstacles:
        print(
            f"{'id':>4} {'nearest x':>10} {'nearest y':>10} {'dist':>7} {'height':>7} {'points':>8}"
        )
        for o in obstacles:
            x, y = o["nearest"]
            print(
                f"{o['id']:>4} {x:>10.3f} {y:>10.3f} {(x * x + y * y) ** 0.5:>7.3f} "
                f"{o['height']:>7.3f} {o['n_points']:>8}"
            )
    print(f"wrote {args.json_out}")
    return 0
