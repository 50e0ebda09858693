"""The model's sub-step loop, compiled (numba): the arithmetic of
:func:`avoidance.correction.correct_velocity` repeated over the sub-steps of one
:meth:`avoidance.correction.ImpedanceController.step`, without Python between them.

:func:`avoidance.correction.correct_velocity` (numpy) is the reference; the tests check
that both agree to rounding. The kernel handles static and constant-velocity obstacles
(zero obstacle acceleration), which is what the controller passes.

Compiled once per machine and cached beside this file (``cache=True``), as perception's
passes are; this module is imported on the controller's first step, so importing
``avoidance`` alone does not load numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def substeps(
    radii: FloatArray,
    layer_mass: FloatArray,
    layer_damping: FloatArray,
    layer_stiffness: FloatArray,
    cumulative: bool,
    approach_only: bool,
    max_rate: float,
    robot: FloatArray,
    speed_limit: float,
    state: FloatArray,
    robot_position: FloatArray,
    obstacles: FloatArray,
    obstacle_velocities: FloatArray,
    nominal: FloatArray,
    external: FloatArray,
    h: float,
    n_sub: int,
    profile: FloatArray,
    per_obstacle: FloatArray,
    per_layer: FloatArray,
    layer_of: npt.NDArray[np.int64],
    penetration: FloatArray,
    out: FloatArray,
) -> None:
    """Advance the model by ``n_sub`` steps of ``h`` seconds (see ``correct_velocity``).

    Args:
        radii: (I,) q_i, metres, outermost first.
        layer_mass, layer_damping, layer_stiffness: (I, 2) M_i, B_i, K_i per axis.
        cumulative: layering "cumulative" (else "exclusive").
        approach_only: damping mode "approach" (else "both").
        max_rate: saturation of the radial rate in the damping term, m/s.
        robot: (3, 2) rows M_e, B_e, K_e per axis.
        speed_limit: m/s.
        state: (6,) X'_v, dX', dX at the start (x, y each); overwritten with the end state.
        robot_position: (2,) X_e, metres, at the start.
        obstacles, obstacle_velocities: (P, 2) X_o (metres) at the start and their m/s.
        nominal, external: (2,) X'_e m/s and F_e N, held over the step.
        profile: (n_sub, 2) out: X'_v after each sub-step (speed-limited), m/s.
        per_obstacle: (P, 2) out: F_o per obstacle of the last sub-step, N.
        per_layer: (I, 2) out: its split per layer, N.
        layer_of: (P,) out: innermost layer containing each obstacle, -1 outside.
        penetration: (P,) out: q_layer - r, metres (0 outside).
        out: (7,) out: total force (2), acceleration (2), saturated flag, end position (2).
    """
    n_layers = radii.shape[0]
    p_count = obstacles.shape[0]
    outer2 = radii[0] * radii[0]
    vx, vy = state[0], state[1]
    ux, uy = state[2], state[3]
    dx, dy = state[4], state[5]
    ex, ey = robot_position[0], robot_position[1]
    ox = obstacles[:, 0].copy()
    oy = obstacles[:, 1].copy()
    # per obstacle inside the outer wall, refreshed each sub-step
    nx = np.zeros(p_count)
    ny = np.zeros(p_count)
    dist = np.zeros(p_count)
    implicit = np.zeros(p_count, dtype=np.bool_)
    clipped = np.zeros(p_count)
    inside = np.zeros(p_count, dtype=np.bool_)
    layer = np.full(p_count, -1, dtype=np.int64)
    sums = np.zeros((p_count, 8))  # mass x y, damping x y, stiffness x y, K q x y
    acc_x = 0.0
    acc_y = 0.0
    saturated = False
    new_vx, new_vy = vx, vy
    for s in range(n_sub):
        l00 = robot[0, 0] / h + robot[1, 0] + robot[2, 0] * h
        l11 = robot[0, 1] / h + robot[1, 1] + robot[2, 1] * h
        l01 = 0.0
        l10 = 0.0
        r0 = (
            robot[0, 0] * (nominal[0] - ux) / h
            + robot[1, 0] * nominal[0]
            + robot[2, 0] * (dx + h * nominal[0])
            - external[0]
        )
        r1 = (
            robot[0, 1] * (nominal[1] - uy) / h
            + robot[1, 1] * nominal[1]
            + robot[2, 1] * (dy + h * nominal[1])
            - external[1]
        )
        for p in range(p_count):
            offx = ex - ox[p]
            offy = ey - oy[p]
            inside[p] = offx * offx + offy * offy <= outer2
            if not inside[p]:
                continue
            r = math.hypot(offx, offy)
            dist[p] = r
            if r > 0.0:
                nx[p] = offx / r
                ny[p] = offy / r
            else:
                nx[p] = 0.0
                ny[p] = 0.0
            count = 0
            for i in range(n_layers):
                if r <= radii[i]:
                    count += 1
            layer[p] = count - 1
            for j in range(8):
                sums[p, j] = 0.0
            for i in range(n_layers):
                active = (r <= radii[i]) if cumulative else (i == layer[p])
                if active:
                    for a in range(2):
                        sums[p, a] += layer_mass[i, a]
                        sums[p, 2 + a] += layer_damping[i, a]
                        sums[p, 4 + a] += layer_stiffness[i, a]
                        sums[p, 6 + a] += layer_stiffness[i, a] * radii[i]
            rvx = vx - obstacle_velocities[p, 0]
            rvy = vy - obstacle_velocities[p, 1]
            rate = nx[p] * rvx + ny[p] * rvy
            c = min(max(rate, -max_rate), max_rate)
            if approach_only:
                c = min(c, 0.0)
            clipped[p] = c
            implicit[p] = abs(c - rate) <= 1e-12
            n_dot_vk = nx[p] * vx + ny[p] * vy
            n_dot_vo = nx[p] * obstacle_velocities[p, 0] + ny[p] * obstacle_velocities[p, 1]
            n2 = (nx[p], ny[p])
            for a in range(2):
                damping_implicit = sums[p, 2 + a] if implicit[p] else 0.0
                coefficient = sums[p, a] / h + damping_implicit
                if a == 0:
                    l00 += coefficient * n2[0] * n2[0]
                    l01 += coefficient * n2[0] * n2[1]
                else:
                    l10 += coefficient * n2[1] * n2[0]
                    l11 += coefficient * n2[1] * n2[1]
                const = sums[p, a] * (-n_dot_vk / h) * n2[a]
                if implicit[p]:
                    damp_const = -sums[p, 2 + a] * n_dot_vo * n2[a]
                else:
                    damp_const = sums[p, 2 + a] * c * n2[a]
                spring = (sums[p, 4 + a] * r - sums[p, 6 + a]) * n2[a]
                if a == 0:
                    r0 -= const + damp_const + spring
                else:
                    r1 -= const + damp_const + spring
        det = l00 * l11 - l01 * l10
        new_vx = (l11 * r0 - l01 * r1) / det
        new_vy = (l00 * r1 - l10 * r0) / det
        acc_x = (new_vx - vx) / h
        acc_y = (new_vy - vy) / h
        if s == n_sub - 1:
            # the force breakdown of the last sub-step (what a tick reports)
            for i in range(n_layers):
                per_layer[i, 0] = 0.0
                per_layer[i, 1] = 0.0
            for p in range(p_count):
                per_obstacle[p, 0] = 0.0
                per_obstacle[p, 1] = 0.0
                penetration[p] = 0.0
                layer_of[p] = -1
                if not inside[p]:
                    continue
                layer_of[p] = layer[p]
                r = dist[p]
                rate_new = nx[p] * (new_vx - obstacle_velocities[p, 0]) + ny[p] * (
                    new_vy - obstacle_velocities[p, 1]
                )
                accel_new = nx[p] * acc_x + ny[p] * acc_y
                rate_used = rate_new if implicit[p] else clipped[p]
                n2 = (nx[p], ny[p])
                for a in range(2):
                    per_obstacle[p, a] = (
                        sums[p, a] * accel_new
                        + sums[p, 2 + a] * rate_used
                        + sums[p, 4 + a] * r
                        - sums[p, 6 + a]
                    ) * n2[a]
                for i in range(n_layers):
                    active = (r <= radii[i]) if cumulative else (i == layer[p])
                    if active:
                        for a in range(2):
                            per_layer[i, a] += (
                                layer_mass[i, a] * accel_new
                                + layer_damping[i, a] * rate_used
                                + layer_stiffness[i, a] * (r - radii[i])
                            ) * n2[a]
                if layer[p] >= 0:
                    penetration[p] = radii[layer[p]] - r
        speed = math.hypot(new_vx, new_vy)
        saturated = speed > speed_limit
        if saturated:
            new_vx = new_vx * (speed_limit / speed)
            new_vy = new_vy * (speed_limit / speed)
        ux = nominal[0] - new_vx
        uy = nominal[1] - new_vy
        dx = dx + h * ux
        dy = dy + h * uy
        vx, vy = new_vx, new_vy
        profile[s, 0] = vx
        profile[s, 1] = vy
        ex = ex + h * vx
        ey = ey + h * vy
        for p in range(p_count):
            ox[p] = ox[p] + h * obstacle_velocities[p, 0]
            oy[p] = oy[p] + h * obstacle_velocities[p, 1]
    state[0], state[1] = vx, vy
    state[2], state[3] = ux, uy
    state[4], state[5] = dx, dy
    total_x = 0.0
    total_y = 0.0
    for p in range(p_count):
        total_x += per_obstacle[p, 0]
        total_y += per_obstacle[p, 1]
    out[0] = total_x
    out[1] = total_y
    out[2] = acc_x
    out[3] = acc_y
    out[4] = 1.0 if saturated else 0.0
    out[5] = ex
    out[6] = ey


__all__ = ["substeps"]
