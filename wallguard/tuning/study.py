"""The tuning driver: an Optuna study asked and told on the driver, trials evaluated in batches.

Each batch asks ``batch`` trials, hands their :class:`~wallguard.tuning.space.Candidate` s to
``evaluate`` (which fans every trial's scenarios out, on Dask in ``wallguard tune``) and
tells each trial its scores:

* constraint: the collision rate (feasible only at zero: ``constraints_func`` returns it);
* objective 1: the mean time cost, seconds: time to goal for a success, the scenario's
  time limit otherwise (a trial that stalls is as bad as one that times out);
* objective 2: discomfort, the mean RMS jerk outside emergencies, m/s^3.

The study lives in a journal file (``optuna.storages.JournalStorage``), so a killed run
resumes with ``resume=True``: finished trials are kept; trials that were running when the
run died are marked failed and their parameters asked again first, so the sequence of
evaluated parameter sets does not depend on where it was interrupted.

The sampler is seeded. TPE runs with ``constant_liar=True`` (batches of parallel trials
would otherwise repeat suggestions; optuna #4714); NSGA-II is offered for larger studies.
Both see the constraint through ``Trial.set_constraint``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from wallguard.tuning.space import Candidate, SearchSpace, suggest

SamplerName = Literal["tpe", "nsga2"]
Row = Mapping[str, Any]
#: trial user attribute holding the constraint value (collision rate).
CONSTRAINT_ATTR = "collision_rate"
STUDY_NAME = "wallguard-tune"


@dataclass(frozen=True, slots=True)
class TrialScore:
    """A trial's figures over its scenarios.

    Attributes:
        collision_rate: share of runs with contact while the robot moved, 0..1.
        time_cost_s: mean of time to goal (successes) or the time limit (failures), s.
        discomfort: mean RMS jerk outside emergencies, m/s^3.
        success_rate: share of runs that reached the goal without contact, 0..1.
        runs: how many runs the figures cover.
    """

    collision_rate: float
    time_cost_s: float
    discomfort: float
    success_rate: float
    runs: int


def _number(row: Row, key: str, default: float) -> float:
    value = row.get(key)
    if value is None or value == "":
        return default
    number = float(value)
    return number if math.isfinite(number) else default


def _flag(row: Row, key: str) -> bool:
    value = row.get(key)
    if isinstance(value, str):
        return value.strip().lower() in ("1", "true", "yes")
    return bool(value)


def score(rows: Sequence[Row]) -> TrialScore:
    """The trial's :class:`TrialScore` from its metric rows (one per scenario run).

    A row needs ``success``, ``collision`` (contact while moving), ``time_to_goal_s``,
    ``time_limit_s`` (or ``time_s``, how long the run lasted) and ``rms_jerk_mps3``.
    """
    if not rows:
        message = "score: a trial needs at least one scenario run"
        raise ValueError(message)
    collisions = sum(_flag(r, "collision") for r in rows)
    successes = sum(_flag(r, "success") for r in rows)
    times = []
    jerks = []
    for r in rows:
        # the time limit where the row has it, else how long the run lasted
        limit = _number(r, "time_limit_s", _number(r, "time_s", 60.0))
        ok = _flag(r, "success")
        times.append(_number(r, "time_to_goal_s", limit) if ok else limit)
        jerks.append(_number(r, "rms_jerk_mps3", 0.0))
    n = len(rows)
    return TrialScore(
        collision_rate=collisions / n,
        time_cost_s=sum(times) / n,
        discomfort=sum(jerks) / n,
        success_rate=successes / n,
        runs=n,
    )


def make_sampler(name: SamplerName, seed: int, population: int = 24) -> Any:
    import optuna

    if name == "tpe":
        return optuna.samplers.TPESampler(
            seed=seed,
            multivariate=True,
            constant_liar=True,
            n_startup_trials=min(10, population),
        )
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=population)
    message = f"tune: unknown sampler {name!r}; expected 'tpe' or 'nsga2'"
    raise ValueError(message)


def open_study(journal: Path, sampler: Any, *, resume: bool) -> Any:
    """The study in ``journal``: a new one, or (``resume``) the one already there."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    if journal.exists() and not resume:
        message = f"{journal}: a study is already there; pass --resume to continue it"
        raise FileExistsError(message)
    storage = JournalStorage(JournalFileBackend(str(journal)))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.create_study(
        storage=storage,
        study_name=STUDY_NAME,
        sampler=sampler,
        directions=["minimize", "minimize"],
        load_if_exists=resume,
    )


def requeue_interrupted(study: Any) -> int:
    """Trials left RUNNING by a killed run: mark them failed, ask their parameters again."""
    import optuna

    stale = [
        t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.RUNNING
    ]
    for t in stale:
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(dict(t.params), skip_if_exists=False)
    return len(stale)


def completed(study: Any) -> list[Any]:
    import optuna

    return [
        t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE
    ]


def run_study(
    journal: Path,
    evaluate: Callable[[Sequence[Candidate]], Sequence[Sequence[Row]]],
    *,
    trials: int,
    batch: int = 2,
    seed: int = 0,
    sampler: SamplerName = "tpe",
    space: SearchSpace | None = None,
    resume: bool = False,
    on_trial: Callable[[int, TrialScore], None] | None = None,
) -> Any:
    """Run the study until it holds ``trials`` completed trials; returns the study."""
    if trials < 1 or batch < 1:
        message = f"tune: --trials and the batch size must be >= 1, got {trials} and {batch}"
        raise ValueError(message)
    study = open_study(journal, make_sampler(sampler, seed), resume=resume)
    requeue_interrupted(study)
    while len(completed(study)) < trials:
        size = min(batch, trials - len(completed(study)))
        asked = [study.ask() for _ in range(size)]
        candidates = [suggest(t, space, name=f"tuned-trial-{t.number}") for t in asked]
        results = evaluate(candidates)
        for trial, candidate, rows in zip(asked, candidates, results, strict=True):
            figures = score(rows)
            # feasible only at zero collisions (Optuna 5: Trial.set_constraint, which both
            # samplers read; constraints_func is deprecated)
            trial.set_constraint(CONSTRAINT_ATTR, figures.collision_rate)
            trial.set_user_attr(CONSTRAINT_ATTR, figures.collision_rate)
            trial.set_user_attr("success_rate", figures.success_rate)
            trial.set_user_attr("runs", figures.runs)
            trial.set_user_attr("params", candidate.params.to_dict())
            trial.set_user_attr("yield", candidate.yield_enabled)
            study.tell(trial, [figures.time_cost_s, figures.discomfort])
            if on_trial is not None:
                on_trial(trial.number, figures)
    return study


__all__ = [
    "CONSTRAINT_ATTR",
    "STUDY_NAME",
    "TrialScore",
    "completed",
    "make_sampler",
    "open_study",
    "requeue_interrupted",
    "run_study",
    "score",
]
