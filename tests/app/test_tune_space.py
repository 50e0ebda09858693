"""The tuning search space makes only valid models, and the front and its knee are what they say."""

import itertools

import optuna
import pytest

from avoidance.params import MAX_STIFFNESS_RATE, params_from_dict
from wallguard.tuning.results import TrialSummary, knee, pareto_front
from wallguard.tuning.space import SearchSpace, suggest
from wallguard.tuning.study import score


def test_every_sampled_trial_is_a_valid_model_with_decreasing_walls() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    space = SearchSpace()
    for _ in range(300):
        trial = study.ask()
        candidate = suggest(trial, space)
        study.tell(trial, 0.0)
        radii = candidate.params.radii
        assert radii[0] <= space.outer_radius[1]
        assert radii[-1] >= space.min_inner_radius
        assert all(a > b for a, b in itertools.pairwise(radii))
        b_e = candidate.params.robot.damping[0]
        for layer in candidate.params.layers:
            assert layer.stiffness[0] / (layer.damping[0] + b_e) <= MAX_STIFFNESS_RATE
        # what a study stores must load back as a parameter file
        assert params_from_dict(candidate.params.to_dict()).radii == radii


def _t(
    number: int, time: float, jerk: float, collisions: float = 0.0, success: float | None = None
) -> TrialSummary:
    rate = 1.0 - collisions if success is None else success
    return TrialSummary(number, time, jerk, collisions, rate, False, {})


def test_the_front_keeps_only_collision_free_non_dominated_trials() -> None:
    trials = [_t(0, 10, 5), _t(1, 12, 2), _t(2, 11, 6), _t(3, 5, 1, collisions=0.1), _t(4, 20, 1)]
    front = pareto_front(trials)
    assert [t.number for t in front] == [0, 1, 4]  # 2 is dominated by 0; 3 collides


def test_the_knee_is_the_front_point_nearest_the_ideal() -> None:
    front = pareto_front([_t(0, 10, 10), _t(1, 11, 1.5), _t(2, 20, 1)])
    chosen = knee(front)
    assert chosen is not None and chosen.number == 1
    assert knee([]) is None


def test_the_knee_passes_over_a_smooth_set_that_reaches_few_goals() -> None:
    # trial 1 is nearly the smoothest and nearly the fastest, but it stops in front of
    # most doorways (30 % of the goals against trial 0's 80 %)
    front = pareto_front([_t(0, 10, 3.0, success=0.8), _t(1, 11, 1.2, success=0.3),
                          _t(2, 20, 1.0, success=0.25)])  # fmt: skip
    assert [t.number for t in front] == [0, 1, 2]
    without_floor = knee(front, min_success_share=0.0)
    assert without_floor is not None and without_floor.number == 1
    chosen = knee(front)
    assert chosen is not None and chosen.number == 0


def test_a_failed_run_costs_its_time_limit() -> None:
    rows = [
        {"success": True, "collision": False, "time_to_goal_s": 8.0, "time_limit_s": 30.0, "rms_jerk_mps3": 1.0},
        {"success": False, "collision": True, "time_to_goal_s": None, "time_limit_s": 30.0, "rms_jerk_mps3": 3.0},
    ]
    figures = score(rows)
    assert figures.time_cost_s == pytest.approx(19.0)
    assert figures.collision_rate == pytest.approx(0.5)
    assert figures.discomfort == pytest.approx(2.0)
    with pytest.raises(ValueError, match="at least one"):
        score([])
