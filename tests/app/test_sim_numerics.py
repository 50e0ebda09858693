"""The simulator integrates the stiff inner wall accurately: head-on approaches match the
linear ODE  M e'' + (B + B_e) e' + K e = B_e v_e  (e: penetration into the layer)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from avoidance import ImpedanceParams, Layer, RobotImpedance
from interfaces.scene import PointObstacle, RobotSpec, Scene
from wallguard.sim import simulate

OBSTACLE_X = 1.5
V_E = 0.2


def head_on(layer: Layer, b_e: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    params = ImpedanceParams(layers=(layer,), robot=RobotImpedance(damping=(b_e, b_e)))
    scene = Scene(
        robot=RobotSpec(radius=0.05, mode="constant", velocity=(V_E, 0.0), max_speed=5.0),
        obstacles=(PointObstacle(position=(OBSTACLE_X, 0.0)),),
        duration=duration,
        dt=0.01,
    )
    trajectory = simulate(scene, params, profile="paper").trajectory
    return trajectory[:, 0], trajectory[:, 1]


def ode_penetration(layer: Layer, b_e: float, t: np.ndarray) -> np.ndarray:
    m, b, k = layer.mass[0], layer.damping[0], layer.stiffness[0]
    t_entry = (OBSTACLE_X - layer.radius) / V_E

    def rhs(_, y):
        e, de = y
        return [de, (b_e * V_E - (b + b_e) * de - k * e) / m]

    inside = t >= t_entry
    solution = solve_ivp(
        rhs, (t_entry, t[-1]), [0.0, V_E], t_eval=t[inside], rtol=1e-10, atol=1e-12, method="DOP853"
    )
    e = np.zeros_like(t)
    e[inside] = solution.y[0]
    return e


@pytest.mark.parametrize(
    ("name", "layer"),
    [
        (
            "paper exp-2 inner wall, K = 1000",
            Layer(radius=0.4, mass=16.8, damping=12.6, stiffness=1000.0),
        ),
        ("paper exp-2 outer wall", Layer(radius=0.6, mass=0.21, damping=0.8, stiffness=1.0)),
        ("paper exp-1 wall", Layer(radius=0.6, mass=10.0, damping=5.0, stiffness=10.0)),
    ],
)
@pytest.mark.parametrize("b_e", [0.5, 2.0, 8.0])
def test_head_on_approach_matches_the_linear_ode_within_2_mm(name, layer, b_e):
    t, x = head_on(layer, b_e, duration=14.0)
    penetration = np.maximum(x - (OBSTACLE_X - layer.radius), 0.0)
    expected = ode_penetration(layer, b_e, t)
    # the ODE holds while the obstacle is inside the layer and ahead of the robot centre:
    # up to a rebound out of the wall, or the robot reaching the obstacle
    entered = np.nonzero(expected > 0)[0][0]
    valid = (expected[entered:] < 0) | (expected[entered:] > layer.radius - 0.05)
    end = entered + int(np.argmax(valid)) if valid.any() else len(t)
    assert end - entered >= 30  # at least 0.3 s inside the wall
    assert np.abs(penetration[:end] - expected[:end]).max() < 0.002, name


def test_the_stiff_wall_rings_as_the_ode_says():
    """The inner wall of exp 2 is lightly damped (zeta ~ 0.06): the simulation must show the
    rebound, not damp it away numerically."""
    layer = Layer(radius=0.4, mass=16.8, damping=12.6, stiffness=1000.0)
    t, x = head_on(layer, 2.0, duration=12.0)
    penetration = x - (OBSTACLE_X - layer.radius)
    expected = ode_penetration(layer, 2.0, t)
    peak_sim = penetration.max()
    peak_ode = expected.max()
    assert peak_ode > 3 * 2.0 * V_E / 1000.0  # a real overshoot above the steady state
    assert abs(peak_sim - peak_ode) < 5e-4
