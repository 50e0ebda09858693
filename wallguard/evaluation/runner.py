"""Running an evaluation: tasks (one scenario x one controller, all its operators), in
this process or fanned out on Dask, each result written atomically.

A task's result is two files under ``OUT/runs``: ``KEY.npz`` (the trajectories, one
array per operator) and then ``KEY.json`` (its rows), each written to a temporary name
and renamed into place (:func:`wallguard.files.write_atomic`). The JSON file is the
task's completion mark: a task whose worker is lost is run again by Dask and writes the
same files; a task that already has its file is not run again under ``resume``; and the
table is always assembled from the files in task order, so it never holds a row twice
and is the same however the tasks were scheduled.

Dask: :func:`run_tasks` starts a ``LocalCluster`` (one single-threaded worker process
per requested worker) unless it is given a scheduler address (``tcp://HOST:PORT``, an
existing cluster) or a ``distributed.Client`` (a tuner that keeps its own). Workers get
plain dataclasses and return plain rows; the compiled kernels are warmed (and their
numba cache written) in this process before any task is sent out.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.evaluation.simulate import ControllerSpec
from wallguard.evaluation.suite import Scenario
from wallguard.files import write_atomic
from wallguard.runs import TRAJECTORY_COLUMNS

#: The table's columns, in order: the run's identity, then its metrics.
IDENTITY_COLUMNS = (
    "scenario",
    "family",
    "kind",
    "seed",
    "split",
    "controller",
    "operator",
    "profile",
    "perception",
    "model",
    "guard",
)
METRIC_COLUMNS = (
    "success",
    "collision",
    "collision_at_rest",
    "timeout",
    "contact_obstacle",
    "min_clearance_m",
    "time_to_goal_s",
    "time_s",
    "path_length_m",
    "optimal_length_m",
    "barn_score",
    "time_close_s",
    "max_speed_mps",
    "peak_accel_mps2",
    "peak_jerk_mps3",
    "rms_jerk_mps3",
    "jerk_integral",
    "intervention",
    "unintended_motion_m",
    "emergency_events",
    "comfort_max_accel_mps2",
    "comfort_max_jerk_mps3",
    "emergency_time_s",
)
COLUMNS = (*IDENTITY_COLUMNS, *METRIC_COLUMNS, "scene_file")


@dataclass(frozen=True, slots=True)
class Task:
    """One scenario with one controller, run with each of ``operators``: plain data."""

    scenario: Scenario
    controller: ControllerSpec
    operators: tuple[str, ...]
    profile: str = "create2"
    perception: str = "oracle"
    model: str = "pointmass"

    @property
    def key(self) -> str:
        """The task's file stem: ``SCENARIO__CONTROLLER`` in safe characters."""
        return _safe(f"{self.scenario.id}__{self.controller.name}")

    @property
    def fingerprint(self) -> str:
        """A digest of everything that decides the task's rows: the controller (its
        parameters too), operators, profile, perception, robot model and the scene's
        content. Written into each row; a result on disk counts as this task's only when it
        carries the same digest (``--resume`` after a change of settings runs it again).
        The scene counts by its parsed content, not by its comments or where it lies."""
        scene_digest = _scene_digest(Path(self.scenario.scene_file))
        spec = {
            "controller": asdict(self.controller),
            "operators": list(self.operators),
            "profile": self.profile,
            "perception": self.perception,
            "model": self.model,
            "scenario": self.scenario.id,
            "seed": self.scenario.seed,
            "scene_sha256": scene_digest,
        }
        text = json.dumps(spec, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _scene_digest(path: Path) -> str:
    """A digest of a scene file's content (its comments, which name the file, left out)."""
    if not path.is_file():
        return ""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".toml":
        try:
            text = json.dumps(tomllib.loads(text), sort_keys=True, default=repr)
        except tomllib.TOMLDecodeError:
            pass  # the run will name the error; any digest will do
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def make_tasks(
    scenarios: Iterable[Scenario],
    controllers: Sequence[ControllerSpec],
    operators: Sequence[str],
    *,
    profile: str = "create2",
    perception: str = "oracle",
    model: str = "pointmass",
) -> list[Task]:
    """Every scenario x controller, scenario-major."""
    return [
        Task(s, c, tuple(operators), profile, perception, model)
        for s in scenarios
        for c in controllers
    ]


def result_paths(out_dir: str | Path, task: Task) -> tuple[Path, Path]:
    """(rows JSON, trajectories NPZ) of ``task`` under ``out_dir/runs``."""
    runs = Path(out_dir) / "runs"
    return runs / f"{task.key}.json", runs / f"{task.key}.npz"


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def run_task(task: Task, out_dir: str, skip_existing: bool = True) -> list[dict[str, Any]]:
    """Run ``task``, write its files atomically and return its rows.

    With ``skip_existing`` a task whose rows file exists returns those rows unrun.
    """
    from datasets.scene import load_scene
    from wallguard.evaluation.simulate import run_one, scene_path

    rows_path, traj_path = result_paths(out_dir, task)
    fingerprint = task.fingerprint
    if skip_existing:
        finished = finished_rows(rows_path, fingerprint)
        if finished is not None:
            return finished
    scene = load_scene(task.scenario.scene_file)
    path = scene_path(scene)
    rows = []
    trajectories: dict[str, np.ndarray] = {}
    for operator in task.operators:
        out = run_one(
            scene,
            task.controller,
            operator,
            task.scenario.seed,
            profile=task.profile,
            perception=task.perception,  # type: ignore[arg-type]
            robot=task.model,  # type: ignore[arg-type]
            path=path,
        )
        s = task.scenario
        row: dict[str, Any] = {
            "scenario": s.id,
            "family": s.family,
            "kind": s.kind,
            "seed": s.seed,
            "split": s.split,
            "controller": task.controller.name,
            "operator": operator,
            "profile": task.profile,
            "perception": task.perception,
            "model": out.robot,
        }
        row.update({k: _jsonable(v) for k, v in out.metrics.items()})
        row["scene_file"] = s.scene_file
        row["task_fingerprint"] = fingerprint
        rows.append(row)
        trajectories[operator] = out.trajectory
    rows_path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    arrays: dict[str, Any] = {"columns": np.array(TRAJECTORY_COLUMNS), **trajectories}
    np.savez_compressed(buffer, **arrays)
    write_atomic(traj_path, buffer.getvalue())
    write_atomic(rows_path, json.dumps(rows, indent=1) + "\n")  # last: the completion mark
    return rows


def read_rows(path: Path) -> list[dict[str, Any]]:
    """A task's rows back from its JSON file (infinities restored)."""
    rows = json.loads(path.read_text(encoding="utf-8"))
    for row in rows:
        for key, value in row.items():
            if value in ("inf", "-inf"):
                row[key] = float(value)
    return rows


def finished_rows(path: Path, fingerprint: str) -> list[dict[str, Any]] | None:
    """The rows in ``path`` when it holds a finished result of the task whose
    :attr:`Task.fingerprint` is ``fingerprint``; None when there is none, or when it was
    made with other settings (or by a version that wrote no fingerprint)."""
    if not path.is_file():
        return None
    try:
        rows = read_rows(path)
    except (OSError, ValueError):
        return None  # unreadable: run the task again
    if rows and all(row.get("task_fingerprint") == fingerprint for row in rows):
        return rows
    return None


def read_trajectories(out_dir: str | Path, task: Task) -> dict[str, np.ndarray]:
    """The task's trajectories: operator -> (T, 13) float64
    (:data:`wallguard.runs.TRAJECTORY_COLUMNS`)."""
    _, traj_path = result_paths(out_dir, task)
    with np.load(traj_path) as data:
        return {k: data[k] for k in data.files if k != "columns"}


def done(out_dir: str | Path, tasks: Iterable[Task]) -> set[str]:
    """Keys of the tasks whose results are on disk, made with the tasks' own settings."""
    return {
        t.key
        for t in tasks
        if finished_rows(result_paths(out_dir, t)[0], t.fingerprint) is not None
    }


def warm_up(task: Task) -> None:
    """Compile (and cache) the kernels ``task`` needs, in this process, before fanning
    out: a few control periods of its scene with the paper's model and its perception."""
    from dataclasses import replace

    from datasets.scene import load_scene
    from wallguard.evaluation.simulate import controller_spec, run_one

    scene = load_scene(task.scenario.scene_file)
    short = replace(scene, duration=min(scene.duration, 5 * scene.dt))
    run_one(
        short,
        controller_spec("paper-exp2"),
        "straight",
        0,
        profile=task.profile,
        perception=task.perception,  # type: ignore[arg-type]
        robot=task.model,  # type: ignore[arg-type]
    )


Progress = Callable[[int], None]


def run_tasks(
    tasks: Sequence[Task],
    out_dir: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    client: Any = None,
    resume: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run ``tasks`` and return the table's rows (task order, then operator order).

    Args:
        workers: worker processes of the LocalCluster; 1 without a scheduler or client
            runs in this process.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler.
        client: a ``distributed.Client`` to use (left open).
        resume: skip the tasks whose results are already on disk.
        progress: a tqdm bar over tasks on stderr.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    finished = done(out, tasks) if resume else set()
    pending = [t for t in tasks if t.key not in finished]
    bar = tqdm(
        total=len(tasks), initial=len(tasks) - len(pending), unit="task", disable=not progress
    )
    try:
        if pending and client is None and scheduler is None and workers <= 1:
            for task in pending:
                run_task(task, str(out), skip_existing=resume)
                bar.update(1)
        elif pending:
            _run_dask(pending, out, workers, scheduler, client, resume, bar.update)
    finally:
        bar.close()
    return collect_rows(out, tasks)


def _run_dask(
    tasks: Sequence[Task],
    out: Path,
    workers: int,
    scheduler: str | None,
    client: Any,
    resume: bool,
    advance: Progress,
) -> None:
    from distributed import Client, LocalCluster, as_completed

    warm_up(tasks[0])
    cluster = None
    own = client is None
    try:
        if client is None:
            if scheduler is not None:
                client = Client(scheduler)
            else:
                cluster = LocalCluster(
                    n_workers=max(1, workers),
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
                client = Client(cluster)
        futures = [
            client.submit(
                run_task, task, str(out), resume, key=f"wallguard-eval-{task.key}", pure=False
            )
            for task in tasks
        ]
        for future in as_completed(futures):
            future.result()  # a task that failed on every try raises here, naming its error
            advance(1)
    finally:
        if own and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def collect_rows(out_dir: str | Path, tasks: Iterable[Task]) -> list[dict[str, Any]]:
    """The rows of every finished task, in task order."""
    rows: list[dict[str, Any]] = []
    for task in tasks:
        path = result_paths(out_dir, task)[0]
        if path.is_file():
            rows.extend(read_rows(path))
    return rows


def write_table(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """The table as CSV (:data:`COLUMNS`), written atomically."""
    import csv

    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS})
    write_atomic(path, text.getvalue())


def task_to_dict(task: Task) -> dict[str, Any]:
    """The task as plain data (for logs and manifests)."""
    return asdict(task)


__all__ = [
    "COLUMNS",
    "Task",
    "collect_rows",
    "done",
    "finished_rows",
    "make_tasks",
    "read_rows",
    "read_trajectories",
    "result_paths",
    "run_task",
    "run_tasks",
    "task_to_dict",
    "warm_up",
    "write_table",
]
