"""``wallguard eval SUITE --out DIR``: a suite's scenarios with several controllers and
simulated operators side by side; the table, ``report.md`` and plots."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_CONTROLLERS = "none,zones,paper-exp1,paper-exp2,wallguard"
DEFAULT_OPERATORS = "path,noisy,straight"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "eval",
        help="evaluate controllers side by side on a scenario suite",
        description=(
            "Run every scenario of a suite's split with each controller and operator; write "
            "results.csv (one row per scenario x controller x operator x seed), "
            "aggregates.csv, report.md and plots to --out. Tasks (scenario x controller) run "
            "on a local Dask cluster (--workers, default: the CPU count; 1: in this process) "
            "or an existing one (--scheduler)."
        ),
    )
    parser.add_argument("suite", help="suite TOML file, folder of scene files, or 'default'")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument(
        "--controllers",
        default=DEFAULT_CONTROLLERS,
        help=f"comma-separated: none, zones, paper-exp1, paper-exp2, wallguard, FILE.toml or "
        f"LABEL=FILE.toml (default {DEFAULT_CONTROLLERS})",
    )
    parser.add_argument(
        "--params",
        help="a parameter file (or preset, e.g. wheelchair-tuned) added as controller 'tuned': "
        "its walls, then the safety layer with the suite's profile (as wallguard tune ran it)",
    )
    parser.add_argument(
        "--operators",
        default=DEFAULT_OPERATORS,
        help=f"comma-separated: straight, path, noisy (default {DEFAULT_OPERATORS})",
    )
    parser.add_argument(
        "--profile", help="robot profile of the wallguard controller (default: the suite's)"
    )
    parser.add_argument(
        "--perception",
        choices=("oracle", "depth"),
        default="oracle",
        help="oracle (the scene's exact obstacles, default) or depth (a rendered camera, perceived)",
    )
    parser.add_argument(
        "--split", choices=("train", "test", "all"), default="test", help="seeds run (default test)"
    )
    parser.add_argument("--families", help="comma-separated family names to run (default: all)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    group.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT")
    parser.add_argument(
        "--resume", action="store_true", help="skip tasks whose results are in --out"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def run(args: argparse.Namespace) -> int:
    from interfaces.errors import ValidationError
    from wallguard.evaluation.operators import OPERATORS
    from wallguard.evaluation.runner import make_tasks, run_tasks
    from wallguard.evaluation.simulate import controller_spec
    from wallguard.evaluation.suite import load_suite, resolve_suite

    started = time.perf_counter()
    suite = load_suite(resolve_suite(args.suite))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    operators = _names(args.operators)
    for name in operators:
        if name not in OPERATORS:
            message = f"--operators: unknown operator {name!r}; expected some of {list(OPERATORS)}"
            raise ValidationError(message)
    names = _names(args.controllers)
    controllers = [controller_spec(n, suite.wallguard_params) for n in names]
    if args.params is not None:
        # a tuned set is tuned with the safety layer on (wallguard tune): run it so
        from avoidance import resolve_params
        from wallguard.evaluation.simulate import ControllerSpec

        tuned = resolve_params(str(args.params))
        controllers.append(ControllerSpec("tuned", "impedance", tuned.to_dict(), guard=True))
    labels = [c.name for c in controllers]
    if len(set(labels)) != len(labels):
        message = f"--controllers: two controllers have the same label: {labels}"
        raise ValidationError(message)
    scenarios = suite.scenarios(args.split, out)
    skipped = suite.skipped_families()
    if skipped:
        print(f"wallguard eval: left out {skipped}: scenes here have no drop-offs", file=sys.stderr)
    if args.families:
        wanted = set(_names(args.families))
        unknown = wanted - {s.family for s in scenarios}
        if unknown:
            message = f"--families: no family named {sorted(unknown)} in {suite.source}"
            raise ValidationError(message)
        scenarios = [s for s in scenarios if s.family in wanted]
    profile = args.profile or suite.profile
    manifest = {
        "suite": suite.source,
        "split": args.split,
        "operators": operators,
        "profile": profile,
        "perception": args.perception,
        "model": suite.model,
    }
    _check_manifest(out / "manifest.json", manifest, args.resume)
    tasks = make_tasks(
        scenarios,
        controllers,
        operators,
        profile=profile,
        perception=args.perception,
        model=suite.model,
    )
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    rows = run_tasks(
        tasks,
        out,
        workers=workers,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=not args.quiet,
    )
    elapsed = time.perf_counter() - started
    write_outputs(
        rows, tasks, out, suite.name, args.split, _command(), elapsed, plots=not args.no_plots
    )
    print(
        f"{len(rows)} runs of {len(scenarios)} scenarios in {elapsed:.0f} s; wrote {out / 'report.md'}"
    )
    return 0


def _command() -> str:
    return (
        "wallguard " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        if sys.argv[1:2] == ["eval"]
        else "wallguard eval"
    )


def _check_manifest(path: Path, manifest: dict[str, Any], resume: bool) -> None:
    from wallguard.evaluation.suite import SuiteError
    from wallguard.files import write_json_atomic

    if resume and path.is_file():
        before = json.loads(path.read_text(encoding="utf-8"))
        changed = sorted(k for k in manifest if before.get(k) != manifest[k])
        if changed:
            message = (
                f"--resume: {path} was made with other settings ({', '.join(changed)}: "
                f"{[before.get(k) for k in changed]}); use another --out or the same settings"
            )
            raise SuiteError(message)
    write_json_atomic(path, manifest)


def write_outputs(
    rows: list[dict[str, Any]],
    tasks: list[Any],
    out: Path,
    suite_name: str,
    split: str,
    command: str,
    elapsed: float | None,
    plots: bool = True,
) -> dict[str, Path]:
    """results.csv, aggregates.csv, the plots and report.md."""
    import csv
    import io

    from wallguard.evaluation.metrics import aggregate
    from wallguard.evaluation.report import render_report
    from wallguard.evaluation.runner import read_trajectories, write_table
    from wallguard.files import write_atomic

    paths = {
        "results": out / "results.csv",
        "aggregates": out / "aggregates.csv",
        "report": out / "report.md",
    }
    write_table(rows, paths["results"])
    groups = aggregate(rows, ("family", "controller", "operator"))
    text = io.StringIO(newline="")
    if groups:
        writer = csv.DictWriter(text, fieldnames=list(groups[0]))
        writer.writeheader()
        writer.writerows(groups)
    write_atomic(paths["aggregates"], text.getvalue())
    figures: list[str] = []
    if plots and rows:
        from wallguard.evaluation.plots import plot_distributions, plot_rates, plot_trajectories

        figures += [p.name for p in plot_rates(rows, out)]
        figures.append(plot_distributions(rows, out).name)
        trajectories = {}
        for task in tasks:
            try:
                runs = read_trajectories(out, task)
            except FileNotFoundError:
                continue
            for operator, traj in runs.items():
                trajectories[(task.scenario.id, task.controller.name, operator)] = traj
        scene_files = {r["scenario"]: r["scene_file"] for r in rows}
        operators = list(dict.fromkeys(r["operator"] for r in rows))
        shown = "path" if "path" in operators else operators[0]
        figures.append(plot_trajectories(rows, trajectories, scene_files, out, shown).name)
    write_atomic(
        paths["report"],
        render_report(
            rows, suite=suite_name, split=split, command=command, plots=figures, elapsed_s=elapsed
        ),
    )
    return paths
