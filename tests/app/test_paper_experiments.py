"""The paper's two simulation experiments (section 3) hold as reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wallguard.cli import main
from wallguard.paper import claims, experiment
from wallguard.sim import REST_SPEED


@pytest.fixture(scope="module")
def exp1():
    return experiment("exp1")


@pytest.fixture(scope="module")
def exp2():
    return experiment("exp2")


def test_exp1_robot_passes_its_obstacles_and_reaches_the_target_without_contact(exp1):
    scene, _, result = exp1
    assert result.summary["reached_goal"]
    assert not result.summary["collided"] and result.summary["min_clearance_m"] > 0.0
    # it did pass them: the path goes around obstacles whose walls reach y = 0
    walls_on_path = [o for o in scene.obstacles if abs(o.position[1]) < 0.6]
    assert walls_on_path
    assert all(claim.holds for claim in claims("exp1", result))


def test_exp1_obstacles_slow_and_steer_the_robot(exp1):
    _, _, result = exp1
    trajectory = result.trajectory
    assert trajectory[:, 6].min() < 0.55  # slowed below the nominal 0.6 m/s at some point
    assert np.abs(trajectory[:, 2]).max() > 0.05  # and steered off the straight line
    assert np.abs(trajectory[:, 8]).max() > 0.1  # by a lateral virtual force


def test_exp2_slows_and_comes_to_rest_before_the_obstacle_on_its_path_without_contact(exp2):
    scene, _, result = exp2
    s = result.summary
    assert s["stopped"] and not s["collided"]
    t, x, speed = result.trajectory[:, 0], result.trajectory[:, 1], result.trajectory[:, 6]
    after = t >= s["stop_time_s"]
    assert np.all(speed[after] < REST_SPEED)
    on_path = next(o for o in scene.obstacles if o.name == "on-path")
    assert x[-1] < on_path.position[0] - scene.robot.radius
    # it rests against the stiff inner wall (q_2 = 0.4 m), as the paper describes
    assert abs((on_path.position[0] - x[-1]) - 0.4) < 0.02
    # and it slowed gradually first: the speed passes through the outer soft wall's range
    assert np.any((speed > 0.05) & (speed < 0.15))
    assert all(claim.holds for claim in claims("exp2", result))


def test_paper_command_writes_the_figures_and_reports_the_claims(tmp_path, capsys):
    status = main(["paper", "exp2", "--out", str(tmp_path)])
    assert status == 0
    for name in (
        "trajectory.csv",
        "summary.json",
        "params.json",
        "fig3_path.png",
        "fig4_timeseries.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "fig3_path.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "[holds] the robot slows and comes to rest" in out
    params = json.loads((tmp_path / "params.json").read_text())
    assert params["robot"]["damping"] == [2.0, 2.0]


def test_a_robot_damping_too_low_for_exp2_never_reaches_the_stiff_wall():
    """B_e v_e / K_1 below the outer wall's width: the robot rests in the soft wall."""
    _, _, result = experiment("exp2", b_e=0.5)
    final_gap = 2.0 - result.trajectory[-1, 1]
    assert final_gap > 0.45  # e_ss = 0.5 * 0.2 / 1 = 0.1 m into the 0.6 m wall


def test_a_tracked_differential_drive_on_exp1_reaches_the_target_without_contact():
    """`wallguard sim --robot diffdrive`: eqs. 11-13 turn the corrected velocity into wheels."""
    _scene, _, result = experiment("exp1", robot="diffdrive")
    assert result.summary["reached_goal"] and not result.summary["collided"]
    # within the Create 2's 0.5 m/s wheels, and it turned (theta varies) to pass obstacles
    assert result.summary["max_speed_mps"] <= 0.5 + 1e-6
    assert np.ptp(result.trajectory[:, 3]) > 0.1


def test_a_tracked_differential_drive_on_exp2_stops_before_the_obstacle():
    _, _, result = experiment("exp2", robot="diffdrive")
    assert result.summary["stopped"] and not result.summary["collided"]
