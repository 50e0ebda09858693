"""Velocity correction (the paper's eqs. 7-10), integrated as the dynamic system it is.

Eq. 7 reads M_e dX'' + B_e dX' + K_e dX = F_e + F_o with the velocity increment
dX' = X'_e - X'_v (eq. 10: X'_v = X'_e - dX'), where X'_e is the nominal (operator's or
planner's) velocity and X'_v the corrected one the robot is commanded. The paper drops
M_e and K_e (eq. 8) so that dX' = (F_e + F_o) / B_e (eq. 9); WallGuard keeps them in the
parameters (default 0) and integrates the full form.

F_o contains M_i r'' and B_i r' of the robot's own motion: the corrected velocity is the
state of an ODE, not a closed-form output. Each step of length h solves, for X'_v at the
end of the step (with obstacle geometry n, r and layer frozen at the start):

    M_e (dX'_{k+1} - dX'_k)/h + B_e dX'_{k+1} + K_e (dX_k + h dX'_{k+1})
        = F_e + sum_p [ M n (n.(X'_v,k+1 - X'_v,k)/h - n.A_o) + B n r'_{k+1} + K (r - q) n ]

which is linear in X'_v,k+1 (a 2x2 solve): inertia and damping implicit, springs at the
start of the step (symplectic Euler: no energy drift in the stiff inner wall), and no
finite difference across a layer change, so nothing spikes when a wall is crossed.
Damping that saturates or acts only on approach is taken at the start of the step.
Finally |X'_v| is limited to the robot's speed limit, keeping the direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from avoidance.impedance import (
    Forces,
    damped_rate,
    forces_from_rates,
    layer_terms,
    radial_rates,
)
from avoidance.params import ImpedanceParams

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CorrectionState:
    """The model's state between steps.

    Attributes:
        velocity: (2,) X'_v, the corrected (commanded) velocity, m/s.
        increment: (2,) dX' = X'_e - X'_v of the last step, m/s.
        displacement: (2,) dX, the integral of dX' (the lag behind the nominal motion), m.
    """

    velocity: tuple[float, float] = (0.0, 0.0)
    increment: tuple[float, float] = (0.0, 0.0)
    displacement: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def moving_at(cls, velocity: npt.ArrayLike) -> CorrectionState:
        """A state in which the robot already moves at ``velocity`` (2,) m/s, uncorrected."""
        vx, vy = (float(v) for v in np.asarray(velocity, dtype=np.float64).reshape(2))
        return cls(velocity=(vx, vy))


@dataclass(frozen=True, slots=True)
class CorrectionResult:
    """One step of the model.

    Attributes:
        state: the state after the step.
        velocity: (2,) X'_v after speed limiting, m/s (what the robot is commanded).
        force: (2,) F_o, newtons (eq. 6), with the step's acceleration and rates.
        forces: the per-obstacle / per-layer breakdown.
        acceleration: (2,) (X'_v,k+1 - X'_v,k) / h, m/s^2.
        saturated: whether the speed limit cut the commanded speed.
        profile: (n, 2) m/s, X'_v after each sub-step of :meth:`ImpedanceController.step`
            (each held for an equal share of its ``dt``), or None for a single step.
    """

    state: CorrectionState
    velocity: FloatArray
    force: FloatArray
    forces: Forces
    acceleration: FloatArray
    saturated: bool
    profile: FloatArray | None = None


def correct_velocity(
    params: ImpedanceParams,
    state: CorrectionState,
    robot_position: npt.ArrayLike,
    obstacle_positions: npt.ArrayLike,
    nominal_velocity: npt.ArrayLike,
    dt: float,
    *,
    obstacle_velocities: npt.ArrayLike | None = None,
    obstacle_accelerations: npt.ArrayLike | None = None,
    external_force: npt.ArrayLike = (0.0, 0.0),
    speed_limit: float = math.inf,
) -> CorrectionResult:
    """Advance the corrected velocity by one step of ``dt`` seconds (eqs. 7-10).

    Args:
        state: the state after the previous step.
        robot_position: (2,) X_e, metres, a non-rotating frame (world or odometry).
        obstacle_positions: (P, 2) X_o, nearest points of the obstacles, metres, same frame.
        nominal_velocity: (2,) X'_e, m/s: the operator's or planner's velocity now.
        obstacle_velocities, obstacle_accelerations: (P, 2), zero for static obstacles.
        external_force: (2,) F_e, newtons.
        speed_limit: the robot's maximum speed, m/s.
    """
    if not (dt > 0 and math.isfinite(dt)):
        message = f"dt must be a finite number > 0 (seconds), got {dt!r}"
        raise ValueError(message)
    h = float(dt)
    x_e = np.asarray(robot_position, dtype=np.float64).reshape(2)
    x_o = np.asarray(obstacle_positions, dtype=np.float64).reshape(-1, 2)
    p = len(x_o)
    v_o = (
        np.zeros((p, 2))
        if obstacle_velocities is None
        else np.asarray(obstacle_velocities, dtype=np.float64).reshape(p, 2)
    )
    a_o = (
        np.zeros((p, 2))
        if obstacle_accelerations is None
        else np.asarray(obstacle_accelerations, dtype=np.float64).reshape(p, 2)
    )
    v_nom = np.asarray(nominal_velocity, dtype=np.float64).reshape(2)
    f_e = np.asarray(external_force, dtype=np.float64).reshape(2)
    v_k = np.asarray(state.velocity, dtype=np.float64)
    u_k = np.asarray(state.increment, dtype=np.float64)
    d_k = np.asarray(state.displacement, dtype=np.float64)
    m_e = np.asarray(params.robot.mass)
    b_e = np.asarray(params.robot.damping)
    k_e = np.asarray(params.robot.stiffness)

    # only obstacles inside the outermost wall take part (eq. 4: zero otherwise)
    offsets = x_e[None, :] - x_o  # eq. 2
    inside = np.einsum("pj,pj->p", offsets, offsets) <= params.radii[0] ** 2
    idx = np.nonzero(inside)[0]
    terms = layer_terms(params, offsets[idx])  # eqs. 1-3
    n = terms.normal
    v_o_in = v_o[idx]
    a_o_in = a_o[idx]
    rate_k, _ = radial_rates(terms, v_k[None, :] - v_o_in, a_o_in)
    clipped = damped_rate(params, rate_k)
    implicit = np.abs(clipped - rate_k) <= 1e-12  # damping linear in the new velocity
    spring = (terms.stiffness * terms.distance[:, None] - terms.spring_offset) * n

    # Unknown: v = X'_v,k+1. Left: sum of matrices acting on v; right: constants.
    # Robot side: M_e ((v_nom - v) - u_k)/h + B_e (v_nom - v) + K_e (d_k + h (v_nom - v))
    lhs = np.diag(m_e / h + b_e + k_e * h)
    rhs = m_e * (v_nom - u_k) / h + b_e * v_nom + k_e * (d_k + h * v_nom) - f_e
    if len(idx):
        # Obstacle side, moved to the left with a minus sign (robot side = F_e + F_o).
        outer = n[:, :, None] * n[:, None, :]  # (P, 2, 2) n n^T
        damping_implicit = np.where(implicit[:, None], terms.damping, 0.0)
        lhs = lhs + ((terms.mass / h + damping_implicit)[:, :, None] * outer).sum(axis=0)
        n_dot_vk = n @ v_k
        n_dot_ao = np.einsum("pj,pj->p", n, a_o_in)
        n_dot_vo = np.einsum("pj,pj->p", n, v_o_in)
        const = terms.mass * (-n_dot_vk / h - n_dot_ao)[:, None] * n
        damp_const = np.where(
            implicit[:, None],
            -terms.damping * n_dot_vo[:, None] * n,
            terms.damping * clipped[:, None] * n,
        )
        rhs = rhs - (const + damp_const + spring).sum(axis=0)
    det = lhs[0, 0] * lhs[1, 1] - lhs[0, 1] * lhs[1, 0]
    v = np.array(
        [
            (lhs[1, 1] * rhs[0] - lhs[0, 1] * rhs[1]) / det,
            (lhs[0, 0] * rhs[1] - lhs[1, 0] * rhs[0]) / det,
        ]
    )

    acceleration = (v - v_k) / h
    rate_new, accel_new = radial_rates(terms, v[None, :] - v_o_in, acceleration[None, :] - a_o_in)
    rate_used = np.where(implicit, rate_new, clipped)
    forces = _expand(params, forces_from_rates(params, terms, rate_used, accel_new), idx, p)

    speed = float(np.hypot(*v))
    saturated = speed > speed_limit
    if saturated:
        v = v * (speed_limit / speed)
    u = v_nom - v
    displacement = d_k + h * u
    new_state = CorrectionState(
        velocity=(float(v[0]), float(v[1])),
        increment=(float(u[0]), float(u[1])),
        displacement=(float(displacement[0]), float(displacement[1])),
    )
    return CorrectionResult(
        state=new_state,
        velocity=v,
        force=forces.total,
        forces=forces,
        acceleration=acceleration,
        saturated=saturated,
    )


def _expand(params: ImpedanceParams, forces: Forces, idx: npt.NDArray[np.intp], p: int) -> Forces:
    """Per-obstacle arrays for all P obstacles from those of the ones inside a wall."""
    per_obstacle = np.zeros((p, 2))
    per_obstacle[idx] = forces.per_obstacle
    layer = np.full(p, -1, dtype=np.int64)
    layer[idx] = forces.layer
    penetration = np.zeros(p)
    penetration[idx] = forces.penetration
    return Forces(
        per_obstacle=per_obstacle,
        per_layer=forces.per_layer,
        total=forces.total,
        layer=layer,
        penetration=penetration,
    )


#: The default external force F_e of :meth:`ImpedanceController.step` (none), and the
#: kernel's read of it (one shared zero vector, never written, instead of one per step).
_NO_FORCE_ARG: tuple[float, float] = (0.0, 0.0)
_NO_FORCE: FloatArray = np.zeros(2)


#: The compiled sub-step loop, once loaded (importing it loads numba: on the first step).
_SUBSTEPS: list[Any] = []


def _load_substeps() -> Any:
    from avoidance.kernels import substeps

    _SUBSTEPS.append(substeps)
    return substeps


def _vector2(value: npt.ArrayLike) -> FloatArray:
    return np.asarray(value, dtype=np.float64).reshape(2)


def stable_substep(params: ImpedanceParams, floor: float = 2e-4, ceiling: float = 0.01) -> float:
    """The longest step, seconds, that integrates every wall accurately.

    Springs are taken at the start of a step, so in each band the step must keep
    h K / (B + B_e) <= 1/2 (the explicit spring stays monotone, with margin; the
    avoidance reference's discrete-time rule) and, where the band has inertia,
    h sqrt(K / M) <= 0.1 (a tenth of a radian of the wall's ringing per step).
    """
    b_e = min(params.robot.damping)
    bands = []
    for i in range(len(params.layers)):
        acting = (
            params.layers[: i + 1] if params.layering == "cumulative" else params.layers[i : i + 1]
        )
        k = sum(max(layer.stiffness) for layer in acting)
        b = sum(min(layer.damping) for layer in acting)
        m = sum(min(layer.mass) for layer in acting)
        if k > 0:
            bands.append(0.5 * (b + b_e) / k)
            if m > 0:
                bands.append(0.1 / math.sqrt(k / m))
    return float(min(ceiling, max(floor, min(bands, default=ceiling))))


class ImpedanceController:
    """The model with its state: call :meth:`step` once per control tick.

    Inputs are in a non-rotating frame (world or odometry); a caller that perceives
    obstacles in the robot base frame rotates them (and their velocities) by the
    robot's heading first.

    Args:
        params: the model.
        initial_velocity: (2,) m/s, the robot's velocity before the first step.
        speed_limit: m/s, the largest commanded speed.
        substep: the longest model step, seconds (default :func:`stable_substep`).
        compiled: run the sub-steps in the compiled kernel (:mod:`avoidance.kernels`);
            False runs :func:`correct_velocity` per sub-step (the numpy reference).
    """

    def __init__(
        self,
        params: ImpedanceParams,
        initial_velocity: npt.ArrayLike = (0.0, 0.0),
        speed_limit: float = math.inf,
        substep: float | None = None,
        *,
        compiled: bool = True,
    ) -> None:
        self.params = params
        self.speed_limit = speed_limit
        self.substep = stable_substep(params) if substep is None else substep
        if not (math.isfinite(self.substep) and self.substep > 0):
            message = f"ImpedanceController.substep must be a finite number > 0 (seconds), got {substep!r}"
            raise ValueError(message)
        self.compiled = compiled
        self.state = CorrectionState.moving_at(initial_velocity)
        layers = params.layers
        self._radii = np.asarray(params.radii, dtype=np.float64)
        self._layer_mass = np.array([layer.mass for layer in layers], dtype=np.float64).reshape(
            -1, 2
        )
        self._layer_damping = np.array(
            [layer.damping for layer in layers], dtype=np.float64
        ).reshape(-1, 2)
        self._layer_stiffness = np.array(
            [layer.stiffness for layer in layers], dtype=np.float64
        ).reshape(-1, 2)
        r = params.robot
        self._robot = np.array([r.mass, r.damping, r.stiffness], dtype=np.float64).reshape(3, 2)
        self._cumulative = params.layering == "cumulative"
        self._approach_only = params.damping_mode == "approach"
        self._max_rate = float(params.max_penetration_rate)

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        """Forget the past: the robot moves at ``velocity`` (2,) m/s."""
        self.state = CorrectionState.moving_at(velocity)

    def step(
        self,
        robot_position: npt.ArrayLike,
        obstacle_positions: npt.ArrayLike,
        nominal_velocity: npt.ArrayLike,
        dt: float,
        *,
        obstacle_velocities: npt.ArrayLike | None = None,
        external_force: npt.ArrayLike = _NO_FORCE_ARG,
    ) -> CorrectionResult:
        """Advance by ``dt`` seconds, in sub-steps of at most ``substep`` seconds (default
        :func:`stable_substep`) with the robot and obstacles moving at their velocities in
        between (a tick of a 15 Hz camera is longer than the stiff wall allows).

        The result is the last sub-step's, with ``profile`` the velocity after each
        sub-step ((n, 2) m/s, each held for ``dt / n`` seconds: the path a robot that
        moves exactly at X'_v follows, as the model assumed it would)."""
        if not (dt > 0 and math.isfinite(dt)):
            message = f"dt must be a finite number > 0 (seconds), got {dt!r}"
            raise ValueError(message)
        x_e = np.asarray(robot_position, dtype=np.float64).reshape(2)
        x_o = np.ascontiguousarray(obstacle_positions, dtype=np.float64).reshape(-1, 2)
        v_o = (
            np.zeros_like(x_o)
            if obstacle_velocities is None
            else np.ascontiguousarray(obstacle_velocities, dtype=np.float64).reshape(-1, 2)
        )
        n_sub = max(1, math.ceil(dt / self.substep - 1e-9))
        h = dt / n_sub
        if self.compiled:
            return self._step_compiled(x_e, x_o, v_o, nominal_velocity, external_force, h, n_sub)
        result: CorrectionResult | None = None
        profile = np.empty((n_sub, 2))
        for k in range(n_sub):
            result = correct_velocity(
                self.params,
                self.state,
                x_e,
                x_o,
                nominal_velocity,
                h,
                obstacle_velocities=v_o,
                external_force=external_force,
                speed_limit=self.speed_limit,
            )
            self.state = result.state
            profile[k] = result.velocity
            x_e = x_e + h * result.velocity
            x_o = x_o + h * v_o
        assert result is not None
        return replace(result, profile=profile)

    def _step_compiled(
        self,
        x_e: FloatArray,
        x_o: FloatArray,
        v_o: FloatArray,
        nominal_velocity: npt.ArrayLike,
        external_force: npt.ArrayLike,
        h: float,
        n_sub: int,
    ) -> CorrectionResult:
        substeps = _SUBSTEPS[0] if _SUBSTEPS else _load_substeps()
        p = len(x_o)
        n_layers = len(self._radii)
        s = self.state
        (vx, vy), (ux, uy), (dx, dy) = s.velocity, s.increment, s.displacement
        state = np.array((vx, vy, ux, uy, dx, dy), dtype=np.float64)
        # every output is written by the kernel (the breakdown at its last sub-step)
        profile = np.empty((n_sub, 2))
        per_obstacle = np.empty((p, 2))
        per_layer = np.empty((n_layers, 2))
        layer = np.empty(p, dtype=np.int64)
        penetration = np.empty(p)
        out = np.empty(7)
        substeps(
            self._radii,
            self._layer_mass,
            self._layer_damping,
            self._layer_stiffness,
            self._cumulative,
            self._approach_only,
            self._max_rate,
            self._robot,
            float(self.speed_limit),
            state,
            x_e,
            x_o,
            v_o,
            np.asarray(nominal_velocity, dtype=np.float64).reshape(2),
            _NO_FORCE if external_force is _NO_FORCE_ARG else _vector2(external_force),
            float(h),
            int(n_sub),
            profile,
            per_obstacle,
            per_layer,
            layer,
            penetration,
            out,
        )
        e = state.tolist()
        self.state = CorrectionState((e[0], e[1]), (e[2], e[3]), (e[4], e[5]))
        total = out[0:2].copy()
        forces = Forces(per_obstacle, per_layer, total, layer, penetration)
        return CorrectionResult(
            self.state, profile[-1].copy(), total, forces, out[2:4].copy(), bool(out[4]), profile
        )
