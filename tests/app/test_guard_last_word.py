"""The guard has the last word (issue 14, item 3): no velocity of the model reaches any
back-end unguarded. A guard that always answers zero keeps every back-end still, while
the model, left alone, would move it (a walker passes through the walls)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from avoidance import preset
from avoidance.safety import load_profile
from avoidance.safety.contract import (
    MotionDecision,
    MotionRequest,
    SafetyDecision,
    SafetyRequest,
)
from interfaces.frames import CloudFrame
from interfaces.scene import CircleObstacle, RobotSpec, Scene
from interfaces.sensor import SensorDescription
from robot.diffdrive import DiffDriveParams
from robot.tracker import TrackerParams
from wallguard.runtime.loop import Loop, LoopParams
from wallguard.runtime.operators import ConstantOperator
from wallguard.runtime.perceivers import OraclePerceiver
from wallguard.runtime.robot_backends import PointMassRobot, SimRobot, emulated_create2

#: A walker crossing the robot's walls: the paper's model pushes the robot away from it.
WALKER = Scene(
    robot=RobotSpec(mode="constant", velocity=(0.3, 0.0), max_speed=0.5),
    obstacles=(CircleObstacle(center=(0.6, -1.0), radius=0.2, velocity=(0.0, 0.8)),),
    duration=3.0,
    dt=0.05,
    params="paper-exp2",
    name="walker",
)
SENSOR = SensorDescription(name="oracle", kind="cloud", ground="auto")


class ZeroGuard:
    """Answers every period with zero and every drive command with a stop."""

    def step(self, request: SafetyRequest) -> SafetyDecision:
        return SafetyDecision(velocity=np.zeros(2), limited=True, reason="zero")

    def admit(self, request: MotionRequest) -> MotionDecision:
        return MotionDecision(command=np.zeros(3), scale=0.0)

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        return None


@contextmanager
def backend(kind: str) -> Iterator[tuple[Any, TrackerParams | None]]:
    drive = load_profile("create2").drive
    if kind == "pointmass":
        yield PointMassRobot((0.0, 0.0, 0.0), (0.0, 0.0), drive=drive), None
    elif kind == "pointmass-ideal":
        yield PointMassRobot((0.0, 0.0, 0.0), (0.0, 0.0)), None
    elif kind == "diffdrive":
        yield SimRobot((0.0, 0.0, 0.0), DiffDriveParams(), drive=drive), TrackerParams()
    else:
        robot, _ = emulated_create2(WALKER, pose=(0.0, 0.0, 0.0))
        try:
            yield robot, TrackerParams()
        finally:
            robot.close()


def run(kind: str, guard: Any) -> list[tuple[float, float, float]]:
    """The walker scene on ``kind`` for 3 s; the robot's poses, frame by frame."""
    with backend(kind) as (robot, tracker):
        loop = Loop(
            OraclePerceiver(WALKER),
            preset("paper-exp2"),
            ConstantOperator((0.0, 0.0)),
            robot,
            tracker=tracker,
            settings=LoopParams(speed_limit=0.5, frame_period=WALKER.dt),
            guard=guard,
            virtual_time=kind != "create2-emulator",
        )
        poses = []
        for k in range(round(WALKER.duration / WALKER.dt)):
            t = k * WALKER.dt
            if kind == "create2-emulator":
                import time

                time.sleep(WALKER.dt)
            robot.advance(t)
            loop.tick(CloudFrame(index=k, timestamp=t, sensor=SENSOR, points=np.zeros((0, 3))), t)
            poses.append(tuple(robot.pose()))
        robot.stop()
    return poses


@pytest.mark.parametrize("kind", ["pointmass", "pointmass-ideal", "diffdrive"])
def test_without_a_guard_the_model_pushes_the_robot_away_from_the_walker(kind):
    poses = np.array(run(kind, None))
    assert np.hypot(*(poses[-1, :2] - poses[0, :2])) > 0.01  # the walls move it


@pytest.mark.parametrize("kind", ["pointmass", "pointmass-ideal", "diffdrive", "create2-emulator"])
def test_a_guard_that_answers_zero_keeps_every_back_end_still(kind):
    poses = np.array(run(kind, ZeroGuard()))
    moved = np.hypot(*(poses[:, :2] - poses[0, :2]).T)
    assert moved.max() == 0.0
    turned = np.abs(np.remainder(poses[:, 2] - poses[0, 2] + math.pi, 2 * math.pi) - math.pi)
    assert turned.max() == 0.0
