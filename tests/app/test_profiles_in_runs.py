"""Robot profiles in every run (issue 10, "Robot profiles" and "Done when"): ``--profile``
and a scene's ``[robot] profile`` choose the run's avoidance, ``wallguard sim`` with the
``create2`` and ``wheelchair`` profiles never touches anything in the shipped scenes and
the paper's layouts, and the paper's runs keep the model alone."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from avoidance import resolve_params
from avoidance.safety import ProfileError, SafetyLayer, load_profile
from datasets.errors import SceneFileError
from datasets.paper_layouts import exp1_scene, exp2_scene
from datasets.scene import SCENES_DIR, load_scene, scene_from_dict
from wallguard.cli import main
from wallguard.paper import experiment
from wallguard.runtime.guarding import (
    FootprintPoints,
    footprint_clearances,
    guarding_for,
    resolve_profile,
)
from wallguard.sim import simulate

SHIPPED = sorted(p.stem for p in Path(SCENES_DIR).glob("*.toml"))
#: Seconds of each shipped scene driven per profile (the scenes run 8-60 s; the first
#: 20 s hold every approach to an obstacle, and keep the suite fast).
SHIPPED_DURATION = 20.0
#: The wheelchair's control period in those runs, seconds (its outline is many points).
WHEELCHAIR_PERIOD = 0.04

SAFETY_KEYS = {
    "comfort_max_accel_mps2",
    "comfort_max_jerk_mps3",
    "rms_jerk_mps3",
    "emergency_events",
    "emergency_time_s",
    "unintended_motion_m",
    "intervention",
    "profile",
}
MOTION_KEYS = {
    "reached_goal",
    "collided",
    "min_clearance_m",
    "time_s",
    "stopped",
    "path_length_m",
    "max_speed_mps",
    "max_accel_mps2",
    "max_jerk_mps3",
    "guard",
}

SCENE_TEXT = """
duration = 3.0
dt = 0.05
params = "paper-exp1"
[robot]
speed = 0.4
goal = [3.0, 0.0]
{profile}
[[obstacles]]
kind = "circle"
center = [1.5, 0.15]
radius = 0.15
"""


def _run(scene, profile, params=None):
    period = WHEELCHAIR_PERIOD if profile == "wheelchair" else None
    duration = min(scene.duration, SHIPPED_DURATION)
    return simulate(
        scene,
        resolve_params(scene.params if params is None else params),
        profile=profile,
        duration=duration,
        control_period=period,
    )


# -- choosing the profile -----------------------------------------------------------------


def test_a_run_that_names_no_profile_is_a_create2_with_the_safety_layer():
    scene = load_scene("paper_exp2")
    assert scene.robot.profile is None
    chosen = resolve_profile(None, scene)
    assert chosen.name == "create2" and chosen.safety.enabled
    guarding = guarding_for(chosen, speed_limit=scene.robot.max_speed)
    assert isinstance(guarding.guard, SafetyLayer)
    assert guarding.speed_limit == 0.5  # the profile's speed, below the scene's 1.0 m/s
    assert guarding.model_points is None  # the reference circle: the model's points are X_o


def test_the_paper_profile_is_the_model_alone_and_the_wheelchair_maps_points_on_its_boundary():
    paper = guarding_for(load_profile("paper"), speed_limit=1.0)
    assert paper.guard is None and paper.model_points is None and paper.speed_limit == 1.0
    chair = guarding_for(load_profile("wheelchair"), speed_limit=2.0, wheel_base=0.5)
    assert isinstance(chair.model_points, FootprintPoints) and chair.speed_limit == 1.5
    # the drive can brake as hard as the stopping rule assumes
    assert chair.tracker is not None and chair.tracker.max_wheel_accel == 2.0
    # a point 0.4 m ahead of the chair's front is 0.4 m + the reference radius (its
    # half-width, 0.33 m) from the model's X_e
    front = 0.55 + 0.25
    virtual = chair.model_points((0.0, 0.0, 0.0), np.array([[front + 0.4, 0.0]]))
    assert np.hypot(*virtual[0]) == pytest.approx(0.4 + 0.33)


def test_the_scene_names_its_profile_and_the_option_overrides_it(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENE_TEXT.format(profile='profile = "wheelchair"'))
    scene = load_scene(path)
    assert scene.robot.profile == "wheelchair"
    assert resolve_profile(None, scene).name == "wheelchair"
    assert resolve_profile("paper", scene).name == "paper"
    out = tmp_path / "out"
    assert main(["sim", str(path), "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["profile"] == "wheelchair"
    assert main(["sim", str(path), "--out", str(out), "--profile", "create2"]) == 0
    assert json.loads((out / "summary.json").read_text())["profile"] == "create2"


def test_a_profile_file_next_to_the_scene_is_found_from_the_scene(tmp_path):
    data = load_profile("create2").to_dict()
    (tmp_path / "mine.toml").write_text(
        "\n".join(
            [f'name = "mine"\nreference_radius = {data["reference_radius"]}']
            + [
                f"[{table}]\n"
                + "\n".join(
                    f"{k} = {json.dumps(v) if not isinstance(v, bool) else str(v).lower()}"
                    for k, v in data[table].items()
                )
                for table in ("footprint", "limits", "safety")
            ]
        )
    )
    path = tmp_path / "s.toml"
    path.write_text(SCENE_TEXT.format(profile='profile = "mine.toml"'))
    scene = load_scene(path)
    assert Path(scene.robot.profile) == tmp_path / "mine.toml"
    assert resolve_profile(None, scene).name == "mine"


def test_a_bad_profile_is_an_error_that_names_where_it_came_from(tmp_path, capsys):
    with pytest.raises(SceneFileError, match=r"\[robot\].*profile"):
        scene_from_dict({"robot": {"goal": [1.0, 0.0], "profile": 3}}, where="s.toml")
    path = tmp_path / "s.toml"
    path.write_text(SCENE_TEXT.format(profile='profile = "tricycle"'))
    with pytest.raises(ProfileError, match=r"s.toml \[robot\] profile 'tricycle'"):
        resolve_profile(None, load_scene(path))
    assert main(["sim", str(path), "--out", str(tmp_path / "o"), "--profile", "nope"]) == 2
    assert "--profile 'nope'" in capsys.readouterr().err


def test_the_summary_gains_the_safety_figures_and_keeps_its_keys(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENE_TEXT.format(profile=""))
    out = tmp_path / "out"
    assert main(["sim", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SAFETY_KEYS | MOTION_KEYS <= set(summary)
    assert summary["profile"] == "create2" and summary["guard"] is not None
    # the command of 0.4 m/s is within the create2's limit: no motion it did not ask for
    assert summary["unintended_motion_m"] == 0.0
    assert summary["comfort_max_accel_mps2"] <= load_profile("create2").limits.comfort_acceleration


# -- the paper's runs --------------------------------------------------------------------


def test_wallguard_paper_runs_the_paper_profile_and_still_reproduces_the_paper():
    _, _, exp1 = experiment("exp1")
    _, _, exp2 = experiment("exp2")
    assert exp1.summary["profile"] == exp2.summary["profile"] == "paper"
    assert exp1.summary["guard"] is None
    assert exp1.summary["time_to_goal_s"] == pytest.approx(8.41, abs=1e-9)
    assert exp2.summary["stop_time_s"] == pytest.approx(10.93, abs=1e-9)


def test_the_paper_scene_under_create2_is_clipped_to_its_speed_and_still_reaches_the_goal():
    scene = load_scene("paper_exp1")
    result = simulate(scene, resolve_params(scene.params))
    s = result.summary
    assert s["profile"] == "create2" and s["nominal_clipped"]  # 0.6 m/s asked, 0.5 allowed
    assert s["max_speed_mps"] <= 0.5 + 1e-9
    assert s["reached_goal"] and not s["collided"]


# -- no contact in the shipped scenes and the paper's layouts ---------------------------


@pytest.mark.parametrize("profile", ["create2", "wheelchair"])
@pytest.mark.parametrize("name", SHIPPED)
def test_sim_never_touches_anything_in_the_shipped_scenes(name, profile):
    scene = load_scene(name)
    s = _run(scene, profile).summary
    assert not s["collided"], s
    assert s["min_clearance_m"] is not None and s["min_clearance_m"] > 0.0, s
    # from the executed positions: while the goal's direction turns, what the drive still
    # moves along the old one becomes slightly against the new command and brakes down
    # (docs/safety.md §2: at most 0.29 mm, the Create 2 in paper exp 1); nothing is pushed
    assert s["unintended_motion_m"] < 1e-3


PAPER_LAYOUTS = {
    **{f"exp1-seed{seed}": (lambda seed=seed: exp1_scene(seed)) for seed in (1, 2, 3, 4)},
    "exp2": exp2_scene,
}


@pytest.mark.parametrize("profile", ["create2", "wheelchair"])
@pytest.mark.parametrize("layout", sorted(PAPER_LAYOUTS))
def test_sim_never_touches_anything_in_the_papers_layouts(layout, profile):
    scene = PAPER_LAYOUTS[layout]()
    s = _run(scene, profile).summary
    assert not s["collided"], s
    assert s["min_clearance_m"] > 0.0, s


# the tuned preset was tuned on generated suite scenes, never on these
TUNED_LAYOUTS = {
    **{name: (lambda name=name: load_scene(name)) for name in SHIPPED},
    **PAPER_LAYOUTS,
}


@pytest.mark.parametrize("layout", sorted(TUNED_LAYOUTS))
def test_the_tuned_wheelchair_preset_never_touches_anything_or_moves_unasked(layout):
    s = _run(TUNED_LAYOUTS[layout](), "wheelchair", params="wheelchair-tuned").summary
    assert not s["collided"], s
    assert s["min_clearance_m"] is not None and s["min_clearance_m"] > 0.0, s
    # known residual (see docs/safety.md §2): a component against the command left from
    # the previous period may brake down, and a turning command makes it one; measured
    # here at most 3.1e-8 m in a run (exp1-seed4). A push would be millimetres or more.
    assert s["unintended_motion_m"] < 1e-6


def test_the_wheelchairs_clearance_is_measured_from_its_rectangle():
    # a pillar 0.3 m from the chair's front: the scene's circle (0.17 m) would say 0.85 m
    scene = replace(load_scene("paper_exp2"), obstacles=(load_scene("paper_exp2").obstacles[0],))
    chair = load_profile("wheelchair")
    obstacle = scene.obstacles[0]
    x, y = obstacle.position if hasattr(obstacle, "position") else obstacle.center
    radius = getattr(obstacle, "radius", 0.0)
    front = 0.55 + 0.25
    pose = np.array([[x - radius - front - 0.3, y, 0.0]])
    got = footprint_clearances(scene, chair, pose, np.zeros(1))
    assert got[0] == pytest.approx(0.3, abs=1e-9)
    # turned by 90 degrees, the side is 0.33 m from the centre line
    side = np.array([[x - radius - 0.33 - 0.3, y, math.pi / 2]])
    assert footprint_clearances(scene, chair, side, np.zeros(1))[0] == pytest.approx(0.3, abs=1e-9)


def test_the_running_safety_figures_equal_the_summary_of_every_tick():
    # a live run keeps bounded memory: its figures come from RunningMotionFigures, fed the
    # ticks; a list of ticks' from their rows (wallguard.runs.motion_figures)
    from wallguard.figures import RunningMotionFigures
    from wallguard.runs import motion_figures, trajectory_from_ticks

    # the chair starts close to a box in the cluttered room: it brakes as an emergency first
    scene = load_scene("cluttered_room")
    params = resolve_params(scene.params)
    result = simulate(
        scene, params, profile="wheelchair", duration=4.0, control_period=WHEELCHAIR_PERIOD
    )
    running = RunningMotionFigures()
    for tick in result.ticks:
        running(tick)
    velocities = np.array([t.velocity for t in result.ticks]).reshape(-1, 2)
    rows = trajectory_from_ticks(scene, load_profile("wheelchair"), result.ticks, velocities)
    expected = motion_figures(rows, result.ticks)
    got = running.figures()
    assert set(got) == set(expected)
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert expected["emergency_events"] >= 1 and expected["emergency_time_s"] > 0.0
    assert expected["intervention"] > 0.0 and expected["rms_jerk_mps3"] > 0.0
