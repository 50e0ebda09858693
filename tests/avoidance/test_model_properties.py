"""Property tests of the multi-layered impedance model (eqs. 1-6) and its correction (7-10)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from avoidance import (
    CorrectionState,
    ImpedanceParams,
    Layer,
    RobotImpedance,
    correct_velocity,
    layer_terms,
    preset,
    virtual_forces,
)

coordinate = st.floats(-3.0, 3.0, allow_nan=False)
velocity = st.floats(-1.0, 1.0, allow_nan=False)
positive = st.floats(0.0, 50.0, allow_nan=False)


@st.composite
def layered_params(draw, isotropic: bool = False, layering: str = "exclusive") -> ImpedanceParams:
    n_layers = draw(st.integers(1, 4))
    radii = sorted(
        draw(st.lists(st.floats(0.1, 2.0), min_size=n_layers, max_size=n_layers, unique=True)),
        reverse=True,
    )
    radii = [r for k, r in enumerate(radii) if k == 0 or radii[k - 1] - r > 1e-3]
    layers = []
    for r in radii:

        def axes():
            a = draw(positive)
            return (a, a) if isotropic else (a, draw(positive))

        layers.append(Layer(radius=r, mass=axes(), damping=axes(), stiffness=axes()))
    b_e = draw(st.floats(0.1, 20.0))
    return ImpedanceParams(
        layers=tuple(layers), robot=RobotImpedance(damping=(b_e, b_e)), layering=layering
    )


points = st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=6)


@settings(max_examples=150, deadline=None)
@given(layered_params(), points, st.tuples(velocity, velocity), st.tuples(velocity, velocity))
def test_zero_force_outside_every_wall(params, obstacles, v_robot, a_robot):
    obstacles = np.array(obstacles)
    distance = np.hypot(*obstacles.T)
    outside = obstacles[distance > params.radii[0]]
    forces = virtual_forces(params, (0.0, 0.0), outside.reshape(-1, 2), v_robot, None, a_robot)
    assert np.all(forces.per_obstacle == 0.0)
    assert np.all(forces.layer == -1)


@settings(max_examples=150, deadline=None)
@given(layered_params(), points)
def test_each_obstacle_lies_in_exactly_one_layer(params, obstacles):
    terms = layer_terms(params, -np.array(obstacles))
    radii = np.array([*params.radii, 0.0])
    for r, layer, active in zip(terms.distance, terms.layer, terms.active, strict=True):
        if r > radii[0]:
            assert layer == -1 and not active.any()
        else:
            assert active.sum() == 1 and active[layer]
            assert radii[layer + 1] < r <= radii[layer] or (
                r == 0.0 and layer == len(params.layers) - 1
            )


@settings(max_examples=150, deadline=None)
@given(layered_params(), st.floats(0.0, 2 * math.pi))
def test_each_layers_force_starts_from_zero_at_its_outer_wall(params, angle):
    """Continuity at a wall: layer i's own (spring) force tends to 0 as r -> q_i from inside."""
    direction = np.array([math.cos(angle), math.sin(angle)])
    for i, layer in enumerate(params.layers):
        eps = 1e-7
        inside = virtual_forces(params, (0.0, 0.0), [(layer.radius - eps) * direction])
        assert inside.layer[0] == i
        assert np.hypot(*inside.per_layer[i]) <= max(layer.stiffness) * 2 * eps + 1e-12


@settings(max_examples=100, deadline=None)
@given(layered_params(layering="cumulative"), st.floats(0.0, 2 * math.pi))
def test_cumulative_layering_makes_the_static_force_continuous_at_every_wall(params, angle):
    direction = np.array([math.cos(angle), math.sin(angle)])
    k_sum = sum(max(layer.stiffness) for layer in params.layers)
    for layer in params.layers:
        eps = 1e-7
        inner = virtual_forces(params, (0.0, 0.0), [(layer.radius - eps) * direction]).total
        outer = virtual_forces(params, (0.0, 0.0), [(layer.radius + eps) * direction]).total
        assert np.hypot(*(inner - outer)) <= k_sum * 4 * eps + 1e-12


def test_exclusive_layering_drops_the_outer_spring_at_an_inner_wall():
    """The paper's eq. 4: at q_2 the outer wall's K_1 (q_1 - q_2) = 0.2 N falls out (exp-2 set)."""
    params = preset("paper-exp2")
    eps = 1e-9
    outside_q2 = virtual_forces(params, (0.0, 0.0), [(0.4 + eps, 0.0)]).total
    inside_q2 = virtual_forces(params, (0.0, 0.0), [(0.4 - eps, 0.0)]).total
    assert np.isclose(outside_q2[0], 1.0 * (0.6 - 0.4), atol=1e-6)
    assert np.isclose(inside_q2[0], 0.0, atol=1e-5)


@settings(max_examples=200, deadline=None)
@given(layered_params(), st.tuples(coordinate, coordinate), st.floats(0.001, 0.05))
def test_from_rest_the_correction_never_points_toward_the_obstacle(params, obstacle, dt):
    obstacle = np.array(obstacle)
    result = correct_velocity(params, CorrectionState(), (0.0, 0.0), [obstacle], (0.0, 0.0), dt)
    # eq. 9 at rest: -F/B_e; with the step's inertia included, the commanded velocity
    assert float(np.dot(result.velocity, obstacle)) <= 1e-12
    static = virtual_forces(params, (0.0, 0.0), [obstacle]).total
    assert float(np.dot(-static, obstacle)) <= 1e-12


@settings(max_examples=150, deadline=None)
@given(
    layered_params(),
    points,
    st.tuples(velocity, velocity),
    st.lists(st.tuples(velocity, velocity), min_size=6, max_size=6),
)
def test_forces_add_over_obstacles(params, obstacles, v_robot, v_obstacles):
    obstacles = np.array(obstacles)
    v_obs = np.array(v_obstacles)[: len(obstacles)]
    together = virtual_forces(params, (0.1, -0.2), obstacles, v_robot, v_obs).total
    apart = sum(
        virtual_forces(params, (0.1, -0.2), obstacles[k : k + 1], v_robot, v_obs[k : k + 1]).total
        for k in range(len(obstacles))
    )
    assert np.allclose(together, apart, atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(
    layered_params(isotropic=True),
    points,
    st.tuples(velocity, velocity),
    st.tuples(velocity, velocity),
    st.floats(-math.pi, math.pi),
    st.tuples(coordinate, coordinate),
)
def test_rotating_the_whole_scene_rotates_the_force(
    params, obstacles, v_robot, a_robot, angle, robot
):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    offsets = np.array(obstacles)
    gaps = np.abs(np.hypot(*offsets.T)[:, None] - np.array(params.radii)[None, :])
    # rounding may move a point across a wall, and eq. 3 is singular at r = 0
    offsets = offsets[(gaps.min(axis=1) > 1e-6) & (np.hypot(*offsets.T) > 1e-6)]
    obstacles = offsets.reshape(-1, 2) + np.array(robot)
    base = virtual_forces(params, robot, obstacles, v_robot, None, a_robot).total
    turned = virtual_forces(
        params,
        rot @ np.array(robot),
        obstacles @ rot.T,
        rot @ np.array(v_robot),
        None,
        rot @ np.array(a_robot),
    ).total
    assert np.allclose(turned, rot @ base, atol=1e-7 * (1 + np.abs(base).max()))


def test_the_spring_force_points_toward_the_obstacle_and_the_correction_away():
    """dX = X_r - q n points to the obstacle (eq. 1); eq. 10 subtracts it."""
    params = preset("paper-exp1")
    force = virtual_forces(params, (0.0, 0.0), [(0.5, 0.0)]).total
    assert np.isclose(force[0], 10.0 * (0.6 - 0.5)) and force[1] == 0.0
    result = correct_velocity(
        params, CorrectionState.moving_at((0.3, 0.0)), (0.0, 0.0), [(0.5, 0.0)], (0.3, 0.0), 0.01
    )
    assert result.velocity[0] < 0.3


def test_damping_resists_approach_and_in_the_papers_form_also_recession():
    params = preset("paper-exp1")
    approaching = virtual_forces(params, (0.0, 0.0), [(0.5, 0.0)], robot_velocity=(0.2, 0.0)).total
    receding = virtual_forces(params, (0.0, 0.0), [(0.5, 0.0)], robot_velocity=(-0.2, 0.0)).total
    spring = 10.0 * 0.1
    assert np.isclose(approaching[0], spring + 5.0 * 0.2)
    assert np.isclose(receding[0], spring - 5.0 * 0.2)  # pulls the robot back: "sticky" damping
    from dataclasses import replace

    one_sided = replace(params, damping_mode="approach")
    assert np.isclose(
        virtual_forces(one_sided, (0.0, 0.0), [(0.5, 0.0)], robot_velocity=(-0.2, 0.0)).total[0],
        spring,
    )


def test_the_radial_rate_seen_by_the_damping_saturates():
    from dataclasses import replace

    params = replace(preset("paper-exp1"), max_penetration_rate=0.5)
    fast = virtual_forces(params, (0.0, 0.0), [(0.5, 0.0)], robot_velocity=(3.0, 0.0)).total
    assert np.isclose(fast[0], 10.0 * 0.1 + 5.0 * 0.5)


def test_an_obstacle_at_the_robot_centre_gives_no_force_eq3():
    params = preset("paper-exp2")
    forces = virtual_forces(params, (1.0, 1.0), [(1.0, 1.0)])
    assert np.all(forces.total == 0.0) and forces.layer[0] == 1


def test_the_commanded_speed_is_limited_keeping_its_direction():
    params = preset("paper-exp1")
    result = correct_velocity(
        params, CorrectionState(), (0.0, 0.0), np.zeros((0, 2)), (3.0, 4.0), 0.01, speed_limit=0.5
    )
    assert result.saturated
    assert np.allclose(result.velocity, (0.3, 0.4))


def test_inertia_keeps_the_velocity_continuous_when_a_wall_is_crossed():
    """No finite difference across a layer change: entering the stiff wall does not spike."""
    params = preset("paper-exp2")
    state = CorrectionState.moving_at((0.2, 0.0))
    before = correct_velocity(params, state, (0.0, 0.0), [(0.4 + 1e-4, 0.0)], (0.2, 0.0), 0.001)
    after = correct_velocity(
        params, before.state, (0.0, 0.0), [(0.4 - 1e-4, 0.0)], (0.2, 0.0), 0.001
    )
    assert abs(after.velocity[0] - before.velocity[0]) < 0.01
    assert np.all(np.isfinite(after.force)) and abs(after.force[0]) < 5.0


def test_a_camera_rate_controller_follows_the_finely_integrated_model():
    """ImpedanceController at 15 Hz ticks (sub-stepped by stable_substep) stays within 5 mm
    of the 1 ms integration on the paper's exp-2 head-on approach, stiff wall included."""
    from avoidance import ImpedanceController, stable_substep

    params = preset("paper-exp2")
    assert 1e-3 < stable_substep(params) <= 0.01

    def run(tick: float, substep: float | None) -> np.ndarray:
        controller = ImpedanceController(params, initial_velocity=(0.2, 0.0), substep=substep)
        x = np.zeros(2)
        positions = []
        for _ in range(round(12.0 / tick)):
            result = controller.step(x, [(2.0, 0.0)], (0.2, 0.0), tick)
            x = x + tick * result.velocity  # the point mass follows its last command
            positions.append(x[0])
        return np.array(positions)

    coarse = run(0.066, None)
    fine = run(0.001, 0.001)[65::66][: len(coarse)]
    coarse = coarse[: len(fine)]
    assert np.abs(fine - coarse).max() < 0.005
    assert coarse[-1] < 2.0 - 0.39  # at rest outside the stiff wall's reach of the footprint
