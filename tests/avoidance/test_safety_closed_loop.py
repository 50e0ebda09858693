"""The safety layer in a small closed loop of the real parts (issue 10 §1-§3).

ImpedanceController (the paper's model) -> SafetyLayer -> a point mass that moves at the
commanded velocity (the paper's robot), with exact nearest points of circular obstacles
computed from the footprint. The point mass carries the profile's footprint, its heading
following the operator's command at most at the layer's yaw-rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from impedance_strategies import any_valid_params

from avoidance import (
    ImpedanceController,
    ImpedanceParams,
    RobotProfile,
    SafetyLayer,
    SafetyRequest,
    load_profile,
    model_points,
    preset,
    safety_summary,
)
from avoidance.safety import MotionRequest, stopping_distance
from interfaces.drive import DRIVE_STEP, respond

DT = 0.05  # a 20 Hz camera


@dataclass
class Run:
    """A closed-loop run: per period t, command, output, emergency, the least clearance
    over the period, position and the drive's velocity at its end."""

    t: np.ndarray
    command: np.ndarray
    output: np.ndarray
    emergency: np.ndarray
    clearance: np.ndarray
    position: np.ndarray
    executed: np.ndarray  # (N, 2) m/s: the drive's velocity at the end of each period

    def summary(self) -> dict[str, float | int]:
        """The run's figures from the executed motion (the drive's velocity)."""
        return safety_summary(self.t, self.command, self.executed, self.emergency)


def nearest_points(profile: RobotProfile, pose, circles: np.ndarray):
    """What perception reports of circles (cx, cy, r): each outline sampled every 2 cm
    (as the guard's points are), and the exact clearances of the footprint to them."""
    centres, radii = circles[:, :2], circles[:, 2]
    outlines = []
    for (cx, cy), r in zip(centres, radii):
        n = max(8, math.ceil(2 * math.pi * r / 0.02))
        a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        outlines.append(np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1))
    return np.concatenate(outlines), exact_clearances(profile, pose, circles)


def model_nearest(profile: RobotProfile, pose, circles: np.ndarray) -> np.ndarray:
    """(C, 2) each circle's point nearest the footprint: the model's X_o."""
    centres, radii = circles[:, :2], circles[:, 2]
    _, boundary, _ = profile.footprint.nearest(pose, centres)
    towards = boundary - centres
    length = np.hypot(*towards.T)
    length = np.where(length > 0, length, 1.0)
    return centres + radii[:, None] * towards / length[:, None]


def exact_clearances(profile: RobotProfile, pose, circles: np.ndarray) -> np.ndarray:
    """(C,) metres from the footprint at ``pose`` to each circle (cx, cy, r)."""
    return profile.footprint.signed_distance(pose, circles[:, :2]) - circles[:, 2]


def front_distance(profile: RobotProfile) -> float:
    """Metres from the rotation centre to the footprint's front."""
    return 5.0 - float(profile.footprint.signed_distance((0.0, 0.0, 0.0), [[5.0, 0.0]])[0])


def drive(
    profile: RobotProfile,
    params: ImpedanceParams,
    circles,
    commands,
    *,
    duration: float = 4.0,
    start=(0.0, 0.0),
    moving: bool = False,
    obstacle_velocity=(0.0, 0.0),
    seen_sectors=None,
) -> Run:
    """Drive ``commands`` (a list of (t_from, (vx, vy))) through model, layer (``step``,
    then ``admit``), and a point mass that follows the layer's command through the
    profile's drive (``interfaces.drive.respond`` every 5 ms), its heading turning towards
    the command at most at the yaw-rate limit. The clearance is the exact one of the
    circles, at every 5 ms step."""
    circles = np.array(circles, dtype=np.float64).reshape(-1, 3)
    v_obs = np.asarray(obstacle_velocity, dtype=np.float64)
    schedule = [(t0, np.asarray(c, dtype=np.float64)) for t0, c in commands]
    first = profile.clip_command(schedule[0][1])
    v0 = first if moving else np.zeros(2)
    speed_limit = profile.limits.max_speed
    controller = ImpedanceController(params, initial_velocity=v0, speed_limit=speed_limit)
    layer = SafetyLayer(profile)
    layer.reset(v0)
    xy = np.array(start, dtype=np.float64)
    theta = math.atan2(first[1], first[0]) if np.hypot(*first) > 0 else 0.0
    state = [float(v0[0]), float(v0[1]), 0.0]  # world (vx, vy), heading rate
    drive_limits = profile.drive
    rows = []
    substeps = round(DT / DRIVE_STEP)
    for k in range(round(duration / DT)):
        t = k * DT
        command = profile.clip_command([c for t0, c in schedule if t0 <= t + 1e-9][-1])
        pose = (float(xy[0]), float(xy[1]), theta)
        points, clearance = nearest_points(profile, pose, circles)
        nearest = model_nearest(profile, pose, circles)
        virtual = model_points(profile.footprint, pose, nearest, profile.reference_radius)
        result = controller.step(
            xy, virtual, command, DT, obstacle_velocities=np.tile(v_obs, (len(nearest), 1))
        )
        decision = layer.step(
            SafetyRequest(
                dt=DT,
                pose=pose,
                operator_velocity=command,
                model_velocity=result.velocity,
                obstacles_world=points,
                latency=DT,
                seen_sectors=seen_sectors,
            )
        )
        # the heading follows the command, as fast as the layer lets it turn
        turn = 0.0
        if np.hypot(*command) > 0:
            turn = math.remainder(math.atan2(command[1], command[0]) - theta, math.tau)
            limit = min(decision.max_angular_speed, profile.limits.max_angular_speed) * DT
            turn = max(-limit, min(limit, turn))
        c, s = math.cos(theta), math.sin(theta)
        v = decision.velocity
        twist = np.array((c * v[0] + s * v[1], -s * v[0] + c * v[1], turn / DT))
        body_state = np.array(
            (c * state[0] + s * state[1], -s * state[0] + c * state[1], state[2])
        )
        admitted = layer.admit(
            MotionRequest(
                dt=DT,
                pose=pose,
                state=body_state,
                command=twist,
                points_world=points,
                latency=DT,
                holonomic=True,
                operator_velocity=command,
                seen_sectors=seen_sectors,
            )
        )
        kept = admitted.command
        out = np.array((c * kept[0] - s * kept[1], s * kept[0] + c * kept[1]))
        target = (float(out[0]), float(out[1]), float(kept[2]))
        least = clearance.min()
        for _ in range(substeps):
            new = respond(tuple(state), target, DRIVE_STEP, drive_limits)
            xy = xy + DRIVE_STEP * 0.5 * (np.array(state[:2]) + np.array(new[:2]))
            theta += DRIVE_STEP * 0.5 * (state[2] + new[2])
            state = list(new)
            circles[:, :2] += DRIVE_STEP * v_obs
            least = min(least, exact_clearances(profile, (xy[0], xy[1], theta), circles).min())
        emergency = decision.emergency or admitted.emergency
        rows.append((t, *command, *out, emergency, least, *xy, *state[:2]))
    a = np.array(rows)
    return Run(
        a[:, 0], a[:, 1:3], a[:, 3:5], a[:, 5].astype(bool), a[:, 6], a[:, 7:9], a[:, 9:11]
    )


# -- §1: no contact whatever the impedance parameters -----------------------------------


circle = st.tuples(st.floats(-1.5, 3.5), st.floats(-2.0, 2.0), st.floats(0.05, 0.5))
command = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(
    params=any_valid_params(),
    circles=st.lists(circle, min_size=1, max_size=5),
    first=command,
    second=command,
)
def test_any_parameters_any_obstacles_any_command_never_make_contact(
    profile_name, params, circles, first, second
):
    profile = load_profile(profile_name)
    circles = np.array(circles)
    _, clearance = nearest_points(profile, (0.0, 0.0, math.atan2(first[1], first[0])), circles)
    assume(clearance.min() >= profile.safety.stop_margin + 0.01)  # a start outside the margin
    # the command changes half-way: the chair turns towards the new one
    run = drive(profile, params, circles, [(0.0, first), (2.0, second)], duration=4.0)
    assert run.clearance.min() > 0.0
    # with exact obstacles and a valid start, the stop margin itself holds (less the
    # most a turn may eat of it)
    assert run.clearance.min() >= profile.safety.stop_margin * 0.75 - 1e-9


HEAD_ON_SPEEDS = [0.3, 0.6, 0.8, 1.0, 1.5]


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
@pytest.mark.parametrize("speed", HEAD_ON_SPEEDS)
def test_both_paper_presets_head_on_stop_before_the_pillar_comfortably(
    profile_name, preset_name, speed
):
    # the measurement: exp-1 alone hit the pillar at 0.6 m/s (clearance -0.026 m)
    profile = load_profile(profile_name)
    front = front_distance(profile)
    pillar = [(front + 2.5 + 0.15, 0.0, 0.15)]  # 2.5 m ahead: room for a comfortable stop
    duration = 2.5 / min(speed, profile.limits.max_speed) + 2.0
    run = drive(
        profile, preset(preset_name), pillar, [(0.0, (speed, 0.0))], duration=duration, moving=True
    )
    figures = run.summary()
    assert run.clearance.min() >= profile.safety.stop_margin - 1e-9
    assert figures["emergency_time_s"] == 0.0  # there was room: comfortable braking did it
    assert figures["comfort_max_accel_mps2"] <= profile.limits.comfort_acceleration + 1e-9
    # the executed motion (the drive's response smooths the command's last period, where
    # a stop lands on zero behind a cap that moved until then)
    assert figures["comfort_max_jerk_mps3"] <= 1.05 * profile.limits.comfort_jerk
    assert figures["unintended_motion_m"] == 0.0
    assert np.all(run.output[:, 0] >= 0.0)  # never backwards


def test_the_stop_margin_is_where_the_robot_comes_to_rest_head_on():
    profile = load_profile("wheelchair")
    pillar = [(0.80 + 2.5 + 0.15, 0.0, 0.15)]
    run = drive(profile, preset("paper-exp1"), pillar, [(0.0, (1.5, 0.0))], duration=6.0)
    assert np.hypot(*run.output[-1]) < 1e-3
    assert run.clearance[-1] == pytest.approx(profile.safety.stop_margin, abs=0.02)


def test_an_obstacle_inside_the_comfortable_distance_brakes_as_an_emergency_without_contact():
    # a pillar 1.4 m ahead of the chair at 1.5 m/s: a comfortable stop needs 2.1 m, the
    # drive's hardest 1.1 m (0.15 s latency, 0.2 s response, 2 m/s^2)
    profile = load_profile("wheelchair")
    pillar = [(0.80 + 1.4 + 0.15, 0.0, 0.15)]
    run = drive(profile, preset("paper-exp1"), pillar, [(0.0, (1.5, 0.0))], moving=True)
    figures = run.summary()
    assert run.emergency.any() and figures["emergency_events"] >= 1
    assert run.clearance.min() > 0.0
    # braking harder than comfort, never harder than the profile's emergency deceleration
    # except where the obstacle was already too close for it (a sudden appearance)
    decel = -np.diff(np.hypot(*run.output.T)) / DT
    assert stopping_distance(1.5, 0.35, 2.0) < 1.4
    executed = -np.diff(np.hypot(*run.executed.T)) / DT
    assert executed.max() <= profile.limits.emergency_deceleration + 1e-6
    assert decel.max() > profile.limits.comfort_acceleration


# -- §2: no motion the operator did not ask for -----------------------------------------


@pytest.mark.parametrize("preset_name", ["paper-exp1", "paper-exp2"])
def test_a_parked_robot_stays_put_when_a_person_walks_up_to_it(preset_name):
    # the paper's model pushes it backwards at the person's 0.2 m/s, where the camera is blind
    profile = load_profile("create2")
    person = [(1.5, 0.0, 0.2)]
    run = drive(
        profile,
        preset(preset_name),
        person,
        [(0.0, (0.0, 0.0))],
        duration=5.0,
        obstacle_velocity=(-0.2, 0.0),
    )
    np.testing.assert_array_equal(run.output, 0.0)
    assert run.summary()["unintended_motion_m"] == 0.0


def test_yield_moves_away_only_into_space_the_sensors_see():
    person = [(1.2, 0.0, 0.2)]
    walking = {"duration": 4.0, "obstacle_velocity": (-0.2, 0.0)}
    profile = load_profile("create2")
    yielding = replace(profile, safety=replace(profile.safety, yield_=True))
    # one forward camera: backwards is unseen, so the robot does not yield
    front_only = drive(yielding, preset("paper-exp1"), person, [(0.0, (0.0, 0.0))], **walking)
    np.testing.assert_array_equal(front_only.output, 0.0)
    # a rear scanner too (the union of both views): now it steps back from the person
    all_round = np.array([[-math.pi, math.pi]])
    both = drive(
        yielding,
        preset("paper-exp1"),
        person,
        [(0.0, (0.0, 0.0))],
        seen_sectors=all_round,
        **walking,
    )
    assert both.output[:, 0].min() < -0.05
    assert np.all(both.output[:, 0] <= 1e-12)


@pytest.mark.parametrize("profile_name", ["create2", "wheelchair"])
def test_releasing_the_command_stops_within_the_comfortable_distance_plus_latency(profile_name):
    # issue 10: with the exp-1 wall 0.59 m ahead the paper's inertia carried it 0.37 m on
    profile = load_profile(profile_name)
    speed = min(0.6, profile.limits.max_speed)
    # 0.9 m ahead of the front when the command is released at t = 0.5 s (the model's
    # walls act, the stopping rule does not bind before the release)
    obstacle = [(front_distance(profile) + 0.5 * speed + 0.9 + 0.15, 0.0, 0.15)]
    run = drive(
        profile,
        preset("paper-exp1"),
        obstacle,
        [(0.0, (speed, 0.0)), (0.5, (0.0, 0.0))],
        duration=4.0,
        moving=True,
    )
    released = np.flatnonzero(run.t >= 0.5)[0]
    v = float(np.hypot(*run.executed[released - 1]))
    travelled = float(np.hypot(*(run.position[-1] - run.position[released])))
    lim = profile.limits
    # the reaction: the latency, and the drive's response time (a first-order drive covers
    # v tau more than its command); then the S-curve: v^2 / (2 a) + v a / (2 j)
    reaction = profile.safety.latency_budget + profile.drive.response_time
    bound = float(stopping_distance(v, reaction, lim.comfort_acceleration, lim.comfort_jerk))
    assert v == pytest.approx(speed, abs=1e-3)
    assert np.hypot(*run.output[-1]) == 0.0
    assert np.hypot(*run.executed[-1]) < 1e-3
    assert travelled <= bound
    # and no sooner than a comfortable stop allows: it is a ramp, not a wall
    assert travelled >= v * v / (2 * lim.comfort_acceleration)
    figures = run.summary()
    # the drive's lag carries it a little past where its command stopped: at most the
    # response's share of the stop, and never against the command
    assert figures["unintended_motion_m"] <= v * profile.drive.response_time
    assert figures["comfort_max_accel_mps2"] <= 1.05 * lim.comfort_acceleration


# -- §3: comfort -------------------------------------------------------------------------


def test_the_jump_when_an_obstacle_leaves_the_outer_wall_does_not_reach_the_output():
    # passing a post beside the path with exp-1 (M_e = 0): the model's velocity jumps back
    # to the command when the post leaves the 0.6 m wall (39 m/s^2 in the paper's demo)
    profile = load_profile("create2")
    post = [(1.5, 0.45, 0.05)]
    params = preset("paper-exp1")
    run = drive(profile, params, post, [(0.0, (0.4, 0.0))], duration=7.0, moving=True)
    figures = run.summary()
    assert run.clearance.min() > 0.0
    assert run.position[-1, 0] > 2.2  # it got past the post
    assert figures["emergency_time_s"] == 0.0
    assert figures["comfort_max_accel_mps2"] <= profile.limits.comfort_acceleration + 1e-9
    assert figures["comfort_max_jerk_mps3"] <= 1.25 * profile.limits.comfort_jerk
