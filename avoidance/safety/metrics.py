"""The safety figures of a recorded run (the keys ``summary.json`` gains, issue 10 §3).

Samples k = 0..N-1 at times t_k: the operator's command, the commanded (output) velocity,
and whether the output of that period was an emergency. Accelerations are finite
differences of the output between consecutive samples, jerks of consecutive accelerations;
a difference is "in an emergency" when a sample it uses after the first was produced in one.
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


__all__ = ["NO_COMMAND_SPEED", "safety_summary"]
