"""Rendered sequences: ground truth agrees with what the camera sees; trajectories."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datasets.errors import RenderError
from datasets.render import LABEL_OBSTACLE0
from datasets.sensor_models import load_preset
from datasets.synthetic import RenderedSource, render_frames
from datasets.trajectory import (
    frame_times,
    read_trajectory_csv,
    resample,
    stationary_trajectory,
    straight_trajectory,
)
from datasets.truth import FrameTruth, GroundTruth
from interfaces.scene import BoxObstacle, PointObstacle, RobotSpec, Scene
from interfaces.sensor import Intrinsics
from interfaces.state import RobotState


def points_world(frame, exact):
    intr = frame.sensor.intrinsics
    v, u = np.nonzero(exact.depth > 0)
    z = exact.depth[v, u].astype(np.float64)
    cam = np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=1)
    m = exact.optical2world
    return cam @ m[:3, :3].T + m[:3, 3], exact.labels[v, u]


def test_no_seen_point_of_an_obstacle_is_closer_than_its_ground_truth_distance(small_scene):
    # the truth's nearest point is the exact minimum over the whole obstacle, so every
    # rendered point of it (within the robot's height) is at least that far from the footprint
    preset = load_preset("ideal")
    states = [
        RobotState(t=0.0, x=0.0, y=0.0, theta=0.0),
        RobotState(t=0.0, x=0.8, y=0.1, theta=0.2),
    ]
    radius, height = small_scene.robot.radius, small_scene.robot.height
    for rendered in render_frames(small_scene, preset, states):
        pts, labels = points_world(rendered.frame, rendered.exact)
        state = rendered.state
        for truth in rendered.truth.obstacles:
            mine = labels == LABEL_OBSTACLE0 + truth.obstacle.id
            if not mine.any():
                continue
            p = pts[mine]
            gap = np.hypot(p[:, 0] - state.x, p[:, 1] - state.y) - radius
            below = p[:, 2] <= height  # beside the footprint, the horizontal gap is the distance
            # a point obstacle is a point to the model but a thin pole to the camera
            obstacle = small_scene.obstacles[truth.obstacle.id]
            slack = obstacle.render_radius if isinstance(obstacle, PointObstacle) else 0.0
            assert truth.obstacle.n_points == int(mine.sum())
            if below.any():
                assert gap[below].min() >= truth.distance - slack - 1e-3
            centre_gap = np.hypot(p[:, 0] - state.x, p[:, 1] - state.y).min()
            assert centre_gap >= math.hypot(*truth.obstacle.nearest) - slack - 1e-3


def test_ground_truth_is_in_the_robot_base_frame():
    box = BoxObstacle(center=(2.0, 1.0), size=(0.4, 0.4), height=0.5, velocity=(0.1, 0.0))
    scene = Scene(robot=RobotSpec(goal=(5.0, 0.0)), obstacles=(box,))
    truth = GroundTruth(scene).frame(RobotState(t=1.0, x=0.0, y=1.0, theta=math.pi / 2))
    (o,) = truth.obstacles
    # the robot faces +y; the box (moved to x = 2.1) lies to its right (-y in the base frame)
    # (fcl's GJK leaves ~1e-5 m of play along a flat face)
    assert o.obstacle.nearest == pytest.approx((0.0, -1.9), abs=1e-4)
    assert o.distance == pytest.approx(1.9 - 0.17, abs=1e-6)
    assert o.obstacle.centroid == pytest.approx((0.0, -2.1, 0.25), abs=1e-9)
    assert o.obstacle.velocity == pytest.approx((0.0, -0.1), abs=1e-12)
    assert o.nearest_world == pytest.approx((1.9, 1.0, o.nearest_world[2]), abs=1e-4)
    back = FrameTruth.from_json(truth.to_json(), "test")
    assert back == truth


def test_rendering_with_noise_is_reproducible_from_its_seed(small_scene):
    preset = load_preset("realsense-d435")
    states = stationary_trajectory(small_scene, fps=10.0, duration=0.1)
    a = [r.frame.depth for r in render_frames(small_scene, preset, states, seed=4)]
    b = [r.frame.depth for r in render_frames(small_scene, preset, states, seed=4)]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_a_rendered_source_yields_scans_with_their_sensor(small_scene):
    preset = load_preset("hokuyo-urg04lx")
    with RenderedSource(
        small_scene, preset, stationary_trajectory(small_scene, 10.0, 0.2)
    ) as frames:
        got = list(frames)
    assert len(got) == 3 and all(f.sensor == preset.sensor for f in got)
    assert np.isfinite(got[0].ranges).sum() > 100
    assert got[0].meta["truth"].obstacles[0].obstacle.n_points > 0


def test_the_straight_trajectory_reaches_the_goal_at_the_nominal_speed():
    scene = Scene(robot=RobotSpec(x=1.0, y=1.0, goal=(2.0, 1.0), speed=0.5), duration=3.0)
    states = straight_trajectory(scene, fps=10.0)
    assert len(states) == 31 and states[0].vx == pytest.approx(0.5)
    assert states[20].x == pytest.approx(2.0) and states[-1].x == pytest.approx(2.0)
    assert states[10].x == pytest.approx(1.5) and states[10].theta == 0.0


def test_the_straight_trajectory_stops_before_touching_an_obstacle(small_scene):
    blocked = Scene(
        robot=RobotSpec(goal=(4.0, 0.0), speed=0.5),
        obstacles=(BoxObstacle(center=(2.0, 0.0), size=(0.2, 2.0), height=0.5),),
        duration=8.0,
    )
    states = straight_trajectory(blocked, fps=10.0, stop_margin=0.05)
    final = states[-1]
    assert final.x == pytest.approx(max(s.x for s in states))
    assert 1.9 - 0.17 - 0.05 - 0.06 < final.x < 1.9 - 0.17 - 0.05


def test_a_trajectory_csv_is_read_and_resampled(tmp_path):
    csv = tmp_path / "trajectory.csv"
    csv.write_text(
        "# from wallguard sim\nt,x,y,theta,vx,vy,force\n0.0,0,0,3.0,0.1,0,0\n1.0,1,0,-3.0,0.1,0,0.5\n"
    )
    states = read_trajectory_csv(csv)
    assert [s.t for s in states] == [0.0, 1.0] and states[0].vx == 0.1
    mid = resample(states, [0.5])[0]
    assert mid.x == pytest.approx(0.5)
    assert abs(mid.theta) == pytest.approx(math.pi, abs=1e-9)  # the short way round, not through 0
    np.testing.assert_allclose(frame_times(0.0, 1.0, 4.0), [0, 0.25, 0.5, 0.75, 1.0])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("x,y,theta\n1,2,3\n", "lacks column\\(s\\) \\['t'\\]"),
        ("t,x,y,theta\n0,0,0,0\n0,1,0,0\n", "line 3: time 0.0 does not increase"),
        ("t,x,y,theta\n0,0,zero,0\n", "line 2: column 'y' is 'zero'"),
        ("t,x,y,theta\n0,0,0\n", "line 2: 3 fields, expected 4"),
        ("t,x,y,theta\n", "no rows after the header"),
    ],
)
def test_bad_trajectory_files_name_the_line(tmp_path, text, match):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    with pytest.raises(RenderError, match=match):
        read_trajectory_csv(csv)


def test_an_empty_trajectory_cannot_be_rendered(small_scene):
    with pytest.raises(RenderError, match="no states"):
        list(render_frames(small_scene, load_preset("ideal"), []))


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(content=st.text(alphabet="t,xytheao0123456789.-e\n# ", max_size=200))
def test_arbitrary_trajectory_text_raises_only_render_errors(tmp_path, content):
    csv = tmp_path / "fuzz.csv"
    csv.write_text(content)
    try:
        states = read_trajectory_csv(csv)
    except RenderError:
        return
    assert all(b.t > a.t for a, b in itertools.pairwise(states))


def test_render_frames_deliver_exactly_what_one_sense_depth_step_gives(small_scene):
    from datasets.render import SceneRenderer
    from datasets.synthetic import raw_depth, sense_depth

    preset = load_preset("realsense-d435")
    small = dataclasses.replace(
        preset.sensor,
        intrinsics=Intrinsics(80, 60, 60.0, 60.0, 39.5, 29.5),
    )
    preset = dataclasses.replace(preset, sensor=small)
    states = [RobotState(t=0.1 * k, x=0.2 * k, y=0.0, theta=0.0) for k in range(3)]
    rendered = [r.frame.depth for r in render_frames(small_scene, preset, states, seed=11)]
    rng = np.random.default_rng(11)
    renderer = SceneRenderer(small_scene)
    for depth, state in zip(rendered, states, strict=True):
        exact, sensed = sense_depth(renderer, small, preset.noise, state, rng)
        np.testing.assert_array_equal(depth, sensed)
        assert sensed.dtype == np.float32 and (sensed == 0).any() and (sensed > 0).any()
        assert exact.depth.shape == sensed.shape
        raw = raw_depth(sensed, small)
        assert raw.dtype == np.uint16
        np.testing.assert_array_equal(raw, np.rint(sensed * 1000.0).astype(np.uint16))


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_a_noise_seed_must_be_a_non_negative_integer(small_scene, seed):
    preset = load_preset("ideal")
    state = RobotState(t=0.0, x=0.0, y=0.0, theta=0.0)
    with pytest.raises(RenderError, match=r"the noise seed must be an integer >= 0"):
        next(render_frames(small_scene, preset, [state], seed=seed))
