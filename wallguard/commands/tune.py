"""``wallguard tune SUITE --out DIR --trials N``: impedance parameters for a suite's situations.

Steps: load the suite; open (or resume) the Optuna study in ``OUT/study.journal``; run
batches of trials, each trial's training scenarios fanned out as evaluation tasks (one
Dask cluster for the whole run); write the Pareto front (``pareto.csv``, ``pareto.png``)
and the chosen set (``chosen-params.toml``, usable with ``--params``); evaluate the chosen
set on the test seeds beside the baselines and the paper presets (``OUT/test/``: the
same table, report and plots as ``wallguard eval``); ``summary.json`` says what was done.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

DEFAULT_OPERATORS = "path"
DEFAULT_BASELINES = "none,zones,paper-exp1,paper-exp2,wallguard"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "tune",
        help="find impedance parameters for a suite (Optuna, multi-objective)",
        description=(
            "Search the number of layers, q_i, M_i, B_i, K_i, B_e and M_e with the safety layer "
            "on, on the suite's training seeds only: collision rate constrained to zero, time "
            "to goal and discomfort (RMS jerk) minimised. Writes the Pareto front, the chosen "
            "set as a parameter file and its evaluation on the test seeds against the "
            "baselines. Resumable (--resume) from OUT/study.journal."
        ),
    )
    parser.add_argument("suite", help="suite TOML file, folder of scene files, or 'default'")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--trials", required=True, type=int, help="completed trials wanted")
    parser.add_argument(
        "--batch", type=int, help="trials evaluated at once (default: the worker count, >= 2)"
    )
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    parser.add_argument("--sampler", choices=("tpe", "nsga2"), default="tpe")
    parser.add_argument(
        "--operators",
        default=DEFAULT_OPERATORS,
        help=f"operators of the trials (default {DEFAULT_OPERATORS})",
    )
    parser.add_argument("--families", help="comma-separated families to tune on (default: all)")
    parser.add_argument("--profile", help="robot profile (default: the suite's)")
    parser.add_argument(
        "--baselines",
        default=DEFAULT_BASELINES,
        help=f"controllers the chosen set is compared with on the test seeds (default {DEFAULT_BASELINES})",
    )
    parser.add_argument("--no-test", action="store_true", help="skip the test-seed evaluation")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    group.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT")
    parser.add_argument("--resume", action="store_true", help="continue the study in --out")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(handler=run)


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _check(args: argparse.Namespace) -> None:
    from interfaces.errors import ValidationError

    if not 1 <= args.trials <= 100_000:
        message = f"--trials must be 1..100000, got {args.trials}"
        raise ValidationError(message)
    if args.batch is not None and not 1 <= args.batch <= 1024:
        message = f"--batch must be 1..1024, got {args.batch}"
        raise ValidationError(message)
    if args.workers is not None and not 1 <= args.workers <= 1024:
        message = f"--workers must be 1..1024, got {args.workers}"
        raise ValidationError(message)
    if args.seed < 0:
        message = f"--seed must be >= 0, got {args.seed}"
        raise ValidationError(message)
    if args.out.exists() and not args.out.is_dir():
        message = f"--out {args.out}: exists and is not a folder"
        raise ValidationError(message)


def _scenarios(suite: Any, split: str, out: Path, families: str | None) -> list[Any]:
    from interfaces.errors import ValidationError

    scenarios = suite.scenarios(split, out)
    if families:
        wanted = set(_names(families))
        unknown = wanted - {s.family for s in scenarios}
        if unknown:
            message = f"--families: no family named {sorted(unknown)} in {suite.source}"
            raise ValidationError(message)
        scenarios = [s for s in scenarios if s.family in wanted]
    if not scenarios:
        message = f"{suite.source}: no scenarios in the {split} split"
        raise ValidationError(message)
    return scenarios


class _Client:
    """One Dask client for the whole run (a LocalCluster, or a scheduler's), or none."""

    def __init__(self, workers: int, scheduler: str | None) -> None:
        self.cluster: Any = None
        self.client: Any = None
        if scheduler is not None:
            from distributed import Client

            self.client = Client(scheduler)
        elif workers > 1:
            from distributed import Client, LocalCluster

            self.cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
            self.client = Client(self.cluster)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def trial_evaluator(
    scenarios: list[Any], operators: list[str], profile: str, model: str, out: Path, client: Any
) -> Any:
    """``evaluate(candidates) -> rows per candidate``: each candidate one controller."""
    from wallguard.evaluation.runner import make_tasks, run_tasks
    from wallguard.evaluation.simulate import ControllerSpec

    def evaluate(candidates: Any) -> list[list[dict[str, Any]]]:
        specs = [
            ControllerSpec(c.params.name, "impedance", c.params.to_dict(), guard=True)
            for c in candidates
        ]
        tasks = make_tasks(scenarios, specs, operators, profile=profile, model=model)
        rows = run_tasks(tasks, out, client=client, resume=True, progress=False)
        return [[r for r in rows if r["controller"] == spec.name] for spec in specs]

    return evaluate


def run(args: argparse.Namespace) -> int:
    from wallguard.commands.eval import write_outputs
    from wallguard.evaluation.operators import OPERATORS
    from wallguard.evaluation.runner import make_tasks, run_tasks
    from wallguard.evaluation.simulate import ControllerSpec, controller_spec
    from wallguard.evaluation.suite import SuiteError, load_suite, resolve_suite
    from wallguard.files import write_json_atomic
    from wallguard.tuning import results
    from wallguard.tuning.space import SearchSpace
    from wallguard.tuning.study import run_study

    _check(args)
    started = time.perf_counter()
    suite = load_suite(resolve_suite(args.suite))
    operators = _names(args.operators)
    for name in operators:
        if name not in OPERATORS:
            message = f"--operators: unknown operator {name!r}; expected some of {list(OPERATORS)}"
            raise SuiteError(message)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    profile = args.profile or suite.profile
    train = _scenarios(suite, "train", out / "train", args.families)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    batch = args.batch if args.batch is not None else max(2, workers)
    # the yield option is a profile setting the evaluation's controllers do not carry yet
    space = SearchSpace(search_yield=False)

    def progress(number: int, figures: Any) -> None:
        if not args.quiet:
            print(
                f"trial {number}: collisions {figures.collision_rate:.2f}, time {figures.time_cost_s:.1f} s, "
                f"jerk {figures.discomfort:.2f} m/s^3, success {figures.success_rate:.2f}",
                flush=True,
            )

    dask = _Client(workers, args.scheduler)
    try:
        if dask.client is not None:
            from wallguard.evaluation.runner import make_tasks as _tasks
            from wallguard.evaluation.runner import warm_up

            warm = ControllerSpec(
                "warm", "impedance", controller_spec("paper-exp2").params, guard=True
            )
            warm_up(_tasks(train[:1], [warm], operators, profile=profile, model=suite.model)[0])
        evaluate = trial_evaluator(
            train, operators, profile, suite.model, out / "trials", dask.client
        )
        study = run_study(
            out / "study.journal",
            evaluate,
            trials=args.trials,
            batch=batch,
            seed=args.seed,
            sampler=args.sampler,
            space=space,
            resume=args.resume,
            on_trial=progress,
        )
        trials = results.summaries(study)
        front = results.pareto_front(trials)
        chosen = results.knee(front)
        results.write_pareto_csv(out / "pareto.csv", front)
        results.write_pareto_plot(out / "pareto.png", trials, front, chosen)
        summary: dict[str, Any] = {
            "suite": suite.source,
            "trials": len(trials),
            "feasible_trials": sum(t.feasible for t in trials),
            "pareto_size": len(front),
            "seed": args.seed,
            "sampler": args.sampler,
            "operators": operators,
            "profile": profile,
            "chosen_trial": chosen.number if chosen is not None else None,
        }
        if chosen is None:
            summary["note"] = "no trial was collision-free on the training seeds: no set chosen"
        else:
            provenance = {
                "suite": suite.source,
                "split": "train",
                "trials": len(trials),
                "seed": args.seed,
                "sampler": args.sampler,
                "operators": ",".join(operators),
                "profile": profile,
                "chosen trial": chosen.number,
                "time cost s": f"{chosen.time_cost_s:.3f}",
                "rms jerk m/s^3": f"{chosen.discomfort:.3f}",
                "date": results.today(),
            }
            params = results.chosen_params(chosen, "tuned")
            results.write_params_file(out / "chosen-params.toml", params, provenance)
            summary["chosen_params"] = str(out / "chosen-params.toml")
            summary["chosen"] = {
                "time_cost_s": chosen.time_cost_s,
                "rms_jerk_mps3": chosen.discomfort,
            }
            if not args.no_test:
                test = _scenarios(suite, "test", out / "test", args.families)
                controllers = [
                    controller_spec(n, suite.wallguard_params) for n in _names(args.baselines)
                ]
                controllers.append(
                    ControllerSpec("tuned", "impedance", params.to_dict(), guard=True)
                )
                tasks = make_tasks(test, controllers, operators, profile=profile, model=suite.model)
                rows = run_tasks(
                    tasks, out / "test", client=dask.client, resume=True, progress=not args.quiet
                )
                write_outputs(
                    rows,
                    tasks,
                    out / "test",
                    suite.name,
                    "test",
                    "wallguard tune",
                    None,
                    plots=True,
                )
                summary["test_report"] = str(out / "test" / "report.md")
    finally:
        dask.close()
    summary["elapsed_s"] = round(time.perf_counter() - started, 1)
    write_json_atomic(out / "summary.json", summary)
    print(f"{summary['trials']} trials, {summary['pareto_size']} on the front; wrote {out}")
    return 0
