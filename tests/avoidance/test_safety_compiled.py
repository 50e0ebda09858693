"""The compiled safety layer (avoidance.safety.kernels, the default) takes the decisions
of the numpy reference (``SafetyLayer(profile, compiled=False)``): same velocity to
rounding, same emergency, limited and reason, same turning bound and clearance, for every
shipped profile (circle and rectangle footprints, with and without yielding), random
requests and a whole guarded run of the cluttered room."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from avoidance import SafetyLayer, SafetyRequest, load_profile
from avoidance.safety.contract import MotionDecision, MotionRequest, SafetyDecision

PROFILES = ("create2", "wheelchair", "paper")


def _same(a: SafetyDecision, b: SafetyDecision) -> None:
    np.testing.assert_allclose(a.velocity, b.velocity, rtol=0, atol=1e-9)
    assert (a.emergency, a.limited, a.reason) == (b.emergency, b.limited, b.reason)
    for x, y in ((a.max_angular_speed, b.max_angular_speed), (a.clearance, b.clearance)):
        assert x == y or math.isclose(x, y, rel_tol=0, abs_tol=1e-9)


def _random_request(rng: np.random.Generator) -> SafetyRequest:
    pose = (float(rng.normal()), float(rng.normal()), float(rng.uniform(-4, 4)))
    centre = np.array(pose[:2])
    sectors = None
    if rng.random() < 0.3:
        sectors = np.sort(rng.uniform(-4, 4, (int(rng.integers(0, 3)), 2)), axis=1)
    return SafetyRequest(
        dt=float(rng.choice([0.02, 0.033, 0.1])),
        pose=pose,
        operator_velocity=rng.normal(0, 0.5, 2) * (rng.random() > 0.1),
        model_velocity=rng.normal(0, 0.5, 2) * (rng.random() > 0.1),
        obstacles_world=centre + rng.normal(0, 0.6, (int(rng.integers(0, 6)), 2)),
        hazards_world=centre + rng.normal(0, 0.6, (int(rng.integers(0, 3)), 2)),
        latency=float(rng.uniform(0, 0.2)),
        seen_sectors=sectors,
    )


@pytest.mark.parametrize("name", PROFILES)
def test_compiled_and_reference_layers_decide_alike_on_random_requests(name: str) -> None:
    profile = load_profile(name)
    rng = np.random.default_rng(7)
    for _ in range(300):
        before = rng.normal(0, 0.3, 2) * (rng.random() > 0.2)
        compiled, reference = SafetyLayer(profile), SafetyLayer(profile, compiled=False)
        compiled.reset(before)
        reference.reset(before)
        q = _random_request(rng)
        # two periods: the second starts from each layer's own output and acceleration
        _same(compiled.step(q), reference.step(q))
        _same(compiled.step(q), reference.step(q))
        np.testing.assert_allclose(compiled.acceleration, reference.acceleration, atol=1e-6)


def test_compiled_layer_stops_on_a_non_finite_input_as_the_reference_does() -> None:
    profile = load_profile("create2")
    for bad in (
        {"pose": (math.nan, 0.0, 0.0)},
        {"model_velocity": np.array([math.inf, 0.0])},
        {"obstacles_world": np.array([[1.0, math.nan]])},
        {"latency": math.inf},
    ):
        fields: dict[str, Any] = {
            "dt": 0.05,
            "pose": (0.0, 0.0, 0.0),
            "operator_velocity": np.array([0.3, 0.0]),
            "model_velocity": np.array([0.3, 0.0]),
            "obstacles_world": np.array([[1.0, 0.0]]),
            **bad,
        }
        q = SafetyRequest(**fields)
        compiled, reference = SafetyLayer(profile), SafetyLayer(profile, compiled=False)
        compiled.reset((0.3, 0.0))
        reference.reset((0.3, 0.0))
        decision = compiled.step(q)
        _same(decision, reference.step(q))
        assert decision.reason == "fault"
        np.testing.assert_array_equal(decision.velocity, [0.0, 0.0])


class _Recording:
    """A velocity guard that hands every request to a layer and keeps it (and the motion
    checks between them, which tell the layer how fast the drive moves)."""

    def __init__(self, layer: SafetyLayer) -> None:
        self.layer = layer
        self.requests: list[SafetyRequest] = []
        self.decisions: list[SafetyDecision] = []
        self.admits: list[list[MotionRequest]] = []
        self.start: Any = (0.0, 0.0)

    def step(self, request: SafetyRequest) -> SafetyDecision:
        self.requests.append(request)
        self.admits.append([])
        self.decisions.append(self.layer.step(request))
        return self.decisions[-1]

    def admit(self, request: MotionRequest) -> MotionDecision:
        self.admits[-1].append(request)
        return self.layer.admit(request)

    def reset(self, velocity: Any = (0.0, 0.0)) -> None:
        self.start = velocity
        self.layer.reset(velocity)


def test_a_guarded_run_of_the_cluttered_room_gets_the_same_decisions_from_either_layer() -> None:
    from avoidance import resolve_params
    from datasets.scene import load_scene
    from wallguard.sim import simulate

    scene = load_scene("cluttered_room")
    params = resolve_params(scene.params)
    profile = load_profile("create2")
    recording = _Recording(SafetyLayer(profile, compiled=False))
    reference = simulate(scene, params, guard=recording, duration=6.0)
    # the reference run's requests, period by period, through the compiled layer
    replay = SafetyLayer(profile)
    replay.reset(recording.start)
    assert len(recording.requests) == len(reference.ticks) > 100
    for request, admits, expected in zip(
        recording.requests, recording.admits, recording.decisions, strict=True
    ):
        decision = replay.step(request)
        np.testing.assert_allclose(decision.velocity, expected.velocity, rtol=0, atol=1e-9)
        assert decision.reason == expected.reason
        assert decision.emergency == expected.emergency
        for motion in admits:
            replay.admit(motion)
    # closed loop: rounding-level differences may take another branch of the comfort
    # tracker now and then (a landing one period later), never a different path
    fast = simulate(scene, params, guard=SafetyLayer(profile), duration=6.0)
    assert len(fast.trajectory) == len(reference.trajectory)
    np.testing.assert_allclose(fast.trajectory, reference.trajectory, rtol=0, atol=1e-3)
