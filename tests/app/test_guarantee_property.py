"""Issue 14's guarantee as a hypothesis property over extended obstacles (walls at angles,
pillars of 0.1-0.8 m, steps at angles, mesh walls), both robots (the point mass and the
differential drive, each with its profile's drive), both profiles, and zero commands; each
run judged by the independent checks (tests/app/exact_clearance.py) from the executed
trajectory, as the issue's scenes are (tests/app/test_guarantee_scenes.py). The depth camera
is left to the seeded layouts there: a rendered run is too slow for a property."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from interfaces.scene import RobotSpec

from .guarantee_runs import LAYOUTS, Case, judge, run_case
from .test_guarantee_scenes import broken_promises


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(sorted(LAYOUTS)),
    seed=st.integers(0, 2**31 - 1),
    robot=st.sampled_from(["pointmass", "diffdrive"]),
    profile=st.sampled_from(["wheelchair", "create2"]),
    zero=st.booleans(),
)
def test_no_layout_robot_or_command_makes_the_robot_touch_anything(
    kind: str, seed: int, robot: str, profile: str, zero: bool
) -> None:
    scene = LAYOUTS[kind](np.random.default_rng(seed), f"{kind}-{seed}")
    if zero:
        # a zero command: the robot must not move at all, whatever the walls say
        r = scene.robot
        scene = replace(
            scene,
            robot=RobotSpec(x=r.x, y=r.y, theta=r.theta, mode="constant", velocity=(0.0, 0.0)),
            duration=3.0,
        )
    case = Case(f"{kind}-{seed}", kind, scene, profile, robot, "oracle", seed)  # type: ignore[arg-type]
    broken = broken_promises(case, judge(case, run_case(case)))
    assert not broken, f"{case.name} ({case.options()}, zero={zero}): " + "; ".join(broken)
