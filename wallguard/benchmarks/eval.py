"""``wallguard bench eval``: evaluation throughput with 1 and 2 workers, Dask's per-task
overhead, and the time of the default suite's whole test split (oracle perception).

1. A fixed sample of the default suite's test scenarios (``--scenarios``, spread over the
   families) with every default controller and the ``path`` and ``noisy`` operators, run
   in this process (1 worker) and on a LocalCluster of 2 single-threaded worker
   processes: scenarios per second and runs per second (cluster start included, as a
   user pays it; it is also given alone).
2. Per-task overhead on the running cluster: the median round trip of a task that does
   nothing, and of a task whose result file exists (``resume``: read, not run).
3. ``--full``: the default suite's whole test split, all default controllers, operators
   ``path`` and ``noisy``, on ``--workers`` workers: the wall time (target < 10 min).

A benchmark, never a timed test: the machine is shared; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from wallguard.files import write_json_atomic

OPERATORS = ("path", "noisy")


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "eval",
        help="evaluation throughput (1 and 2 workers), Dask per-task overhead, test-split time",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "--scenarios", type=int, default=6, help="scenarios in the sample (default 6)"
    )
    parser.add_argument("--full", action="store_true", help="also time the whole test split")
    parser.add_argument("--workers", type=int, default=2, help="--full: workers (default 2)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def _noop(x: int) -> int:
    return x


def _sample(scenarios: list[Any], n: int) -> list[Any]:
    by_family: dict[str, list[Any]] = {}
    for s in scenarios:
        by_family.setdefault(s.family, []).append(s)
    picked: list[Any] = []
    depth = 0
    while len(picked) < min(n, len(scenarios)):
        for family in by_family.values():
            if depth < len(family) and len(picked) < n:
                picked.append(family[depth])
        depth += 1
    return picked


def run(args: argparse.Namespace) -> int:
    from distributed import Client, LocalCluster

    from wallguard.commands.eval import DEFAULT_CONTROLLERS
    from wallguard.evaluation.runner import make_tasks, run_task, run_tasks
    from wallguard.evaluation.simulate import controller_spec
    from wallguard.evaluation.suite import DEFAULT_SUITE, load_suite

    suite = load_suite(DEFAULT_SUITE)
    controllers = [
        controller_spec(c, suite.wallguard_params) for c in DEFAULT_CONTROLLERS.split(",")
    ]
    figures: dict[str, Any] = {
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "load_before": os.getloadavg(),
    }
    with tempfile.TemporaryDirectory(prefix="wallguard-bench-eval-") as tmp:
        root = Path(tmp)
        sample = _sample(suite.scenarios("test", root), args.scenarios)
        tasks = make_tasks(sample, controllers, OPERATORS, profile=suite.profile, model=suite.model)
        runs = len(tasks) * len(OPERATORS)
        for workers in (1, 2):
            started = time.perf_counter()
            run_tasks(tasks, root / f"w{workers}", workers=workers, progress=False)
            elapsed = time.perf_counter() - started
            figures[f"workers_{workers}"] = {
                "scenarios": len(sample),
                "runs": runs,
                "seconds": elapsed,
                "scenarios_per_s": len(sample) / elapsed,
                "runs_per_s": runs / elapsed,
            }
            print(
                f"{workers} worker(s): {len(sample)} scenarios, {runs} runs in {elapsed:.1f} s: "
                f"{len(sample) / elapsed:.2f} scenarios/s, {runs / elapsed:.2f} runs/s"
            )
        started = time.perf_counter()
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        client = Client(cluster)
        figures["cluster_start_s"] = time.perf_counter() - started
        try:
            client.submit(_noop, -1, pure=False).result()
            trips = []
            for i in range(50):
                t0 = time.perf_counter()
                client.submit(_noop, i, pure=False).result()
                trips.append(time.perf_counter() - t0)
            done = root / "w1"
            skips = []
            for task in tasks:
                t0 = time.perf_counter()
                client.submit(run_task, task, str(done), True, pure=False).result()
                skips.append(time.perf_counter() - t0)
        finally:
            client.close()
            cluster.close()
        figures["noop_task_ms_p50"] = 1e3 * statistics.median(trips)
        figures["done_task_ms_p50"] = 1e3 * statistics.median(skips)
        print(
            f"cluster start {figures['cluster_start_s']:.1f} s; per-task round trip p50: "
            f"{figures['noop_task_ms_p50']:.1f} ms empty, {figures['done_task_ms_p50']:.1f} ms "
            "for a finished task (result read back)"
        )
        if args.full:
            everything = suite.scenarios("test", root)
            full_tasks = make_tasks(
                everything, controllers, OPERATORS, profile=suite.profile, model=suite.model
            )
            started = time.perf_counter()
            rows = run_tasks(full_tasks, root / "full", workers=args.workers, progress=False)
            elapsed = time.perf_counter() - started
            figures["test_split"] = {
                "scenarios": len(everything),
                "runs": len(rows),
                "workers": args.workers,
                "seconds": elapsed,
            }
            print(
                f"default suite, test split: {len(everything)} scenarios, {len(rows)} runs on "
                f"{args.workers} workers in {elapsed / 60:.1f} min (target < 10 min)"
            )
    figures["load_after"] = os.getloadavg()
    print(f"load average before {figures['load_before']}, after {figures['load_after']}")
    if args.json:
        write_json_atomic(args.json, figures)
    return 0
