"""The safety layer's claims (issue 10 §1-§3, §5, §6) through the real loop and simulator:
``wallguard.sim.simulate`` and the session ``wallguard live`` assembles, with the robot
profile's avoidance built by ``wallguard.runtime.guarding`` - no hand-made loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from impedance_strategies import any_valid_params

from avoidance import preset, resolve_params
from avoidance.safety import load_profile, stopping_distance
from datasets.scene import load_scene
from interfaces.scene import CircleObstacle, RobotSpec, Scene
from wallguard.runtime.frame_sources import TickFrames
from wallguard.runtime.guarding import guarding_for
from wallguard.runtime.loop import Loop, LoopParams, run_virtual
from wallguard.runtime.perceivers import OraclePerceiver, depth_obstacle_source
from wallguard.runtime.robot_backends import PointMassRobot
from wallguard.runtime.session import (
    RobotBackendSpec,
    SensorSpec,
    Session,
    SessionOptions,
    closed_loop_summary,
)
from wallguard.sim import simulate

PILLAR = 0.15  # m, the issue's pillar radius
HEAD_ON_SPEEDS = [0.3, 0.6, 0.8, 1.0, 1.5]


def front(profile_name: str) -> float:
    """Metres from the rotation centre to the footprint's front."""
    fp = load_profile(profile_name).footprint
    return 5.0 - float(fp.signed_distance((0.0, 0.0, 0.0), [[5.0, 0.0]])[0])


def head_on_scene(speed: float, gap: float, profile_name: str, duration: float) -> Scene:
    """The robot at the origin commanded straight at ``speed`` towards a pillar whose
    surface is ``gap`` metres ahead of the footprint's front."""
    return Scene(
        robot=RobotSpec(mode="constant", velocity=(speed, 0.0), speed=speed, max_speed=2.0),
        obstacles=(CircleObstacle((front(profile_name) + gap + PILLAR, 0.0), PILLAR),),
        duration=duration,
        dt=0.02,
        params="paper-exp1",
        name="head_on",
    )


# -- §1: no contact whatever the impedance parameters -----------------------------------


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
@pytest.mark.parametrize("speed", HEAD_ON_SPEEDS)
def test_both_paper_presets_head_on_stop_before_the_pillar_within_the_comfort_limit(
    profile_name, preset_name, speed
):
    # issue 10: exp-1 alone touched the pillar at 0.6 m/s (-0.026 m) and 0.8 m/s (-0.10 m)
    profile = load_profile(profile_name)
    reached = min(speed, profile.limits.max_speed)
    scene = head_on_scene(speed, 2.5, profile_name, 2.5 / reached + 2.0)
    s = simulate(scene, preset(preset_name), profile=profile_name).summary
    assert not s["collided"]
    assert s["min_clearance_m"] >= profile.safety.stop_margin - 1e-9
    assert s["emergency_time_s"] == 0.0  # 2.5 m is room for a comfortable stop
    assert s["comfort_max_accel_mps2"] <= profile.limits.comfort_acceleration + 1e-9
    assert s["max_speed_mps"] <= reached + 1e-9
    assert s["unintended_motion_m"] == 0.0


def test_the_model_alone_still_touches_the_pillar_head_on_as_the_issue_measured():
    # the same run with the paper profile: the reason for the layer (and a test that can fail)
    scene = head_on_scene(0.8, 2.5, "create2", 6.0)
    s = simulate(scene, preset("paper-exp1"), profile="paper").summary
    assert s["collided"] and s["min_clearance_m"] < 0.0


circles = st.lists(
    st.tuples(st.floats(-1.5, 3.5), st.floats(-2.0, 2.0), st.floats(0.05, 0.5)),
    min_size=1,
    max_size=5,
)
# a command below 1 cm/s is no command (the summary counts motion under 1 mm/s as none)
commands = st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)).map(
    lambda c: c if math.hypot(*c) >= 0.01 else (0.0, 0.0)
)
#: hypothesis examples per profile (each is a 3 s simulated run)
EXAMPLES = 40


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink],
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(params=any_valid_params(), layout=circles, command=commands)
def test_any_parameters_any_static_obstacles_any_command_never_make_contact(
    profile_name, params, layout, command
):
    heading = math.atan2(command[1], command[0]) if math.hypot(*command) > 0 else 0.0
    obstacles = tuple(CircleObstacle((x, y), r) for x, y, r in layout)
    scene = Scene(
        robot=RobotSpec(theta=heading, mode="constant", velocity=command, speed=1.0, max_speed=4.0),
        obstacles=obstacles,
        duration=3.0,
        dt=0.05,
        params="paper-exp1",
        name="random",
    )
    profile = load_profile(profile_name)
    start = profile.footprint.signed_distance(
        (0.0, 0.0, heading), np.array([o.center for o in obstacles])
    ) - np.array([o.radius for o in obstacles])
    # a start outside the margin, and far enough for the drive to stop from the speed it
    # starts at (the point mass starts at its command; a real drive cannot stop at once)
    v0 = min(math.hypot(*command), profile.limits.max_speed)
    reaction = profile.safety.latency_budget + profile.drive.response_time + 0.05
    stop = float(stopping_distance(v0, reaction, profile.limits.emergency_deceleration))
    assume(start.min() >= profile.safety.stop_margin + 0.01 + stop)
    s = simulate(scene, params, profile=profile_name, control_period=0.05).summary
    assert not s["collided"], s
    assert s["min_clearance_m"] > 0.0
    assert s["unintended_motion_m"] == pytest.approx(0.0, abs=1e-9)


def test_an_unbounded_nominal_speed_is_clipped_before_the_model_and_makes_no_contact():
    # issue 10 §6: --nominal forward:1e9 with exact obstacles ended in contact
    scene = head_on_scene(0.2, 1.5, "create2", 6.0)
    options = SessionOptions(
        params=resolve_params("paper-exp1"),
        nominal="forward:1e9",
        perception="oracle",
        rate=20.0,
        loop=LoopParams(frame_period=0.05, speed_limit=10.0),
        virtual_time=True,
    )
    ticks = []
    with Session(
        SensorSpec("synthetic", "head_on"), RobotBackendSpec("sim"), options, scene=scene
    ) as session:
        assert session.profile.name == "create2"
        report = session.run(6.0, on_tick=ticks.append)
    s = closed_loop_summary(scene, ticks, report, profile="create2")
    assert not s["collided"] and s["min_clearance_m"] > 0.0, s
    assert s["nominal_clipped"] and max(t.speed for t in ticks) <= 0.5 + 1e-9
    assert np.hypot(*ticks[0].nominal) == pytest.approx(0.5)


# -- §2: no motion the operator did not ask for -----------------------------------------


@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
def test_a_parked_robot_does_not_move_when_a_person_walks_up_to_it(preset_name):
    # the paper's model pushes it backwards at the person's 0.2 m/s, where the camera is blind
    person = CircleObstacle((1.5, 0.0), 0.2, velocity=(-0.2, 0.0))
    scene = Scene(
        robot=RobotSpec(mode="constant", velocity=(0.0, 0.0), speed=0.0),
        obstacles=(person,),
        duration=5.0,
        dt=0.02,
        params=preset_name,
        name="parked",
    )
    guarded = simulate(scene, preset(preset_name), profile="create2")
    np.testing.assert_array_equal(guarded.trajectory[:, 1:3], 0.0)
    assert guarded.summary["unintended_motion_m"] == 0.0
    assert guarded.summary["path_length_m"] == 0.0
    # without the layer (the paper) it yields: it is pushed back
    alone = simulate(scene, preset(preset_name), profile="paper")
    assert alone.trajectory[-1, 1] < -0.1


class Release:
    """An operator that drives at ``speed`` along +x until ``at`` seconds, then lets go."""

    finished = False

    def __init__(self, speed: float, at: float) -> None:
        self.speed, self.at = speed, at

    def nominal(self, t: float, pose) -> np.ndarray:
        return np.array([self.speed if t < self.at - 1e-9 else 0.0, 0.0])

    def close(self) -> None:
        return None


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
def test_releasing_the_command_stops_within_the_comfortable_distance_plus_latency(profile_name):
    # issue 10: with the exp-1 wall 0.59 m ahead the paper's inertia carried it 0.37 m on;
    # here 0.9 m ahead at the release, so that the stopping rule does not bind before it
    # (with the drive's response in the rule, 0.59 m is inside the chair's comfortable stop)
    profile = load_profile(profile_name)
    speed, at, period = min(0.6, profile.limits.max_speed), 0.5, 0.02  # create2: 0.5 m/s
    scene = Scene(
        robot=RobotSpec(mode="constant", velocity=(speed, 0.0), speed=speed, max_speed=2.0),
        obstacles=(
            CircleObstacle((front(profile_name) + speed * at + 0.9 + PILLAR, 0.0), PILLAR),
        ),
        duration=4.0,
        dt=period,
        params="paper-exp1",
        name="release",
    )
    guarding = guarding_for(profile, speed_limit=scene.robot.max_speed)
    robot = PointMassRobot((0.0, 0.0, 0.0), (speed, 0.0))
    loop = Loop(
        OraclePerceiver(scene, robot.true_pose),
        preset("paper-exp1"),
        Release(speed, at),
        robot,
        settings=guarding.loop_settings(LoopParams(frame_period=period)),
        virtual_time=True,
        substep=0.001,
        **guarding.loop_arguments(),
    )
    loop.controller.reset((speed, 0.0))
    assert loop.guard is not None
    loop.guard.reset((speed, 0.0))
    frames = TickFrames()
    ticks = []
    run_virtual(
        loop, lambda t, i: frames.frame(robot.true_pose(), t, i), period, 4.0, on_tick=ticks.append
    )
    released = next(k for k, t in enumerate(ticks) if t.t >= at - 1e-9)
    v = float(np.hypot(*ticks[released - 1].velocity))
    travelled = ticks[-1].pose[0] - ticks[released].pose[0]
    lim = profile.limits
    # the reaction the rule charges: latency and the drive's response time
    latency = max(profile.safety.latency_budget, period) + profile.drive.response_time
    bound = float(stopping_distance(v, latency, lim.comfort_acceleration, lim.comfort_jerk))
    assert v == pytest.approx(speed, abs=0.01)
    assert ticks[-1].speed == 0.0
    assert travelled <= bound
    assert travelled >= v * v / (2 * lim.comfort_acceleration)  # a ramp, not a wall


# -- §5: drop-offs with the depth camera in the loop -------------------------------------


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
def test_driving_at_a_step_down_with_the_depth_camera_stops_before_the_edge(profile_name):
    # the shipped step_down scene: a 0.2 m step 2.5 m ahead, commanded at 0.8 m/s
    scene = load_scene("step_down")
    source = depth_obstacle_source(
        scene,
        "realsense-d435",
        width=160,
        height=120,
        seed=0,
        footprint=load_profile(profile_name).footprint,
    )
    result = simulate(
        scene,
        resolve_params(scene.params),
        obstacles=source,
        control_period=1 / 15,
        profile=profile_name,
        duration=6.0,
    )
    s = result.summary
    profile = load_profile(profile_name)
    assert not s["collided"], s
    # at rest (below 1 cm/s): the perceived edge converges towards the true one as the
    # robot comes closer (reported early, never late), so the cap may still let it creep
    assert s["final_speed_mps"] < 0.01
    last_second = result.trajectory[result.trajectory[:, 0] >= result.trajectory[-1, 0] - 1.0]
    assert float(np.hypot(*(last_second[-1, 1:3] - last_second[0, 1:3]))) < 0.01
    # the clearance counts the step's opening: the robot rests short of the edge by the margin
    assert s["min_clearance_m"] >= profile.safety.stop_margin - 1e-9
    assert s["max_speed_mps"] == pytest.approx(min(0.8, profile.limits.max_speed))
