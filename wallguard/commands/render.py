"""``wallguard render SCENE --out SEQDIR``: a synthetic sequence with ground truth.

Renders the scene's floor and obstacles (Open3D ray casting) as a sensor on the robot
sees them along a trajectory, applies the sensor preset's noise model, and writes the
TUM-layout sequence (depth PNGs or scans, ``depth.txt``, ``groundtruth.txt``,
``sensor.toml``, ``obstacles.jsonl``, label PNGs) atomically: the folder appears only
once it is complete.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from wallguard.arguments import MAX_DURATION_S, MAX_FPS, number, output_folder, seed


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "render",
        help="render a synthetic depth (or scan) sequence of a scene, with ground truth",
        description=(
            "Render SCENE (a scene file or a shipped scene's name) as a sensor on the robot "
            "sees it along a trajectory, and write a TUM-layout sequence to --out. Without "
            "--trajectory the robot drives straight from its start toward its goal at its "
            "nominal speed (stopping at the goal or before touching an obstacle)."
        ),
    )
    parser.add_argument(
        "scene", help="scene file (.toml/.json) or shipped scene name (e.g. office)"
    )
    parser.add_argument(
        "--out", required=True, type=output_folder, help="the sequence folder to create"
    )
    parser.add_argument(
        "--sensor",
        default="kinect",
        help=(
            "sensor preset (kinect, realsense-d435, realsense-d455, ideal, hokuyo-urg04lx) "
            "or a sensor TOML file, optionally with a [noise] table (default: kinect)"
        ),
    )
    parser.add_argument(
        "--trajectory",
        type=Path,
        help="CSV with columns t,x,y,theta[,vx,vy,omega,...] (e.g. wallguard sim's trajectory.csv)",
    )
    parser.add_argument(
        "--stationary", action="store_true", help="keep the robot at its start pose"
    )
    parser.add_argument(
        "--fps",
        type=number(0.0, MAX_FPS, low_open=True, unit="frames/s"),
        default=30.0,
        help=f"frames per second, at most {MAX_FPS:g} (default 30)",
    )
    parser.add_argument(
        "--duration",
        type=number(0.0, MAX_DURATION_S, low_open=True, unit="s"),
        help=(
            "seconds to render, at most an hour (default: the trajectory's span, or the "
            "scene's duration; 1 s stationary)"
        ),
    )
    parser.add_argument(
        "--seed", type=seed, default=0, help="seed of the sensor noise, >= 0 (default 0)"
    )
    parser.add_argument("--no-noise", action="store_true", help="exact depth (range limits only)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out folder")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from datasets.errors import RenderError
    from datasets.scene import load_scene
    from datasets.sensor_models import load_preset
    from datasets.synthetic import write_sequence
    from datasets.trajectory import (
        frame_times,
        read_trajectory_csv,
        resample,
        stationary_trajectory,
        straight_trajectory,
    )
    from wallguard.arguments import frame_count

    if args.trajectory is not None and args.stationary:
        message = "give either --trajectory or --stationary, not both"
        raise RenderError(message)
    scene = load_scene(args.scene)
    preset = load_preset(args.sensor)
    if args.no_noise:
        preset = preset.ideal()
    # Every frame count is checked before the first frame is made.
    if args.trajectory is not None:
        states = read_trajectory_csv(args.trajectory)
        start = states[0].t
        end = states[-1].t if args.duration is None else min(states[-1].t, start + args.duration)
        frame_count(end - start, args.fps, f"{args.trajectory}: the trajectory's span")
        trajectory = resample(states, frame_times(start, end, args.fps))
        origin = str(args.trajectory.resolve())
    elif args.stationary:
        frame_count(args.duration or 1.0, args.fps, "--duration")
        trajectory = stationary_trajectory(scene, args.fps, args.duration or 1.0)
        origin = "stationary"
    else:
        where = "--duration" if args.duration is not None else f"{scene.source}: duration"
        frame_count(args.duration or scene.duration, args.fps, where)
        trajectory = straight_trajectory(scene, args.fps, args.duration)
        origin = "straight"
    started = time.perf_counter()
    with tqdm(total=len(trajectory), unit=" frames", disable=None, dynamic_ncols=True) as bar:
        out = write_sequence(
            args.out,
            scene,
            preset,
            trajectory,
            seed=args.seed,
            overwrite=args.force,
            metadata={"trajectory": origin, "fps": args.fps},
            progress=lambda n: bar.update(n - bar.n),
        )
    elapsed = time.perf_counter() - started
    print(
        f"wrote {len(trajectory)} {preset.sensor.kind} frames of {scene.name!r} "
        f"({preset.sensor.name or args.sensor}) to {out} in {elapsed:.1f} s"
    )
    return 0
