"""A larger sweep of issue 14's unseen layouts, judged by the independent checks, as a table.

    .venv/bin/python -m tests.app.guarantee_sweep [--count 10] [--depth-count 4] [--seed 2014]

Per kind (wall, pillar, step, mesh wall) x robot (point mass, differential drive) x
perception (oracle, depth camera), it prints: runs, runs with a contact the robot made, the
lowest exact clearance (m), the highest deceleration (m/s^2, 50 ms windows, against the
profile's emergency deceleration), runs with an output outside seen space, and the worst
case's ``wallguard``-equivalent options and seed.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from .guarantee_runs import LAYOUTS, Case, Figures, judge, run_case, unseen_cases


def sweep(count: int, depth_count: int, seed: int) -> list[tuple[str, list[tuple[Case, Figures]]]]:
    groups = []
    for k, kind in enumerate(LAYOUTS):
        for robot in ("pointmass", "diffdrive"):
            for perception in ("oracle", "depth"):
                n = count if perception == "oracle" else depth_count
                if n == 0 or (kind == "mesh wall" and perception == "depth"):
                    continue
                base = seed + 100 * k + (10 if robot == "diffdrive" else 0)
                base += 50 if perception == "depth" else 0
                cases = unseen_cases(kind, n, base, robot, perception)  # type: ignore[arg-type]
                groups.append(
                    (
                        f"{kind} / {robot} / {perception}",
                        [(c, judge(c, run_case(c))) for c in cases],
                    )
                )
                print(_row(*groups[-1]), flush=True)
    return groups


HEADER = (
    f"{'kind / robot / perception':34s} {'runs':>4s} {'contacts':>8s} {'min clear m':>11s} "
    f"{'max decel':>9s} {'limit':>5s} {'unseen out':>10s}  worst"
)


def _row(label: str, runs: list[tuple[Case, Figures]]) -> str:
    own = sum(1 for _, f in runs if f.own_contacts or (f.clearance <= 0 and not f.contacts))
    worst_case, worst = min(runs, key=lambda r: r[1].clearance)
    decel = max(f.deceleration for _, f in runs)
    limit = runs[0][1].decel_limit
    unseen = sum(1 for _, f in runs if f.seen_violations)
    clear = worst.clearance if math.isfinite(worst.clearance) else float("nan")
    return (
        f"{label:34s} {len(runs):4d} {own:8d} {clear:+11.4f} {decel:9.2f} {limit:5.2f} "
        f"{unseen:10d}  {worst_case.name}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10, help="oracle layouts per group")
    parser.add_argument("--depth-count", type=int, default=4, help="depth-camera layouts per group")
    parser.add_argument("--seed", type=int, default=2014, help="the sweep's base seed")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    print(HEADER, flush=True)
    sweep(args.count, args.depth_count, args.seed)
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
