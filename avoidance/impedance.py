"""The virtual force of P obstacles over I layers (the paper's eqs. 1-6), vectorised.

For obstacle p at X_o and the robot at X_e (eq. 2: X_r = X_e - X_o, from the obstacle to
the robot; r = |X_r|; eq. 3: n = X_r / r, or 0 when r = 0), inside layer i:

    dX   = X_r - q_i n = (r - q_i) n          (eq. 1; points towards the obstacle)
    dX'  = r'  n                               (radial rate; r' < 0 while approaching)
    dX'' = r'' n
    F_i  = M_i dX'' + B_i dX' + K_i dX         (eq. 4; M, B, K diagonal per axis)
    F_o  = sum_p sum_i F_i                     (eqs. 5, 6)

r' and r'' are the radial components of the relative velocity and acceleration
(r' = n . V_r, r'' = n . A_r), never finite differences, so nothing spikes when an
obstacle crosses a wall. With ``layering = "exclusive"`` (the
paper) only the layer with q_{i+1} < r <= q_i acts; with "cumulative" every layer with
r <= q_i acts, each with its own dX.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from avoidance.params import ImpedanceParams

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LayerTerms:
    """Per-obstacle geometry and the summed coefficients of the layers acting on it.

    Attributes:
        distance: (P,) r = |X_r|, metres.
        normal: (P, 2) n, unit vector from the obstacle to the robot (0 when r = 0).
        layer: (P,) index (0-based) of the innermost layer containing the obstacle, -1 outside.
        active: (P, I) bool, layers acting on each obstacle.
        mass, damping, stiffness: (P, 2) per-axis sums of M_i, B_i, K_i over active layers.
        spring_offset: (P, 2) per-axis sum of K_i q_i over active layers (N), so that
            sum_i K_i dX_i = (stiffness * r - spring_offset) * n.
    """

    distance: FloatArray
    normal: FloatArray
    layer: npt.NDArray[np.int64]
    active: npt.NDArray[np.bool_]
    mass: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    spring_offset: FloatArray


@dataclass(frozen=True, slots=True)
class Forces:
    """The result of :func:`virtual_forces`.

    Attributes:
        per_obstacle: (P, 2) newtons, world (or whatever frame the inputs are in).
        per_layer: (I, 2) newtons, summed over obstacles.
        total: (2,) newtons, F_o of eq. 6.
        layer: (P,) innermost layer index per obstacle, -1 outside every wall.
        penetration: (P,) q_layer - r, metres (0 outside).
    """

    per_obstacle: FloatArray
    per_layer: FloatArray
    total: FloatArray
    layer: npt.NDArray[np.int64]
    penetration: FloatArray


def _as_points(name: str, value: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        message = f"{name} must have shape (P, 2), got {arr.shape}"
        raise ValueError(message)
    return arr


def layer_index(params: ImpedanceParams, distance: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """(P,) index i (0-based) with q_{i+1} < r <= q_i (q_{I+1} = 0), -1 when r > q_1."""
    r = np.asarray(distance, dtype=np.float64)
    radii = np.asarray(params.radii)
    # number of walls with q_i >= r, minus one: the innermost wall containing r
    inside = (r[..., None] <= radii).sum(axis=-1)
    return (inside - 1).astype(np.int64)


def layer_terms(params: ImpedanceParams, relative_position: npt.ArrayLike) -> LayerTerms:
    """Geometry and active-layer coefficients for X_r (P, 2) = X_e - X_o, metres."""
    x_r = _as_points("relative_position", relative_position)
    r = np.hypot(x_r[:, 0], x_r[:, 1])
    safe = np.where(r > 0, r, 1.0)
    n = np.where((r > 0)[:, None], x_r / safe[:, None], 0.0)  # eq. 3
    layer = layer_index(params, r)
    n_layers = len(params.layers)
    if params.layering == "exclusive":
        active = layer[:, None] == np.arange(n_layers)[None, :]
    else:
        active = r[:, None] <= np.asarray(params.radii)[None, :]
    m = np.array([layer.mass for layer in params.layers]).reshape(n_layers, 2)
    b = np.array([layer.damping for layer in params.layers]).reshape(n_layers, 2)
    k = np.array([layer.stiffness for layer in params.layers]).reshape(n_layers, 2)
    q = np.asarray(params.radii)[:, None]
    a = active.astype(np.float64)
    return LayerTerms(
        distance=r,
        normal=n,
        layer=layer,
        active=active,
        mass=a @ m,
        damping=a @ b,
        stiffness=a @ k,
        spring_offset=a @ (k * q),
    )


def radial_rates(
    terms: LayerTerms, relative_velocity: FloatArray, relative_acceleration: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The radial components of the relative motion: n . V_r (P,) m/s and n . A_r (P,) m/s^2.

    dX' = (n . V_r) n and dX'' = (n . A_r) n. The second derivative of |X_r| itself would
    add a centripetal term (|V_r|^2 - (n . V_r)^2) / r; times M_i it pulls a robot that
    passes an obstacle towards it (see the README's Model section), so it is left out.
    """
    n = terms.normal
    rate = np.einsum("pj,pj->p", n, relative_velocity)
    accel = np.einsum("pj,pj->p", n, relative_acceleration)
    return rate, accel


def damped_rate(params: ImpedanceParams, rate: FloatArray) -> FloatArray:
    """The radial rate the damping term sees: saturated at ``max_penetration_rate`` and,
    with ``damping_mode = "approach"``, zero while the obstacle recedes (r' > 0)."""
    limit = params.max_penetration_rate
    out = np.clip(rate, -limit, limit)
    if params.damping_mode == "approach":
        out = np.minimum(out, 0.0)
    return out


def virtual_forces(
    params: ImpedanceParams,
    robot_position: npt.ArrayLike,
    obstacle_positions: npt.ArrayLike,
    robot_velocity: npt.ArrayLike = (0.0, 0.0),
    obstacle_velocities: npt.ArrayLike | None = None,
    robot_acceleration: npt.ArrayLike = (0.0, 0.0),
    obstacle_accelerations: npt.ArrayLike | None = None,
) -> Forces:
    """Eqs. 1-6 for P obstacles over I layers in one call.

    Args:
        robot_position: (2,) X_e, metres.
        obstacle_positions: (P, 2) X_o, each obstacle's point nearest the robot centre, metres.
        robot_velocity, robot_acceleration: (2,) of the robot, m/s and m/s^2.
        obstacle_velocities, obstacle_accelerations: (P, 2), zero for static obstacles.

    Returns:
        :class:`Forces`, newtons, in the frame of the inputs.
    """
    x_e = np.asarray(robot_position, dtype=np.float64).reshape(2)
    x_o = _as_points("obstacle_positions", obstacle_positions)
    p = len(x_o)
    v_o = (
        np.zeros((p, 2))
        if obstacle_velocities is None
        else _as_points("obstacle_velocities", obstacle_velocities)
    )
    a_o = (
        np.zeros((p, 2))
        if obstacle_accelerations is None
        else _as_points("obstacle_accelerations", obstacle_accelerations)
    )
    terms = layer_terms(params, x_e[None, :] - x_o)  # eq. 2
    v_r = np.asarray(robot_velocity, dtype=np.float64).reshape(2)[None, :] - v_o
    a_r = np.asarray(robot_acceleration, dtype=np.float64).reshape(2)[None, :] - a_o
    rate, accel = radial_rates(terms, v_r, a_r)
    return forces_from_rates(params, terms, damped_rate(params, rate), accel)


def forces_from_rates(
    params: ImpedanceParams, terms: LayerTerms, rate: FloatArray, accel: FloatArray
) -> Forces:
    """Eq. 4 summed (eqs. 5, 6) given r' (already saturated) and r'' per obstacle."""
    n = terms.normal
    spring = terms.stiffness * terms.distance[:, None] - terms.spring_offset  # sum_i K_i (r - q_i)
    per_obstacle = (
        terms.mass * accel[:, None] + terms.damping * rate[:, None] + spring
    ) * n  # eq. 4
    # per-layer split (for logging): each active layer's own share
    n_layers = len(params.layers)
    per_layer = np.zeros((n_layers, 2))
    for i, layer in enumerate(params.layers):
        mask = terms.active[:, i]
        if not mask.any():
            continue
        m = np.asarray(layer.mass)
        b = np.asarray(layer.damping)
        k = np.asarray(layer.stiffness)
        share = (
            m * accel[mask, None]
            + b * rate[mask, None]
            + k * (terms.distance[mask, None] - layer.radius)
        ) * n[mask]
        per_layer[i] = share.sum(axis=0)
    radii = np.asarray(params.radii)
    inside = terms.layer >= 0
    penetration = np.where(inside, radii[np.maximum(terms.layer, 0)] - terms.distance, 0.0)
    return Forces(
        per_obstacle=per_obstacle,
        per_layer=per_layer,
        total=per_obstacle.sum(axis=0),  # eqs. 5, 6
        layer=terms.layer,
        penetration=penetration,
    )
