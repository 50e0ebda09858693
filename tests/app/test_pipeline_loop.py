"""The one loop: frames, safety stops, and the frames of reference it joins."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from avoidance import resolve_params
from interfaces.errors import ValidationError
from interfaces.scene import CircleObstacle, PointObstacle, RobotSpec, Scene
from perception.params import PerceptionParams
from robot.diffdrive import DiffDriveParams
from wallguard.runtime.frame_sources import SceneCamera, SyntheticSource, TickFrames
from wallguard.runtime.loop import (
    Loop,
    LoopParams,
    VirtualClock,
    base_to_world,
    run_live,
    world_to_base,
)
from wallguard.runtime.operators import ConstantOperator
from wallguard.runtime.perceivers import OraclePerceiver, PipelinePerceiver, relative_motion
from wallguard.runtime.robot_backends import SimRobot
from wallguard.runtime.session import RobotBackendSpec as RobotChoice
from wallguard.runtime.session import SensorSpec, SessionError

finite = st.floats(min_value=-50, max_value=50, allow_nan=False)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)


@given(finite, finite, angle, finite, finite)
def test_base_and_world_frames_are_inverse(x, y, theta, px, py):
    pose = (x, y, theta)
    back = world_to_base(pose, base_to_world(pose, [px, py]))
    assert back[0] == pytest.approx([px, py], abs=1e-9)


@given(finite, finite, angle, finite, finite, angle)
def test_relative_motion_composes_back_to_the_new_pose(x0, y0, t0, x1, y1, t1):
    dx, dy, dtheta = relative_motion((x0, y0, t0), (x1, y1, t1))
    # the motion, expressed in the old base frame, lands on the new pose
    assert base_to_world((x0, y0, t0), [dx, dy])[0] == pytest.approx([x1, y1], abs=1e-8)
    assert math.cos(t0 + dtheta) == pytest.approx(math.cos(t1), abs=1e-9)
    assert math.sin(t0 + dtheta) == pytest.approx(math.sin(t1), abs=1e-9)


def _loop(scene: Scene, pose, nominal=(0.2, 0.0), settings: LoopParams | None = None):
    robot = SimRobot(pose, DiffDriveParams())
    loop = Loop(
        OraclePerceiver(scene, robot.true_pose),
        resolve_params("paper-exp2"),
        ConstantOperator(nominal, frame="base"),
        robot,
        settings=settings,
    )
    return loop, robot


def test_an_obstacle_ahead_of_a_robot_facing_north_is_north_and_pushes_it_south():
    # the robot at (1, 2) faces +y; a point 0.5 m ahead of it is at (1, 2.5) in the world
    scene = Scene(robot=RobotSpec(), obstacles=(PointObstacle((1.0, 2.5)),))
    loop, _ = _loop(scene, (1.0, 2.0, math.pi / 2))
    tick = loop.tick(TickFrames().frame((1.0, 2.0, math.pi / 2), 0.0, 0))
    assert tick.obstacles[0].nearest == pytest.approx((0.5, 0.0), abs=1e-9)  # base frame
    assert tick.obstacles_world[0] == pytest.approx([1.0, 2.5])
    assert tick.nominal == pytest.approx([0.0, 0.2], abs=1e-12)  # "forward" is north
    # X_r = X_e - X_o points south: the correction slows the robot down (eq. 10)
    assert tick.velocity[1] < tick.nominal[1]
    assert abs(tick.velocity[0]) < 1e-9


def test_without_obstacles_the_robot_is_driven_at_the_nominal_velocity():
    scene = Scene(robot=RobotSpec(), obstacles=())
    loop, robot = _loop(scene, (0.0, 0.0, 0.0), nominal=(0.3, 0.0))
    clock = VirtualClock()
    source = SyntheticSource(
        TickFrames(), clock, lambda t: (robot.advance(t), robot.true_pose())[1], rate=20
    )
    run_live(loop, source, clock, duration=3.0)
    x, y, theta = robot.pose()
    assert x == pytest.approx(0.3 * 3.0, abs=0.1)  # less the tracker's start-up ramp
    assert abs(y) < 1e-6 and abs(theta) < 1e-6


def test_the_model_steps_by_the_time_between_frames_and_never_across_a_gap():
    scene = Scene(robot=RobotSpec(), obstacles=())
    loop, _ = _loop(scene, (0.0, 0.0, 0.0), settings=LoopParams(frame_period=0.05, max_step=0.2))
    frames = TickFrames()
    steps = [
        loop.tick(frames.frame((0.0, 0.0, 0.0), t, k)).dt
        for k, t in enumerate([0.0, 0.1, 0.15, 2.0])
    ]
    assert steps == pytest.approx([0.05, 0.1, 0.05, 0.2])


def test_after_a_stall_the_robot_waits_for_fresh_frames_before_moving_again():
    scene = Scene(robot=RobotSpec(), obstacles=())
    settings = LoopParams(stall_timeout=0.12, resume_frames=3)
    loop, robot = _loop(scene, (0.0, 0.0, 0.0), settings=settings)
    clock = VirtualClock()
    source = SyntheticSource(
        TickFrames(),
        clock,
        lambda t: (robot.advance(t), robot.true_pose())[1],
        rate=20,
        stall_at=1.0,
        stall_for=0.5,
    )
    ticks = []
    report = run_live(loop, source, clock, duration=2.5, on_tick=ticks.append)
    assert report.stalls == 1
    stop_time = report.stall_times[0]
    assert stop_time - 1.0 <= 0.12 + 1e-9  # stopped within the timeout of the last frame
    # every command from the stop until three fresh frames is zero
    after = [(t, left, right) for t, left, right in robot.commands if t >= stop_time]
    back = [tick for tick in ticks if tick.t >= 1.5]
    assert [tick.state for tick in back[:3]] == ["resume"] * 3
    assert all(tick.wheels == (0.0, 0.0) for tick in back[:3])
    assert back[3].state == "run" and back[3].wheels[0] > 0
    assert all(left == 0.0 and right == 0.0 for t, left, right in after if t < back[2].t)


def test_tracked_velocities_are_over_the_ground_while_the_robot_drives_and_turns():
    # an obstacle crossing from right to left at 0.3 m/s, watched by a robot that drives
    # forward while heading 30 degrees off the x axis
    scene = Scene(
        robot=RobotSpec(),
        obstacles=(CircleObstacle((2.5, -0.6), 0.15, height=0.8, velocity=(0.0, 0.3)),),
        floor=True,
    )
    camera = SceneCamera(scene, "realsense-d435", width=160, height=120, noise=False)
    perceiver = PipelinePerceiver.for_sensor(camera.sensor, PerceptionParams(threads=1))
    heading = math.radians(30)
    velocities = []
    for k in range(30):
        t = k / 15
        pose = (0.2 * t * math.cos(heading), 0.2 * t * math.sin(heading), heading - 0.01 * k)
        perceived = perceiver.perceive(camera.frame(pose, t, k), pose)
        if perceived.obstacles:
            velocities.append(perceived.velocities_world[0])
    assert len(velocities) > 10
    assert np.median(np.array(velocities[-8:]), axis=0) == pytest.approx([0.0, 0.3], abs=0.08)


def test_loop_settings_name_the_bad_field():
    with pytest.raises(ValidationError, match="stall_timeout"):
        LoopParams(stall_timeout=0.0)
    with pytest.raises(ValidationError, match="resume_frames"):
        LoopParams(resume_frames=0)


@pytest.mark.parametrize(
    ("text", "kind", "argument"),
    [
        ("realsense", "realsense", ""),
        ("realsense:123456", "realsense", "123456"),
        ("bag:run.bag", "bag", "run.bag"),
        ("seq:/data/seq", "seq", "/data/seq"),
        ("synthetic:office", "synthetic", "office"),
    ],
)
def test_sensor_specifications(text, kind, argument):
    assert SensorSpec.parse(text) == SensorSpec(kind, argument)


@pytest.mark.parametrize("text", ["kinect", "bag", "seq:", "synthetic"])
def test_bad_sensor_specifications_say_what_is_expected(text):
    with pytest.raises(SessionError, match="--sensor"):
        SensorSpec.parse(text)


def test_robot_specifications():
    assert RobotChoice.parse("create2:/dev/ttyUSB0") == RobotChoice("create2", "/dev/ttyUSB0")
    assert RobotChoice.parse("emulator") == RobotChoice("emulator")
    for bad in ("create2", "roomba", "sim:fast"):
        with pytest.raises(SessionError, match="--robot"):
            RobotChoice.parse(bad)


def test_obstacles_out_of_view_are_flagged_as_remembered_in_what_the_loop_sees():
    """A pillar the robot drives past leaves the forward camera's view; the loop still gets
    it, flagged as remembered, and ``obstacles.jsonl`` says so."""
    from datasets.scene import scene_from_dict
    from wallguard.runtime.perceivers import depth_obstacle_source

    scene = scene_from_dict(
        {
            "robot": {"goal": [4.0, 0.0]},
            "obstacles": [{"kind": "circle", "center": [1.5, 0.45], "radius": 0.1, "height": 0.6}],
        }
    )
    source = depth_obstacle_source(scene, "realsense-d435", width=160, height=120, noise=False)
    seen, remembered_later = set(), set()
    for k in range(31):  # 0.1 m steps from x = 0 to x = 3: the pillar ends up behind
        pose = (0.1 * k, 0.0, 0.0)
        perceived = source.perceiver.perceive(source.renderer.frame(pose, 0.1 * k, index=k), pose)
        if pose[0] < 0.8:
            seen |= {o.id for o in perceived.obstacles if o.id not in perceived.remembered}
        if pose[0] > 1.9:
            remembered_later |= {o.id for o in perceived.obstacles if o.id in perceived.remembered}
    assert seen and remembered_later and remembered_later <= seen

    # the obstacles.jsonl line of such a frame carries the flag
    import numpy as np

    from wallguard.outputs import obstacle_record
    from wallguard.runtime.loop import Tick
    from wallguard.runtime.stamps import FrameTimes

    n = len(perceived.obstacles)
    tick = Tick(
        index=30,
        timestamp=3.0,
        t=3.0,
        dt=0.1,
        pose=pose,
        obstacles=perceived.obstacles,
        obstacles_world=np.zeros((n, 2)),
        velocities_world=np.zeros((n, 2)),
        layers=np.full(n, -1),
        nominal=np.zeros(2),
        velocity=np.zeros(2),
        force=np.zeros(2),
        layer_forces=np.zeros((2, 2)),
        wheels=(0.0, 0.0),
        saturated=False,
        times=FrameTimes(30, 3.0, 0.0, 0.0, (0.0,) * 5, 0.0, 0.0, 0.0),
        frame=None,
        perceived=perceived,
    )
    flags = {o["id"]: o["remembered"] for o in obstacle_record(tick)["obstacles"]}
    assert flags and all(flags[i] for i in remembered_later if i in flags)
    assert any(flags.values())
