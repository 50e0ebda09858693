"""The safety figures of a run (the keys ``summary.json`` gains, issue 10 §3).

Two sources:

* :func:`motion_summary`, the figures of a run that moved: from the EXECUTED positions
  (where the robot really was at each frame time t_k), the operator's command and the
  guard's emergency flag of each period. Period k is the interval [t_k, t_k+1]: the
  robot moved by p_k+1 - p_k while the command and the output of frame k were in force;
  its executed velocity is u_k = (p_k+1 - p_k) / (t_k+1 - t_k). Accelerations are
  differences of consecutive u, jerks of consecutive accelerations; a difference is "in
  an emergency" when a period it uses after the first was an emergency's.
* :func:`safety_summary`, the same figures from the commanded (output) velocities, for a
  record with no executed motion (offline processing of a recording: the robot that was
  recorded was not driven by these commands).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: The speed below which a command counts as no command, m/s.
NO_COMMAND_SPEED = 1e-3


def safety_summary(
    t: npt.ArrayLike,
    operator_velocity: npt.ArrayLike,
    output_velocity: npt.ArrayLike,
    emergency: npt.ArrayLike,
    *,
    small_speed: float = 0.05,
) -> dict[str, float | int]:
    """The run's comfort and intent figures.

    Args:
        t: (N,) seconds, increasing.
        operator_velocity: (N, 2) m/s, the operator's command, world frame.
        output_velocity: (N, 2) m/s, what the robot was commanded (or moved at).
        emergency: (N,) bool, the output of that period was an emergency.
        small_speed: m/s, the floor of the intervention's denominator.

    Returns:
        comfort_max_accel_mps2, comfort_max_jerk_mps3: peaks outside emergencies;
        rms_jerk_mps3: over the whole run; emergency_events: how many times an emergency
        began; emergency_time_s: time spent in one; unintended_motion_m: distance moved
        against the command (the part of the displacement opposite to it) plus distance
        moved with no command while not slowing down (a stop after release is not
        unintended; being pushed is); intervention: mean |v_out - v_op| / max(|v_op|,
        small_speed).
    """
    times = np.asarray(t, dtype=np.float64).reshape(-1)
    op = np.asarray(operator_velocity, dtype=np.float64).reshape(-1, 2)
    out = np.asarray(output_velocity, dtype=np.float64).reshape(-1, 2)
    emerg = np.asarray(emergency, dtype=bool).reshape(-1)
    n = len(times)
    if not (len(op) == len(out) == len(emerg) == n):
        message = (
            f"safety_summary: t, operator_velocity, output_velocity and emergency must have "
            f"the same length, got {n}, {len(op)}, {len(out)}, {len(emerg)}"
        )
        raise ValueError(message)
    if n > 1 and not np.all(np.diff(times) > 0):
        message = "safety_summary: t must be strictly increasing"
        raise ValueError(message)
    dt = np.diff(times)
    accel = np.diff(out, axis=0) / dt[:, None] if n > 1 else np.zeros((0, 2))
    jerk = np.diff(accel, axis=0) / dt[1:, None] if n > 2 else np.zeros((0, 2))
    accel_norm = np.hypot(accel[:, 0], accel[:, 1])
    jerk_norm = np.hypot(jerk[:, 0], jerk[:, 1])
    accel_calm = ~emerg[1:] if n > 1 else np.zeros(0, dtype=bool)
    jerk_calm = (~emerg[1:-1] & ~emerg[2:]) if n > 2 else np.zeros(0, dtype=bool)

    starts = int(emerg[0]) + int(np.count_nonzero(emerg[1:] & ~emerg[:-1])) if n else 0
    emergency_time = float(dt[emerg[1:]].sum()) if n > 1 else 0.0

    # unintended motion over each interval [k, k+1], moving at the output of k+1
    unintended = 0.0
    if n > 1:
        v = out[1:]
        command = op[1:]
        speed_cmd = np.hypot(command[:, 0], command[:, 1])
        speed_out = np.hypot(v[:, 0], v[:, 1])
        has_command = speed_cmd > NO_COMMAND_SPEED
        unit = np.where(
            has_command[:, None], command / np.where(has_command, speed_cmd, 1.0)[:, None], 0.0
        )
        against = np.maximum(-np.einsum("kj,kj->k", v, unit), 0.0)
        previous = np.hypot(out[:-1, 0], out[:-1, 1])
        slowing = speed_out < previous - 1e-9
        without = np.where(~has_command & ~slowing, speed_out, 0.0)
        unintended = float((np.where(has_command, against, without) * dt).sum())

    denominator = np.maximum(np.hypot(op[:, 0], op[:, 1]), small_speed)
    deviation = np.hypot(*(out - op).T) / denominator if n else np.zeros(0)
    return {
        "comfort_max_accel_mps2": float(accel_norm[accel_calm].max(initial=0.0)),
        "comfort_max_jerk_mps3": float(jerk_norm[jerk_calm].max(initial=0.0)),
        "rms_jerk_mps3": float(np.sqrt(np.mean(jerk_norm**2))) if len(jerk_norm) else 0.0,
        "emergency_events": starts,
        "emergency_time_s": emergency_time,
        "unintended_motion_m": unintended,
        "intervention": float(deviation.mean()) if n else 0.0,
    }


def executed_velocities(t: npt.ArrayLike, positions: npt.ArrayLike) -> FloatArray:
    """(N-1, 2) m/s: the executed velocity of each period, (p_k+1 - p_k) / (t_k+1 - t_k),
    from times (N,) s and positions (N, 2) m."""
    times = np.asarray(t, dtype=np.float64).reshape(-1)
    xy = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if len(times) < 2:
        return np.zeros((0, 2))
    return np.asarray(np.diff(xy, axis=0) / np.diff(times)[:, None])


#: Seconds either side of an emergency period whose motion the comfort peaks leave out
#: (the evaluation's report says the same: wallguard.evaluation.metrics).
EMERGENCY_GUARD = 0.5


def motion_summary(
    t: npt.ArrayLike,
    positions: npt.ArrayLike,
    operator_velocity: npt.ArrayLike,
    output_velocity: npt.ArrayLike,
    emergency: npt.ArrayLike,
    *,
    small_speed: float = 0.05,
    emergency_guard: float = EMERGENCY_GUARD,
) -> dict[str, float | int]:
    """The run's comfort and intent figures from the motion it made (module docstring).

    The comfort peaks leave out every period within ``emergency_guard`` seconds of a
    period whose output was an emergency, on either side: a drive with a response time
    goes on braking hard for a while after the emergency command, and comes into it over
    the periods before.

    Args:
        t: (N,) seconds, strictly increasing: the frame times.
        positions: (N, 2) metres, where the robot really was at each t_k (the executed
            trajectory, world or odometry frame: the same as the velocities').
        operator_velocity: (N, 2) m/s, the operator's command of frame k (in force over
            period k).
        output_velocity: (N, 2) m/s, the guard's output of frame k (only the
            intervention uses it: how much the decision changed the intent).
        emergency: (N,) bool, the output of frame k was an emergency.
        small_speed: m/s, the floor of the intervention's denominator.

    Returns:
        comfort_max_accel_mps2, comfort_max_jerk_mps3: peaks of the executed motion outside
        emergencies; rms_jerk_mps3: over the whole run; emergency_events: how many times an
        emergency began; emergency_time_s: the periods spent in one; unintended_motion_m:
        the executed displacement against the command's direction (its opposite part) plus
        the displacement of every period with no command that is not slowing down (a stop
        after release is not unintended; being pushed, or creeping on, is);
        intervention: mean |v_out - v_op| / max(|v_op|, small_speed) of the decisions.
    """
    times = np.asarray(t, dtype=np.float64).reshape(-1)
    xy = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    op = np.asarray(operator_velocity, dtype=np.float64).reshape(-1, 2)
    out = np.asarray(output_velocity, dtype=np.float64).reshape(-1, 2)
    emerg = np.asarray(emergency, dtype=bool).reshape(-1)
    n = len(times)
    if not (len(xy) == len(op) == len(out) == len(emerg) == n):
        message = (
            f"motion_summary: t, positions, operator_velocity, output_velocity and emergency "
            f"must have the same length, got {n}, {len(xy)}, {len(op)}, {len(out)}, {len(emerg)}"
        )
        raise ValueError(message)
    if n > 1 and not np.all(np.diff(times) > 0):
        message = "motion_summary: t must be strictly increasing"
        raise ValueError(message)
    if not (np.isfinite(xy).all() and np.isfinite(op).all()):
        message = "motion_summary: positions and operator_velocity must be finite"
        raise ValueError(message)
    dt = np.diff(times)  # (N-1,) period k's length
    u = executed_velocities(times, xy)  # (N-1, 2) period k's executed velocity
    period_emergency = emerg[:-1] if n > 1 else np.zeros(0, dtype=bool)
    mid = 0.5 * (times[1:] + times[:-1])  # (N-1,) period k's middle
    accel = np.diff(u, axis=0) / np.diff(mid)[:, None] if len(u) > 1 else np.zeros((0, 2))
    accel_t = 0.5 * (mid[1:] + mid[:-1])
    jerk = (
        np.diff(accel, axis=0) / np.diff(accel_t)[:, None] if len(accel) > 1 else np.zeros((0, 2))
    )
    accel_norm = np.hypot(accel[:, 0], accel[:, 1])
    jerk_norm = np.hypot(jerk[:, 0], jerk[:, 1])
    # a period is calm when no emergency period lies within the guard time of it
    calm = ~period_emergency
    if period_emergency.any() and emergency_guard > 0.0:
        flagged = mid[period_emergency]
        near = np.abs(mid[:, None] - flagged[None, :]) <= emergency_guard + 0.5 * dt[:, None]
        calm = ~near.any(axis=1)
    # accel j uses periods j, j+1; jerk j uses periods j, j+1, j+2
    accel_calm = calm[1:] & calm[:-1] if len(calm) > 1 else np.zeros(0, dtype=bool)
    jerk_calm = accel_calm[1:] & accel_calm[:-1] if len(accel_calm) > 1 else np.zeros(0, dtype=bool)

    starts = int(emerg[0]) + int(np.count_nonzero(emerg[1:] & ~emerg[:-1])) if n else 0
    emergency_time = float(dt[period_emergency].sum())

    unintended = 0.0
    if n > 1:
        step = np.diff(xy, axis=0)  # (N-1, 2) metres moved in period k
        command = op[:-1]
        speed_cmd = np.hypot(command[:, 0], command[:, 1])
        has_command = speed_cmd > NO_COMMAND_SPEED
        unit = np.where(
            has_command[:, None], command / np.where(has_command, speed_cmd, 1.0)[:, None], 0.0
        )
        against = np.maximum(-np.einsum("kj,kj->k", step, unit), 0.0)
        speed = np.hypot(u[:, 0], u[:, 1])
        slowing = np.concatenate([[False], speed[1:] < speed[:-1] - 1e-9])
        moved = np.hypot(step[:, 0], step[:, 1])
        without = np.where(~has_command & ~slowing, moved, 0.0)
        unintended = float(np.where(has_command, against, without).sum())

    denominator = np.maximum(np.hypot(op[:, 0], op[:, 1]), small_speed)
    deviation = np.hypot(*(out - op).T) / denominator if n else np.zeros(0)
    return {
        "comfort_max_accel_mps2": float(accel_norm[accel_calm].max(initial=0.0)),
        "comfort_max_jerk_mps3": float(jerk_norm[jerk_calm].max(initial=0.0)),
        "rms_jerk_mps3": float(np.sqrt(np.mean(jerk_norm**2))) if len(jerk_norm) else 0.0,
        "emergency_events": starts,
        "emergency_time_s": emergency_time,
        "unintended_motion_m": unintended,
        "intervention": float(deviation.mean()) if n else 0.0,
    }


__all__ = ["EMERGENCY_GUARD", "NO_COMMAND_SPEED", "executed_velocities", "motion_summary", "safety_summary"]
