"""The compiled sub-step loop (avoidance.kernels) computes what the numpy reference
(correct_velocity, one call per sub-step) computes, to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from avoidance import ImpedanceController, ImpedanceParams, Layer, RobotImpedance, preset

PAPER_EXP2 = preset("paper-exp2")
CUMULATIVE_APPROACH = ImpedanceParams(
    layers=(
        Layer(radius=0.8, mass=(0.5, 0.7), damping=(1.0, 2.0), stiffness=(2.0, 3.0)),
        Layer(radius=0.5, mass=4.0, damping=6.0, stiffness=200.0),
        Layer(radius=0.3, mass=9.0, damping=20.0, stiffness=900.0),
    ),
    robot=RobotImpedance(mass=(0.3, 0.3), damping=(2.0, 2.5), stiffness=(0.5, 0.5)),
    layering="cumulative",
    damping_mode="approach",
    max_penetration_rate=0.15,
)


def run(params: ImpedanceParams, compiled: bool, seed: int):
    rng = np.random.default_rng(seed)
    controller = ImpedanceController(
        params, initial_velocity=(0.4, 0.05), speed_limit=0.5, substep=0.004, compiled=compiled
    )
    position = np.zeros(2)
    obstacles = rng.uniform(-0.2, 1.5, size=(9, 2))
    velocities = rng.normal(0.0, 0.1, size=(9, 2))
    velocities[:4] = 0.0
    out = []
    for k in range(60):
        nominal = np.array([0.45 * np.cos(0.05 * k), 0.2 * np.sin(0.03 * k)])
        result = controller.step(
            position, obstacles, nominal, 1 / 30, obstacle_velocities=velocities
        )
        assert result.profile is not None
        position = position + (1 / 30) / len(result.profile) * result.profile.sum(axis=0)
        obstacles = obstacles + velocities / 30
        out.append(result)
    return out, controller.state


@pytest.mark.parametrize(
    "params", [PAPER_EXP2, CUMULATIVE_APPROACH], ids=["paper-exp2", "cumulative"]
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_sub_steps_match_the_numpy_reference(params, seed):
    compiled, state_c = run(params, True, seed)
    reference, state_r = run(params, False, seed)
    assert any(np.any(r.forces.layer >= 0) for r in reference)  # walls were entered
    for c, r in zip(compiled, reference):
        assert c.profile.shape == r.profile.shape
        np.testing.assert_allclose(c.profile, r.profile, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c.force, r.force, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c.forces.per_obstacle, r.forces.per_obstacle, atol=1e-9)
        np.testing.assert_allclose(c.forces.per_layer, r.forces.per_layer, atol=1e-9)
        np.testing.assert_allclose(c.forces.penetration, r.forces.penetration, atol=1e-12)
        np.testing.assert_array_equal(c.forces.layer, r.forces.layer)
        np.testing.assert_allclose(c.acceleration, r.acceleration, atol=1e-7)
        assert c.saturated == r.saturated
    np.testing.assert_allclose(state_c.displacement, state_r.displacement, atol=1e-9)
