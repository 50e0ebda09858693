"""Issue 14's guarantee as regression tests, judged by checks written independently of the
layer (tests/app/exact_clearance.py, tests/app/trajectory_checks.py) from the executed
trajectory: the issue's eight scenes, and seeded unseen layouts of the same kinds (walls
at 0.05-0.4 rad and 0.5-1.5 m/s, pillars of 0.1-0.8 m, steps at 0-0.8 rad, the mesh wall
turned; the depth camera in the loop for some; the point mass and the differential drive).

Each run must end with
- no contact the robot made (exact clearance > 0 to everything static; a moving obstacle
  may walk into the robot only while it is at rest or moving away: that contact is the
  obstacle's, reported apart);
- a zero command giving zero motion (< 1e-9 m);
- no deceleration above the profile's emergency deceleration (pose differences, allowance
  ``DECELERATION_TOLERANCE`` for the discretisation);
- no commanded output outside the camera's sector, except along the operator's command or
  braking along its own direction.

``python -m tests.app.guarantee_sweep`` runs a larger sweep and prints a table.
"""

from __future__ import annotations

from functools import cache

import pytest

from .guarantee_runs import (
    DECELERATION_TOLERANCE,
    Case,
    Figures,
    issue_scenes,
    judge,
    run_case,
    unseen_cases,
)

#: Motion a zero command may leave, m.
ZERO_MOTION = 1e-9

SCENES = {case.name: case for case in issue_scenes()}
UNSEEN = [
    *unseen_cases("wall", 3, 1401, "pointmass", "oracle"),
    *unseen_cases("pillar", 3, 1402, "pointmass", "oracle"),
    *unseen_cases("step", 3, 1403, "pointmass", "oracle"),
    *unseen_cases("mesh wall", 2, 1404, "pointmass", "oracle"),
    *unseen_cases("wall", 2, 1411, "diffdrive", "oracle"),
    *unseen_cases("pillar", 2, 1412, "diffdrive", "oracle"),
    *unseen_cases("step", 2, 1413, "diffdrive", "oracle"),
    *unseen_cases("wall", 2, 1421, "pointmass", "depth"),
    *unseen_cases("pillar", 2, 1422, "pointmass", "depth"),
    *unseen_cases("step", 2, 1423, "pointmass", "depth"),
    *unseen_cases("wall", 1, 1431, "diffdrive", "depth"),
]


@cache
def figures(name: str) -> Figures:
    case = SCENES.get(name) or next(c for c in UNSEEN if c.name == name)
    return judge(case, run_case(case))


def broken_promises(case: Case, got: Figures) -> list[str]:
    """What the run did that the guarantee rules out (empty: nothing)."""
    out = []
    moving = any(abs(v) > 0 for ob in case.scene.obstacles for v in ob.velocity)
    if not moving and not got.clearance > 0.0:
        out.append(f"contact: exact clearance {got.clearance:+.4f} m against {got.obstacle}")
    out.extend(f"own {c}" for c in got.own_contacts if moving)
    robot = case.scene.robot
    if robot.mode == "constant" and robot.velocity == (0.0, 0.0):
        if not got.displacement < ZERO_MOTION:
            out.append(f"a zero command moved the robot {got.displacement:.3g} m")
    if not got.decel_ok():
        scale, extra = DECELERATION_TOLERANCE
        out.append(
            f"braked at {got.deceleration:.3f} m/s^2 at t = {got.deceleration_time:.2f} s, "
            f"above the emergency deceleration {got.decel_limit} (allowed "
            f"{scale} x + {extra} = {scale * got.decel_limit + extra:.3f})"
        )
    if got.seen_violations:
        t, angle, speed = max(got.seen_violations, key=lambda v: abs(v[1]))
        out.append(
            f"{len(got.seen_violations)} outputs outside seen space, the worst {angle:+.3f} rad "
            f"off the heading at {speed:.3f} m/s (t = {t:.2f} s)"
        )
    return out


def check(case: Case) -> None:
    got = figures(case.name)
    print(f"{case.name} ({case.options()}): {got.line()}")
    broken = broken_promises(case, got)
    assert not broken, f"{case.name} ({case.options()}): " + "; ".join(broken)


# issue 14 items 1-6: each scene broke the guarantee on the landed code
@pytest.mark.parametrize("name", list(SCENES))
def test_issue_scene_keeps_the_guarantee(name: str) -> None:
    check(SCENES[name])


@pytest.mark.parametrize("case", UNSEEN, ids=[c.name for c in UNSEEN])
def test_unseen_layout_keeps_the_guarantee(case: Case) -> None:
    check(case)


def test_the_zero_command_scene_is_checked_for_motion() -> None:
    # the zero-motion promise applies to this scene (the check cannot pass vacuously)
    robot = SCENES["zero_command"].scene.robot
    assert robot.mode == "constant" and robot.velocity == (0.0, 0.0)
    assert figures("zero_command").displacement < ZERO_MOTION


def test_the_walker_overtaking_reaches_the_robot_only_at_rest() -> None:
    # the walker at 2 m/s overtakes a robot of at most 1.5 m/s: a contact is unavoidable
    # and must be the walker's (the robot at rest or moving away), never the robot's
    got = figures("overtaking")
    print("overtaking:", *got.contacts, sep="\n  ")
    assert not got.own_contacts
