"""``wallguard bench safety``: what the safety layer costs per command period.

For each profile (``wheelchair``, ``create2``) and each count of reported points (200 and
2000 by default), a period of the guard as the loop runs it: ``SafetyLayer.step`` (the
shaping: intent, stopping rule, comfort) and ``SafetyLayer.admit`` (the motion check:
the footprint swept along the drive's motion, against every point). The points are a
room's walls and pillars seen from a chair driving at 1 m/s, nearest first as the guard
points are; the command turns a little, so some periods need the check's scaled tries.
Figures: p50 / p99 wall-clock microseconds per period, and how often the whole command
was not admissible (the scaled tries ran).

A benchmark, never a timed test: the machine is shared, so compare within one run.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.files import write_json_atomic


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "safety",
        help="the safety layer's period (shaping + motion check) with 200 and 2000 points",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "--points", type=int, nargs="+", default=[200, 2000], help="reported points (200 2000)"
    )
    parser.add_argument("--periods", type=int, default=2000, help="timed periods per case (2000)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def room_points(count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 2) metres: walls and pillars 0.9-3 m around a robot at the origin facing x,
    the nearest first (a corridor 2 m wide ahead, a wall across it 3 m ahead, pillars)."""
    n_walls = count * 3 // 4
    side = rng.uniform(-0.5, 3.5, n_walls // 3)
    walls = np.concatenate(
        [
            np.stack([side, np.full(len(side), 1.0)], axis=1),
            np.stack([side, np.full(len(side), -1.0)], axis=1),
            np.stack(
                [np.full(n_walls - 2 * len(side), 3.5), rng.uniform(-1, 1, n_walls - 2 * len(side))],
                axis=1,
            ),
        ]
    )
    centres = rng.uniform([1.5, -0.7], [3.0, 0.7], (5, 2))
    angles = rng.uniform(0, 2 * math.pi, count - n_walls)
    pillars = centres[rng.integers(0, 5, len(angles))] + 0.1 * np.stack(
        [np.cos(angles), np.sin(angles)], axis=1
    )
    points = np.concatenate([walls, pillars])
    return points[np.argsort(np.hypot(*points.T))]


def measure(profile_name: str, count: int, periods: int) -> dict[str, Any]:
    from avoidance import SafetyLayer, load_profile
    from avoidance.safety.contract import MotionRequest, SafetyRequest

    profile = load_profile(profile_name)
    rng = np.random.default_rng(count)
    points = room_points(count, rng)
    speed = min(1.0, profile.limits.max_speed)
    layer = SafetyLayer(profile)
    step_times, admit_times, cut = [], [], 0
    dt = 1.0 / 30.0
    for k in range(periods + 20):
        layer.reset((speed, 0.0))
        heading = 0.3 * math.sin(0.05 * k)
        command = speed * np.array([math.cos(heading), math.sin(heading)])
        t0 = time.perf_counter()
        decision = layer.step(
            SafetyRequest(
                dt=dt,
                pose=(0.0, 0.0, 0.0),
                operator_velocity=command,
                model_velocity=command,
                obstacles_world=points,
                latency=dt,
            )
        )
        t1 = time.perf_counter()
        v = decision.velocity
        twist = np.array((float(v[0]), 0.0, float(heading) * 0.5))
        admitted = layer.admit(
            MotionRequest(
                dt=dt,
                pose=(0.0, 0.0, 0.0),
                state=np.array((speed, 0.0, 0.0)),
                command=twist,
                points_world=points,
                latency=dt,
            )
        )
        t2 = time.perf_counter()
        if k >= 20:  # the first periods compile and warm the caches
            step_times.append(t1 - t0)
            admit_times.append(t2 - t1)
            cut += admitted.scale < 1.0
    total = np.array(step_times) + np.array(admit_times)

    def us(values: Any, q: float) -> float:
        return round(float(np.percentile(values, q)) * 1e6, 1)

    return {
        "profile": profile_name,
        "points": count,
        "periods": periods,
        "period_p50_us": us(total, 50),
        "period_p99_us": us(total, 99),
        "step_p50_us": us(step_times, 50),
        "admit_p50_us": us(admit_times, 50),
        "admit_p99_us": us(admit_times, 99),
        "scaled_share": round(cut / periods, 3),
    }


def run(args: argparse.Namespace) -> int:
    rows = [
        measure(profile, count, args.periods)
        for profile in ("wheelchair", "create2")
        for count in args.points
    ]
    print("profile     points  period p50/p99 us  step p50  admit p50/p99  scaled")
    for r in rows:
        print(
            f"{r['profile']:<11} {r['points']:>6}  {r['period_p50_us']:>8} / {r['period_p99_us']:<8}"
            f"  {r['step_p50_us']:>7}  {r['admit_p50_us']:>6} / {r['admit_p99_us']:<7}"
            f"  {r['scaled_share']:.0%}"
        )
    if args.json is not None:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        write_json_atomic(
            args.json, {"machine": platform.machine(), "load": load, "rows": rows}
        )
    return 0
