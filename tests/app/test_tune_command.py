"""`wallguard tune`: seeded, resumable, its outputs usable as a parameter file."""

from pathlib import Path

import optuna
import pytest

from avoidance.params import load_params
from wallguard.cli import main
from wallguard.tuning.study import open_study, requeue_interrupted

TINY_SUITE = """\
name = "tiny"
profile = "create2"
model = "pointmass"
wallguard_params = "paper-exp2"
dt = 0.05
train_seeds = 1
test_seeds = 1

[robot]
radius = 0.17
speed = 0.4
max_speed = 0.5
goal_tolerance = 0.2

[[families]]
name = "head-on"
kind = "head_on"
speed = [0.3, 0.4]
"""


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SUITE, encoding="utf-8")
    return path


def _tune(suite: Path, out: Path, trials: int, *extra: str) -> int:
    argv = ["tune", str(suite), "--out", str(out), "--trials", str(trials), "--workers", "1"]
    return main([*argv, "--batch", "1", "--quiet", *extra])


def test_tune_writes_the_front_and_a_chosen_set_that_loads_as_a_parameter_file(
    suite: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    assert _tune(suite, out, 2, "--no-test") == 0
    for name in ("pareto.csv", "pareto.png", "summary.json", "study.journal"):
        assert (out / name).is_file(), name
    chosen = load_params(out / "chosen-params.toml")
    assert chosen.name == "tuned"
    header = (out / "chosen-params.toml").read_text(encoding="utf-8").splitlines()[:12]
    assert any(line.startswith("# suite: ") for line in header)
    assert any(line.startswith("# seed: 0") for line in header)


def test_resume_keeps_the_finished_trials_and_adds_only_the_missing_ones(
    suite: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    assert _tune(suite, out, 1, "--no-test") == 0
    first = optuna.load_study(
        study_name="wallguard-tune",
        storage=optuna.storages.JournalStorage(
            optuna.storages.journal.JournalFileBackend(str(out / "study.journal"))
        ),
    ).trials[0].params
    # without --resume an existing study is refused, nothing is overwritten
    assert _tune(suite, out, 2, "--no-test") == 2
    assert _tune(suite, out, 2, "--no-test", "--resume") == 0
    study = optuna.load_study(
        study_name="wallguard-tune",
        storage=optuna.storages.JournalStorage(
            optuna.storages.journal.JournalFileBackend(str(out / "study.journal"))
        ),
    )
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2
    assert complete[0].params == first


def test_a_trial_a_killed_run_left_running_is_asked_again_first(tmp_path: Path) -> None:
    journal = tmp_path / "study.journal"
    study = open_study(journal, optuna.samplers.RandomSampler(seed=1), resume=False)
    interrupted = study.ask()
    interrupted.suggest_float("q_1", 0.4, 1.2)
    # the run dies here; a new one opens the same journal
    again = open_study(journal, optuna.samplers.RandomSampler(seed=2), resume=True)
    assert requeue_interrupted(again) == 1
    assert again.trials[0].state == optuna.trial.TrialState.FAIL
    retry = again.ask()
    assert retry.suggest_float("q_1", 0.4, 1.2) == interrupted.params["q_1"]
