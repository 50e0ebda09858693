"""``wallguard sim SCENE``: closed-loop simulation of a scene with the impedance model."""

from __future__ import annotations

import argparse
import json
from typing import Any

from wallguard.arguments import MAX_B_E, MAX_FPS, as_text, number, output_folder, resolution, seed


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "sim",
        help="simulate a scene in closed loop",
        description=(
            "Run a scene (TOML/JSON file or shipped scene name) with the impedance model. "
            "Writes trajectory.csv, summary.json and params.json to --out."
        ),
    )
    parser.add_argument(
        "scene", help="scene file, or the name of a shipped scene (e.g. paper_exp1)"
    )
    parser.add_argument("--out", required=True, type=output_folder, help="output folder")
    add_model_arguments(parser)
    add_profile_argument(parser, default_text="the scene's [robot] profile, else create2")
    parser.add_argument(
        "--robot",
        choices=("pointmass", "diffdrive"),
        default="pointmass",
        help="the paper's point mass (default), or a differential drive tracked with eqs. 11-13",
    )
    parser.add_argument(
        "--perception",
        choices=("oracle", "depth"),
        default="oracle",
        help="oracle (default): the scene's exact obstacles; depth: render the camera at every "
        "frame from the robot's pose and feed the perceived obstacles to the model (the summary "
        "then sets both runs side by side)",
    )
    parser.add_argument(
        "--sensor", default="realsense-d435", help="--perception depth: camera preset or file"
    )
    parser.add_argument(
        "--resolution",
        default="320x240",
        type=as_text(resolution),
        help="--perception depth: WIDTHxHEIGHT rendered (8..4096 pixels each)",
    )
    parser.add_argument(
        "--rate",
        type=number(0.0, MAX_FPS, low_open=True, unit="frames/s"),
        default=15.0,
        help="--perception depth: frames per second",
    )
    parser.add_argument(
        "--seed", type=seed, default=0, help="--perception depth: noise seed (>= 0)"
    )
    parser.add_argument(
        "--plots", action="store_true", help="also write path.png and timeseries.png"
    )
    parser.set_defaults(handler=run)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params",
        help="parameter preset (paper-exp1, paper-exp2) or TOML file; default: the scene's",
    )
    parser.add_argument(
        "--be",
        type=number(0.0, MAX_B_E, low_open=True, unit="N s/m"),
        help="override the robot damping B_e [N s/m]",
    )
    parser.add_argument(
        "--layering", choices=("exclusive", "cumulative"), help="override the layering"
    )
    parser.add_argument("--damping", choices=("both", "approach"), help="override the damping mode")


PROFILE_HELP = (
    "robot profile: create2, wheelchair, paper (the model alone, no safety layer) or a "
    "profile TOML file (footprint, limits, safety layer; docs/safety.md)"
)


def add_profile_argument(parser: argparse.ArgumentParser, *, default_text: str) -> None:
    """``--profile NAME|FILE`` (the same on sim, process and live)."""
    parser.add_argument("--profile", help=f"{PROFILE_HELP}; default: {default_text}")


def resolve_run_profile(args: argparse.Namespace, scene: Any = None) -> Any:
    """The run's :class:`~avoidance.safety.RobotProfile`: ``--profile``, else the scene's
    ``[robot] profile``, else create2 (a bad one: ``ProfileError`` naming where it came
    from, exit status 2)."""
    from wallguard.runtime.guarding import resolve_profile

    return resolve_profile(getattr(args, "profile", None), scene)


def resolve_model(args: argparse.Namespace, scene_params: str):
    from dataclasses import replace

    from avoidance import resolve_params

    params = resolve_params(args.params or scene_params)
    if args.be is not None:
        params = params.with_robot_damping(args.be)
    if args.layering:
        params = replace(params, layering=args.layering)
    if args.damping:
        params = replace(params, damping_mode=args.damping)
    return params


def _resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        message = f"--resolution must be WIDTHxHEIGHT (e.g. 320x240), got {text!r}"
        raise SystemExit(f"wallguard sim: error: {message}") from exc
    return width, height


def run(args: argparse.Namespace) -> int:
    from datasets.scene import load_scene
    from wallguard.plots import plot_paths, plot_time_series
    from wallguard.sim import compare_runs, simulate, write_outputs

    scene = load_scene(args.scene)
    params = resolve_model(args, scene.params)
    profile = resolve_run_profile(args, scene)
    oracle = simulate(scene, params, robot=args.robot, profile=profile)
    result = oracle
    if args.perception == "depth":
        from wallguard.runtime.perceivers import depth_obstacle_source

        width, height = _resolution(args.resolution)
        source = depth_obstacle_source(
            scene, args.sensor, width=width, height=height, seed=args.seed, footprint=profile.footprint
        )
        depth = simulate(
            scene,
            params,
            robot=args.robot,
            obstacles=source,
            control_period=1.0 / args.rate,
            profile=profile,
        )
        result = compare_runs(
            depth,
            oracle,
            perception="depth",
            sensor=args.sensor,
            resolution=(width, height),
            rate=args.rate,
        )
    paths = write_outputs(result, args.out)
    if args.plots:
        plot_paths(scene, params, result.trajectory, args.out / "path.png")
        plot_time_series(result.trajectory, args.out / "timeseries.png")
    print(json.dumps(result.summary, indent=2))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0
