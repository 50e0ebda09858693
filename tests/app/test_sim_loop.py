"""The simulator is the one loop: the point mass is a back-end, the oracle a perceiver,
the operator's command is clipped to the speed limit, a velocity guard acts between the
model and the robot, and summaries are strict JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from avoidance import ImpedanceController, preset, resolve_params
from avoidance.safety import SafetyLayer, load_profile
from datasets.geometry import Clearance, nearest_point_xy
from datasets.scene import load_scene
from interfaces.frames import CloudFrame
from interfaces.scene import BoxObstacle, CircleObstacle, PointObstacle, RobotSpec, Scene
from interfaces.sensor import SensorDescription
from wallguard.cli import main
from wallguard.runtime.loop import Loop, LoopParams
from wallguard.runtime.operators import ConstantOperator
from wallguard.runtime.perceivers import OraclePerceiver, SceneGeometry
from wallguard.runtime.robot_backends import PointMassRobot
from wallguard.sim import simulate

PILLAR = Scene(
    robot=RobotSpec(mode="constant", velocity=(0.5, 0.0), max_speed=1.0),
    obstacles=(CircleObstacle(center=(2.5, 0.0), radius=0.15),),
    duration=8.0,
    dt=0.02,
    params="paper-exp1",
    name="pillar",
)


def test_the_point_mass_follows_the_model_sub_steps_exactly():
    robot = PointMassRobot((1.0, 2.0, 0.0), (0.1, 0.0))
    profile = np.array([[0.1, 0.0], [0.2, 0.1], [0.3, -0.2]])
    robot.drive_velocity(profile, 0.01, np.array([1.0, 1.0]))
    robot.advance(0.015)  # part-way through the second sub-step
    x, y, theta = robot.pose()
    assert x == pytest.approx(1.0 + 0.01 * 0.1 + 0.005 * 0.2)
    assert y == pytest.approx(2.0 + 0.005 * 0.1)
    assert theta == pytest.approx(math.pi / 4)  # it faces the operator's intent
    robot.advance(0.05)  # the profile ends at 0.03 s; the last velocity is held
    x, y, _ = robot.pose()
    assert x == pytest.approx(1.0 + 0.01 * (0.1 + 0.2 + 0.3) + 0.02 * 0.3)
    assert y == pytest.approx(2.0 + 0.01 * (0.1 - 0.2) - 0.02 * 0.2)
    assert robot.velocity()[:2] == pytest.approx((0.3, -0.2))


def test_the_scene_geometry_gives_the_exact_nearest_points_and_clearances():
    scene = load_scene("cluttered_room")
    geometry = SceneGeometry(scene)
    clearance = Clearance(scene)
    rng = np.random.default_rng(3)
    for x, y in rng.uniform(-0.5, 5.5, size=(40, 2)):
        nearest = geometry.nearest((x, y), 1.5)
        expected = [nearest_point_xy(o, (x, y), 1.5) for o in scene.obstacles]
        np.testing.assert_allclose(nearest, expected, atol=1e-12)
        mine = geometry.clearances([(x, y)], [1.5])[0]
        fcl = clearance.per_obstacle(x, y, 1.5)
        outside = fcl > 0
        # python-fcl's GJK converges to within half a millimetre of the exact distance
        np.testing.assert_allclose(mine[outside], fcl[outside], atol=5e-4)
        assert np.all(mine[~outside] <= 0.0)


def loop_for(scene: Scene, operator, *, guard=None, speed_limit: float = 0.5) -> Loop:
    robot = PointMassRobot((scene.robot.x, scene.robot.y, 0.0))
    return Loop(
        OraclePerceiver(scene, robot.true_pose),
        preset("paper-exp2"),
        operator,
        robot,
        settings=LoopParams(speed_limit=speed_limit, frame_period=0.02),
        substep=0.001,
        guard=guard,
        virtual_time=True,
    )


def frame(t: float, index: int) -> CloudFrame:
    sensor = SensorDescription(kind="cloud", ground="auto", name="oracle")
    return CloudFrame(timestamp=t, points=np.zeros((0, 3), np.float32), sensor=sensor, index=index)


def test_the_operator_command_is_clipped_to_the_speed_limit_before_the_model():
    """``--nominal forward:1e9`` never reaches the model unclipped."""
    loop = loop_for(PILLAR, ConstantOperator((1e9, 0.0)), speed_limit=0.5)
    tick = loop.tick(frame(0.0, 0), arrival=0.0)
    assert tick.nominal_clipped
    assert tick.nominal == pytest.approx([0.5, 0.0])
    assert np.hypot(*tick.model_velocity) <= 0.5 + 1e-12


def test_a_guard_between_the_model_and_the_robot_gets_both_velocities_and_drives_the_robot():
    profile = load_profile("create2")
    guard = SafetyLayer(profile)
    loop = loop_for(PILLAR, ConstantOperator((0.5, 0.0)), guard=guard)
    ticks = []
    for k in range(400):
        t = 0.02 * k
        before = loop.robot.pose()
        loop.robot.advance(t)
        if ticks and ticks[-1].limited:
            # the robot moved at what the guard decided, not at the model's velocity
            moved = np.subtract(loop.robot.pose()[:2], before[:2])
            np.testing.assert_allclose(moved, 0.02 * ticks[-1].velocity, atol=1e-9)
        tick = loop.tick(frame(t, k), arrival=t)
        np.testing.assert_array_equal(tick.velocity, guard.velocity)
        ticks.append(tick)
    # the guard saw every frame and acted near the pillar
    assert all(t.guard_reason != "off" and t.model_velocity is not None for t in ticks)
    assert any(t.limited for t in ticks), "the pillar ahead never made the guard act"
    x, _, _ = loop.robot.pose()
    assert x < 2.5 - 0.15 - profile.footprint.radius  # it stopped short of the pillar


def test_without_a_guard_the_commanded_velocity_is_the_model_s():
    loop = loop_for(PILLAR, ConstantOperator((0.3, 0.0)))
    ticks = []
    for k in range(50):
        loop.robot.advance(0.02 * k)
        ticks.append(loop.tick(frame(0.02 * k, k), arrival=0.02 * k))
    assert all(np.array_equal(t.velocity, t.model_velocity) for t in ticks)
    assert all(t.guard_reason == "off" and not t.limited for t in ticks)


def test_the_simulator_reports_a_scene_velocity_above_max_speed_as_clipped():
    scene = Scene(
        robot=RobotSpec(mode="constant", velocity=(2.0, 0.0), max_speed=1.0),
        duration=2.0,
        params="paper-exp1",
    )
    result = simulate(scene, resolve_params(scene.params), profile="paper")
    s = result.summary
    assert s["nominal_clipped"] and s["nominal_speed_mps"] == 2.0
    assert s["speed_limit_mps"] == 1.0
    assert s["max_speed_mps"] <= 1.0 + 1e-9


def test_a_scene_without_obstacles_writes_null_clearances_in_strict_json(tmp_path):
    scene = tmp_path / "empty.toml"
    scene.write_text(
        'duration = 1.0\ndt = 0.05\n[robot]\nmode = "constant"\nvelocity = [0.2, 0.0]\n'
    )
    out = tmp_path / "out"
    assert main(["sim", str(scene), "--out", str(out)]) == 0
    text = (out / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    summary = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in JSON"))
    assert summary["min_clearance_m"] is None and summary["final_clearance_m"] is None
    assert summary["collided"] is False


def test_the_compiled_controller_and_the_reference_give_the_same_paper_run():
    scene = load_scene("paper_exp2")
    params = resolve_params(scene.params)
    compiled = simulate(scene, params, duration=6.0, profile="paper")
    original = ImpedanceController.__init__.__kwdefaults__["compiled"]
    try:
        ImpedanceController.__init__.__kwdefaults__["compiled"] = False
        reference = simulate(scene, params, duration=6.0, profile="paper")
    finally:
        ImpedanceController.__init__.__kwdefaults__["compiled"] = original
    np.testing.assert_allclose(compiled.trajectory, reference.trajectory, atol=1e-9)


def test_moving_and_static_box_and_point_obstacles_are_seen_at_the_frame_time():
    scene = Scene(
        robot=RobotSpec(mode="constant", velocity=(0.0, 0.0)),
        obstacles=(
            PointObstacle(position=(1.0, 0.0), velocity=(0.1, 0.0)),
            BoxObstacle(center=(0.0, 2.0), size=(1.0, 0.5), yaw=0.3),
        ),
    )
    oracle = OraclePerceiver(scene)
    perceived = oracle.perceive(frame(2.0, 0), (0.0, 0.0, math.pi / 2))
    # base frame of a robot facing +y: the point (1.2, 0) world is on its right
    np.testing.assert_allclose(perceived.nearest_base[0], [0.0, -1.2], atol=1e-12)
    assert perceived.obstacles[0].nearest == pytest.approx((0.0, -1.2))
    assert len(perceived.obstacles) == 2
