"""The runner: one row per scenario x controller x operator, resumable, the same table
on a Dask cluster that loses a worker mid-run, and the ``wallguard eval`` command."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from wallguard.cli import main
from wallguard.evaluation.runner import make_tasks, result_paths, run_tasks
from wallguard.evaluation.simulate import controller_spec
from wallguard.evaluation.suite import load_suite

from .eval_suites import write_tiny_suite

CONTROLLERS = ("none", "paper-exp2", "wallguard")
OPERATORS = ("straight", "path")


def _tasks(tmp_path, out, controllers=CONTROLLERS, operators=OPERATORS):
    suite = load_suite(write_tiny_suite(tmp_path))
    scenarios = suite.scenarios("all", out)
    specs = [controller_spec(c) for c in controllers]
    return make_tasks(scenarios, specs, operators, profile=suite.profile)


def _comparable(rows):
    return [{k: v for k, v in r.items() if k != "scene_file"} for r in rows]


def test_a_serial_run_has_one_row_per_scenario_controller_and_operator(tmp_path):
    out = tmp_path / "serial"
    tasks = _tasks(tmp_path, out)
    rows = run_tasks(tasks, out, workers=1, progress=False)
    assert len(rows) == 4 * len(CONTROLLERS) * len(OPERATORS)
    keys = {(r["scenario"], r["controller"], r["operator"]) for r in rows}
    assert len(keys) == len(rows)
    # resume runs nothing again: the files stay as they were
    stamps = {t.key: result_paths(out, t)[0].stat().st_mtime_ns for t in tasks}
    again = run_tasks(tasks, out, workers=1, resume=True, progress=False)
    assert again == rows
    assert stamps == {t.key: result_paths(out, t)[0].stat().st_mtime_ns for t in tasks}


def test_resume_runs_again_a_task_whose_controller_changed_under_the_same_name(tmp_path):
    # `tune --resume` with more trials can choose another set, still called "tuned"
    from dataclasses import replace

    from avoidance import preset

    out = tmp_path / "o"
    first = _tasks(tmp_path, out, controllers=("none", "paper-exp1"), operators=("straight",))
    run_tasks(first, out, workers=1, progress=False)
    stamps = {t.key: result_paths(out, t)[0].stat().st_mtime_ns for t in first}
    other = preset("paper-exp2").to_dict()
    second = [
        replace(t, controller=replace(t.controller, params=other))
        if t.controller.name == "paper-exp1"
        else t
        for t in first
    ]
    rows = run_tasks(second, out, workers=1, resume=True, progress=False)
    for task in second:
        changed = result_paths(out, task)[0].stat().st_mtime_ns != stamps[task.key]
        assert changed == (task.controller.name == "paper-exp1"), task.key
    assert {r["task_fingerprint"] for r in rows} == {t.fingerprint for t in second}


@pytest.mark.slow
def test_a_dask_cluster_that_loses_a_worker_gives_the_serial_table(tmp_path):
    from distributed import Client, LocalCluster

    serial_out, dask_out = tmp_path / "serial", tmp_path / "dask"
    few = {"controllers": ("none", "wallguard"), "operators": ("path",)}
    serial = run_tasks(_tasks(tmp_path, serial_out, **few), serial_out, workers=1, progress=False)
    tasks = _tasks(tmp_path, dask_out, **few)
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    client = Client(cluster)
    result: dict[str, object] = {}
    try:

        def run():
            try:
                result["rows"] = run_tasks(tasks, dask_out, client=client, progress=False)
            except BaseException as exc:  # reported by the assertion below
                result["error"] = exc

        worker = threading.Thread(target=run)
        worker.start()
        deadline = time.monotonic() + 120
        while not any(result_paths(dask_out, t)[0].is_file() for t in tasks):
            assert time.monotonic() < deadline and worker.is_alive(), result
            time.sleep(0.05)
        pids = client.run(os.getpid)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)  # mid-run: the rest of its tasks run again elsewhere
        worker.join(timeout=300)
        assert not worker.is_alive()
    finally:
        client.close()
        cluster.close()
    assert "error" not in result, result.get("error")
    rows = result["rows"]
    assert _comparable(rows) == _comparable(serial)
    assert len(os.listdir(dask_out / "runs")) >= 2 * len(tasks)


def test_wallguard_eval_writes_the_table_report_and_plots(tmp_path, capsys):
    suite = write_tiny_suite(tmp_path)
    out = tmp_path / "eval"
    code = main(
        [
            "eval",
            str(suite),
            "--out",
            str(out),
            "--controllers",
            "none,zones,wallguard",
            "--operators",
            "path,noisy",
            "--split",
            "test",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    assert code == 0
    table = (out / "results.csv").read_text(encoding="utf-8").splitlines()
    assert len(table) == 1 + 2 * 3 * 2
    report = (out / "report.md").read_text(encoding="utf-8")
    assert (
        "## Controllers side by side" in report and "wallguard sim" in report
    ) or "Every run" in report
    for name in ("rates-path.png", "rates-noisy.png", "distributions.png", "trajectories.png"):
        assert (out / name).stat().st_size > 1000
    assert "wrote" in capsys.readouterr().out


def test_wallguard_eval_names_an_unknown_controller(tmp_path, capsys):
    code = main(
        [
            "eval",
            str(write_tiny_suite(tmp_path)),
            "--out",
            str(tmp_path / "o"),
            "--controllers",
            "nav2",
        ]
    )
    assert code == 2
    assert "unknown controller 'nav2'" in capsys.readouterr().err


def test_a_parameter_file_is_a_controller_under_its_label(tmp_path):
    import tomli_w

    from avoidance import preset

    path = tmp_path / "mine.toml"
    path.write_text(tomli_w.dumps(preset("paper-exp2").to_dict()), encoding="utf-8")
    spec = controller_spec(f"tuned={path}")
    assert spec.name == "tuned" and spec.kind == "impedance" and not spec.guard
    assert spec.params == preset("paper-exp2").to_dict()


def test_resume_refuses_an_output_folder_made_with_other_settings(tmp_path, capsys):
    suite = str(write_tiny_suite(tmp_path))
    out = str(tmp_path / "o")
    common = ["eval", suite, "--out", out, "--controllers", "none", "--workers", "1", "--quiet"]
    assert main([*common, "--operators", "path", "--no-plots"]) == 0
    assert main([*common, "--operators", "noisy", "--resume"]) == 2
    assert "made with other settings (operators" in capsys.readouterr().err
