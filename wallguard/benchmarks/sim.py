"""``wallguard bench sim``: how fast the closed-loop simulator runs (oracle perception).

Times ``wallguard.sim.simulate`` - the one loop on a virtual clock, the paper's point
mass, exact obstacles, 1 ms model sub-steps in the compiled kernel - on the paper's two
experiments and the shipped cluttered room (13 obstacles), each with the model alone
(the ``paper`` profile) and with a profile's safety layer as guard (``--guard``, default
create2), then its cost against the number of obstacles (1, 4, 16, 64 pillars beside the
path) and against simulated time, both ways.
Each figure is the median of ``--repeats`` runs in CPU seconds of this process (one core;
``time.process_time``, so other load on a shared machine counts less than in wall time,
which is printed too). The figures the speed must not cost are checked alongside: exp 1's
time to goal and clearance, exp 2's stop, and the head-on approach against its linear
ODE (within 2 mm). A benchmark, never a timed test.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

from wallguard.files import write_json_atomic

#: The speed target: simulated seconds per CPU second on one core.
TARGET_REAL_TIME = 100.0


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "sim",
        help="closed-loop simulation speed: x real time, cost per obstacle and simulated second",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (default 3)")
    parser.add_argument(
        "--obstacles",
        default="1,4,16,64",
        help="comma-separated obstacle counts of the scaling runs (default 1,4,16,64)",
    )
    parser.add_argument(
        "--durations",
        default="5,10,20,40",
        help="comma-separated simulated seconds of the scaling runs (default 5,10,20,40)",
    )
    parser.add_argument(
        "--guard",
        default="create2",
        help="safety profile of the run with the velocity guard on (default create2; 'none' skips it)",
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def _counts(text: str, name: str, *, integer: bool) -> list[float]:
    from interfaces.errors import ValidationError
    from interfaces.validation import check_number

    values = [v for v in text.split(",") if v.strip()]
    if not values:
        message = f"{name} must list at least one number, got {text!r}"
        raise ValidationError(message)
    out = []
    for v in values:
        try:
            number = float(v)
        except ValueError as exc:
            message = f"{name} must be numbers separated by commas, got {text!r}"
            raise ValidationError(message) from exc
        out.append(
            check_number(name, number, low=1, high=1000 if integer else 3600, integer=integer)
        )
    return out


def _calibration() -> float:
    """Microseconds of ``sum(range(1000))`` now: how fast this machine runs Python at
    the moment (about 10-15 on an idle desktop core), to read the figures against."""
    samples = []
    for _ in range(200):
        start = time.perf_counter()
        sum(range(1000))
        samples.append(time.perf_counter() - start)
    return statistics.median(samples) * 1e6


def _timed(run: Any, repeats: int) -> tuple[float, float, Any]:
    """Median CPU and wall seconds of ``run()`` over ``repeats`` runs, and the last result."""
    run()  # compiled kernels loaded, caches warm
    cpu, wall = [], []
    result = None
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        result = run()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(cpu), statistics.median(wall), result


def pillar_scene(count: int, duration: float) -> Any:
    """A straight 0.5 m/s drive along y = 0 past ``count`` pillars (0.1 m radius) set in
    two rows 0.45 m either side of the path, every 0.3 m along x from 1 m: the oracle
    computes every pillar's nearest point each frame and the model tests each against its
    outer wall each sub-step; those the robot passes push it (the nearest are in reach of
    the walls from the start)."""
    from interfaces.scene import CircleObstacle, RobotSpec, Scene

    obstacles = tuple(
        CircleObstacle(center=(1.0 + 0.3 * k, 0.45 if k % 2 else -0.45), radius=0.1)
        for k in range(count)
    )
    robot = RobotSpec(mode="constant", velocity=(0.5, 0.0), max_speed=1.0)
    return Scene(
        robot=robot,
        obstacles=obstacles,
        duration=duration,
        dt=0.01,
        params="paper-exp1",
        name=f"pillars-{count}",
    )


def head_on_error() -> float:
    """The largest gap, metres, between the simulated head-on approach into exp 2's stiff
    inner wall (B_e = 2) and its linear ODE M e'' + (B + B_e) e' + K e = B_e v_e."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from avoidance import ImpedanceParams, Layer, RobotImpedance
    from interfaces.scene import PointObstacle, RobotSpec, Scene
    from wallguard.sim import simulate

    layer = Layer(radius=0.4, mass=(16.8, 16.8), damping=(12.6, 12.6), stiffness=(1000.0, 1000.0))
    b_e, v_e, x_obstacle = 2.0, 0.2, 1.5
    params = ImpedanceParams(layers=(layer,), robot=RobotImpedance(damping=(b_e, b_e)))
    scene = Scene(
        robot=RobotSpec(radius=0.05, mode="constant", velocity=(v_e, 0.0), max_speed=5.0),
        obstacles=(PointObstacle(position=(x_obstacle, 0.0)),),
        duration=12.0,
        dt=0.01,
    )
    trajectory = simulate(scene, params, profile="paper").trajectory
    t, x = trajectory[:, 0], trajectory[:, 1]
    t_entry = (x_obstacle - layer.radius) / v_e
    m, b, k = layer.mass[0], layer.damping[0], layer.stiffness[0]

    def rhs(_: float, y: Any) -> list[float]:
        return [y[1], (b_e * v_e - (b + b_e) * y[1] - k * y[0]) / m]

    inside = t >= t_entry
    solution = solve_ivp(
        rhs, (t_entry, t[-1]), [0.0, v_e], t_eval=t[inside], rtol=1e-10, atol=1e-12
    )
    expected = np.zeros_like(t)
    expected[inside] = solution.y[0]
    penetration = np.maximum(x - (x_obstacle - layer.radius), 0.0)
    # the ODE holds from the wall's entry while the obstacle is inside the layer and
    # ahead of the robot centre (as tests/app/test_sim_numerics.py checks it)
    entered = int(np.nonzero(expected > 0)[0][0])
    valid = (expected[entered:] < 0) | (expected[entered:] > layer.radius - 0.05)
    end = entered + int(np.argmax(valid)) if valid.any() else len(t)
    return float(np.abs(penetration[:end] - expected[:end]).max())


def _row(cpu: float, wall: float, result: Any) -> dict[str, Any]:
    s = result.summary
    simulated = float(s["time_s"])
    return {
        "simulated_s": simulated,
        "frames": s["frames"],
        "cpu_s": cpu,
        "wall_s": wall,
        "real_time_factor": simulated / cpu if cpu > 0 else math.inf,
        "real_time_factor_wall": simulated / wall if wall > 0 else math.inf,
        "us_per_frame": cpu / max(s["frames"], 1) * 1e6,
        "control_period_s": s["control_period_s"],
        "model_substep_s": s["model_substep_s"],
        "time_to_goal_s": s["time_to_goal_s"],
        "min_clearance_m": s["min_clearance_m"],
        "stop_time_s": s["stop_time_s"],
    }


def run(args: argparse.Namespace) -> int:
    from avoidance import resolve_params
    from datasets.scene import load_scene
    from interfaces.errors import ValidationError
    from interfaces.validation import check_number
    from wallguard.sim import simulate

    repeats = int(check_number("--repeats", args.repeats, low=1, high=100, integer=True))
    counts = [int(c) for c in _counts(args.obstacles, "--obstacles", integer=True)]
    durations = _counts(args.durations, "--durations", integer=False)
    guard_profile = None if args.guard.lower() == "none" else args.guard
    # the model alone is the paper profile (its safety layer off); the guarded runs use
    # the named profile (its safety layer after the model, as in every command)
    variants: list[tuple[str, Any]] = [("model", "paper")]
    if guard_profile is not None:
        from avoidance.safety import load_profile

        try:
            profile = load_profile(guard_profile)
        except (OSError, ValueError) as exc:
            message = f"--guard {guard_profile!r}: {exc}"
            raise ValidationError(message) from exc
        if not profile.safety.enabled:
            message = f"--guard {guard_profile!r}: that profile's safety layer is off"
            raise ValidationError(message)
        variants.append((f"guard:{guard_profile}", profile))

    figures: dict[str, Any] = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_average": list(os.getloadavg()),
            "python_sum_range_1000_us": _calibration(),
        },
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "target_real_time": TARGET_REAL_TIME,
    }

    print(
        "scene           run            sim s  frames   cpu s   wall s"
        "  x real time (cpu, wall)  us/frame"
    )
    scenes: dict[str, Any] = {}
    results: dict[str, Any] = {}
    for name in ("paper_exp1", "paper_exp2", "cluttered_room"):
        scene = load_scene(name)
        params = resolve_params(scene.params)
        for variant, chosen in variants:
            cpu, wall, result = _timed(
                lambda s=scene, p=params, c=chosen: simulate(s, p, profile=c), repeats
            )
            row = _row(cpu, wall, result)
            key = name if variant == "model" else f"{name}+{variant}"
            if variant != "model":
                row["guard"] = result.summary["guard"]
            scenes[key] = row
            results[key] = result
            print(
                f"{name:15s} {variant:14s} {row['simulated_s']:6.2f} {row['frames']:7d}"
                f" {cpu:7.3f} {wall:8.3f} {row['real_time_factor']:9.0f}x"
                f" {row['real_time_factor_wall']:6.0f}x {row['us_per_frame']:13.0f}"
            )
    scenes["paper_exp2"]["rest_distance_m"] = 2.0 - float(results["paper_exp2"].trajectory[-1, 1])
    figures["scenes"] = scenes

    error = head_on_error()
    exp1, exp2 = scenes["paper_exp1"], scenes["paper_exp2"]
    figures["paper"] = {
        "exp1_time_to_goal_s": exp1["time_to_goal_s"],
        "exp1_min_clearance_m": exp1["min_clearance_m"],
        "exp2_stop_time_s": exp2["stop_time_s"],
        "exp2_rest_distance_m": exp2["rest_distance_m"],
        "head_on_ode_max_error_m": error,
    }
    print(
        f"\npaper (model alone): exp 1 at the goal at {exp1['time_to_goal_s']} s (min "
        f"clearance {exp1['min_clearance_m']:.3f} m); exp 2 at rest from "
        f"{exp2['stop_time_s']} s, {exp2['rest_distance_m']:.3f} m from the obstacle; "
        f"head-on vs. ODE {error * 1e3:.3f} mm (limit 2 mm)"
    )

    print("\nobstacles  run            sim s  cpu s   us/frame  x real time (cpu)")
    scaling: list[dict[str, Any]] = []
    for count in counts:
        scene = pillar_scene(count, 10.0)
        params = resolve_params(scene.params)
        for variant, chosen in variants:
            cpu, wall, result = _timed(
                lambda s=scene, p=params, c=chosen: simulate(s, p, profile=c), repeats
            )
            simulated = float(result.summary["time_s"])
            us = cpu / max(result.summary["frames"], 1) * 1e6
            scaling.append(
                {
                    "obstacles": count,
                    "run": variant,
                    "simulated_s": simulated,
                    "cpu_s": cpu,
                    "wall_s": wall,
                    "us_per_frame": us,
                    "real_time_factor": simulated / cpu if cpu > 0 else math.inf,
                }
            )
            print(
                f"{count:9d}  {variant:14s} {simulated:5.1f} {cpu:6.3f} {us:10.0f}"
                f" {simulated / cpu:12.0f}x"
            )
    print("\nsimulated s  run            cpu s  cpu per simulated s (ms)")
    timeline: list[dict[str, Any]] = []
    for duration in durations:
        scene = pillar_scene(16, duration)
        params = resolve_params(scene.params)
        for variant, chosen in variants:
            cpu, wall, result = _timed(
                lambda s=scene, p=params, c=chosen: simulate(s, p, profile=c), repeats
            )
            simulated = float(result.summary["time_s"])
            timeline.append(
                {
                    "simulated_s": simulated,
                    "obstacles": 16,
                    "run": variant,
                    "cpu_s": cpu,
                    "wall_s": wall,
                    "cpu_ms_per_simulated_s": cpu / simulated * 1e3,
                }
            )
            print(f"{simulated:11.1f}  {variant:14s} {cpu:6.3f} {cpu / simulated * 1e3:10.2f}")
    figures["obstacle_scaling"] = scaling
    figures["time_scaling"] = timeline
    headline = [
        k for k in scenes if k.split("+")[0] in ("paper_exp1", "paper_exp2", "cluttered_room")
    ]
    slowest_key = min(headline, key=lambda k: scenes[k]["real_time_factor"])
    slowest = scenes[slowest_key]["real_time_factor"]
    figures["slowest_real_time_factor"] = slowest
    figures["slowest_run"] = slowest_key
    print(
        f"\nslowest of the paper's runs and the cluttered room, alone and guarded: "
        f"{slowest:.0f}x real time ({slowest_key}; target >= {TARGET_REAL_TIME:.0f}x); "
        f"machine load {os.getloadavg()[0]:.2f}, "
        f"sum(range(1000)) {figures['machine']['python_sum_range_1000_us']:.1f} us"
    )
    if args.json is not None:
        from wallguard.sim import strict_json

        write_json_atomic(args.json, strict_json(figures), allow_nan=False)
        print(f"wrote {args.json}")
    return 0
