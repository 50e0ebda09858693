"""The metrics of one run, and their aggregates with 95 % confidence intervals.

A run's trajectory is the one format of every run (:data:`wallguard.runs.TRAJECTORY_COLUMNS`,
SI units, world frame): the robot's executed pose and the back-end's velocity, F_o, the
signed clearance of the profile's own footprint to the nearest obstacle, the operator's
command, and whether the controller was in an emergency (a stop it could not make within
its comfort limits; the zones' stop) in that control period. Every figure of the motion
comes from the executed poses and their differences at the control period (period k:
from row k to row k+1, under row k's command), not from what the controller commanded.

Definitions (one row per scenario x controller x operator x seed):

* ``success``: the goal reached within the time limit without any contact;
  ``collision``: contact while the robot moved; ``collision_at_rest``: a moving obstacle
  (a walker) touched the robot at rest (counted apart: no controller of the robot can
  avoid it); ``timeout``: neither.
* ``barn_score``: BARN's ``success * OT / clip(T, 2 OT, 8 OT)`` with the optimal time OT
  = the planned shortest path's length / the robot's speed limit (at most 0.5).
* ``time_close_s``: time with clearance below 0.2 m (CrowdNav's "in danger").
* comfort: ``peak_accel_mps2`` and ``peak_jerk_mps3`` outside emergencies (0.5 s either
  side of an emergency period is left out), ``jerk_integral`` (the integral of squared
  jerk, m^2/s^5) over the whole run; ``comfort_max_accel_mps2``,
  ``comfort_max_jerk_mps3``, ``rms_jerk_mps3``, ``emergency_time_s`` and
  ``unintended_motion_m`` as every run's summary has them
  (:func:`avoidance.safety.metrics.motion_summary`: a difference is in an emergency when
  a period it uses after the first was an emergency's).
* ``intervention``: how much of the operator's intent the controller changed,
  integral |u - v_cmd| dt / integral |v_cmd| dt with u the executed velocity.
* ``unintended_motion_m``: distance the robot travelled that the operator did not ask
  for: with no command (except while slowing down), plus the displacement against the
  command's direction.
* ``emergency_events``: rising edges of the emergency column.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from wallguard.runs import REST_SPEED, TRAJECTORY_COLUMNS

FloatArray = npt.NDArray[np.float64]

#: Clearance under which a robot counts as "in danger", metres (CrowdNav).
DANGER_DISTANCE = 0.2
#: Time either side of an emergency left out of the comfort peaks, seconds (the one
#: value every summary uses).
from avoidance.safety.metrics import EMERGENCY_GUARD  # noqa: E402

RATE_FIELDS = ("success", "collision", "collision_at_rest", "timeout")
MEAN_FIELDS = (
    "min_clearance_m",
    "time_to_goal_s",
    "path_length_m",
    "barn_score",
    "time_close_s",
    "peak_accel_mps2",
    "peak_jerk_mps3",
    "rms_jerk_mps3",
    "jerk_integral",
    "intervention",
    "unintended_motion_m",
    "emergency_events",
    "comfort_max_accel_mps2",
    "comfort_max_jerk_mps3",
    "emergency_time_s",
)


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a run ended.

    Attributes:
        reached: the goal was reached (within its tolerance).
        time_to_goal: seconds, when reached.
        contact: the footprint touched an obstacle (the run ends there).
        at_rest: the contact happened with the robot at rest and a moving obstacle.
        obstacle: the name (or index) of the obstacle touched, "" without contact.
    """

    reached: bool
    time_to_goal: float | None = None
    contact: bool = False
    at_rest: bool = False
    obstacle: str = ""


def barn_score(success: bool, time_s: float | None, optimal_time: float) -> float:
    """BARN's score of one run: ``success * OT / clip(T, 2 OT, 8 OT)``."""
    if not success or time_s is None or not optimal_time > 0:
        return 0.0
    return optimal_time / min(max(time_s, 2.0 * optimal_time), 8.0 * optimal_time)


def run_metrics(
    trajectory: FloatArray,
    outcome: Outcome,
    optimal_length: float | None,
    speed_limit: float,
) -> dict[str, Any]:
    """The metrics of one run (see the module docstring).

    Args:
        trajectory: (T, 13) float64, :data:`wallguard.runs.TRAJECTORY_COLUMNS`.
        optimal_length: metres of the shortest free path (None: no free path).
        speed_limit: the robot's top speed, m/s (BARN's optimal time).
    """
    from avoidance.safety.metrics import executed_velocities, motion_summary

    t = trajectory[:, 0]
    xy = trajectory[:, 1:3]
    cmd = trajectory[:, 10:12]
    clearance = trajectory[:, 9]
    emergency = trajectory[:, 12] > 0.5
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    success = outcome.reached and not outcome.contact
    finite = clearance[np.isfinite(clearance)]
    # period k (row k to k+1) under row k's command: the executed velocity u_k
    u = executed_velocities(t, xy)  # (T-1, 2)
    speed = np.hypot(u[:, 0], u[:, 1])
    cmd_speed = np.hypot(cmd[:-1, 0], cmd[:-1, 1]) if len(t) > 1 else np.zeros(0)
    if len(u) > 2 and dt > 0:
        accel = np.diff(u, axis=0) / dt  # (T-2, 2), between periods k and k+1
        jerk = np.diff(accel, axis=0) / dt  # (T-3, 2)
    else:
        accel = np.zeros((0, 2))
        jerk = np.zeros((0, 2))
    accel_norm = np.hypot(accel[:, 0], accel[:, 1]) if len(accel) else np.zeros(0)
    jerk_norm = np.hypot(jerk[:, 0], jerk[:, 1]) if len(jerk) else np.zeros(0)
    calm = _outside_emergencies(t, emergency)[:-1] if len(t) > 1 else np.zeros(0, dtype=bool)
    calm_a = calm[1:] & calm[:-1] if len(calm) > 1 else np.zeros(0, dtype=bool)
    calm_j = calm_a[1:] & calm_a[:-1] if len(calm_a) > 1 else np.zeros(0, dtype=bool)
    moved = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(t) > 1 else 0.0
    periods = np.diff(t) if len(t) > 1 else np.zeros(0)
    asked = float((cmd_speed * periods).sum())
    changed = float((np.hypot(*(u - cmd[:-1]).T) * periods).sum()) if len(u) else 0.0
    optimal_time = (optimal_length / speed_limit) if optimal_length else 0.0
    rising = int(
        np.count_nonzero(emergency[1:] & ~emergency[:-1]) + (1 if emergency[:1].any() else 0)
    )
    keep = np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, dtype=bool)
    rows = trajectory[keep]
    figures = motion_summary(
        rows[:, 0], rows[:, 1:3], rows[:, 10:12], rows[:, 4:6], rows[:, 12] > 0.5
    )
    return {
        "success": bool(success),
        "collision": bool(outcome.contact and not outcome.at_rest),
        "collision_at_rest": bool(outcome.contact and outcome.at_rest),
        "timeout": bool(not outcome.reached and not outcome.contact),
        "contact_obstacle": outcome.obstacle,
        "min_clearance_m": float(finite.min()) if finite.size else None,
        "time_to_goal_s": outcome.time_to_goal if success else None,
        "time_s": float(t[-1]) if len(t) else 0.0,
        "path_length_m": moved,
        "optimal_length_m": optimal_length,
        "barn_score": barn_score(success, outcome.time_to_goal, optimal_time),
        "time_close_s": float((clearance < DANGER_DISTANCE).sum() * dt),
        "max_speed_mps": float(speed.max()) if len(speed) else 0.0,
        "peak_accel_mps2": float(accel_norm[calm_a].max()) if calm_a.any() else 0.0,
        "peak_jerk_mps3": float(jerk_norm[calm_j].max()) if calm_j.any() else 0.0,
        "rms_jerk_mps3": figures["rms_jerk_mps3"],
        "jerk_integral": float((jerk_norm**2).sum() * dt),
        "intervention": changed / asked if asked > 0 else 0.0,
        "unintended_motion_m": figures["unintended_motion_m"],
        "emergency_events": rising,
        "comfort_max_accel_mps2": figures["comfort_max_accel_mps2"],
        "comfort_max_jerk_mps3": figures["comfort_max_jerk_mps3"],
        "emergency_time_s": figures["emergency_time_s"],
    }


def _outside_emergencies(t: FloatArray, emergency: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """(T,) samples farther than :data:`EMERGENCY_GUARD` from every emergency sample."""
    if not emergency.any():
        return np.ones(len(t), dtype=bool)
    times = t[emergency]
    k = np.searchsorted(times, t)
    before = np.abs(t - times[np.clip(k - 1, 0, len(times) - 1)])
    after = np.abs(times[np.clip(k, 0, len(times) - 1)] - t)
    return np.minimum(before, after) > EMERGENCY_GUARD


# -- aggregates ------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a rate (95 % by default); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and its Student-t 95 % interval (nan where fewer than 2 values are finite)."""
    from scipy import stats

    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(a.mean())
    if a.size < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size))
    return mean, mean - half, mean + half


def aggregate(
    rows: Iterable[Mapping[str, Any]], by: Sequence[str] = ("family", "controller", "operator")
) -> list[dict[str, Any]]:
    """One row per group: ``n``, each rate with ``_lo``/``_hi`` (Wilson) and each mean
    with ``_lo``/``_hi`` (Student t), groups in first-seen order."""
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in by), []).append(row)
    out = []
    for key, members in groups.items():
        entry: dict[str, Any] = dict(zip(by, key, strict=True))
        n = len(members)
        entry["n"] = n
        for name in RATE_FIELDS:
            k = sum(bool(m[name]) for m in members)
            lo, hi = wilson_interval(k, n)
            entry[name] = k / n
            entry[f"{name}_lo"], entry[f"{name}_hi"] = lo, hi
        for name in MEAN_FIELDS:
            mean, lo, hi = mean_interval([m[name] for m in members if m[name] is not None])
            entry[name], entry[f"{name}_lo"], entry[f"{name}_hi"] = mean, lo, hi
        out.append(entry)
    return out


__all__ = [
    "DANGER_DISTANCE",
    "MEAN_FIELDS",
    "RATE_FIELDS",
    "REST_SPEED",
    "TRAJECTORY_COLUMNS",
    "Outcome",
    "aggregate",
    "barn_score",
    "mean_interval",
    "run_metrics",
    "wilson_interval",
]
