"""The safety figures of a run kept as it goes, from the motion it made.

:class:`RunningMotionFigures` gives, in bounded memory (a live run of any length), the
keys and values :func:`avoidance.safety.metrics.motion_summary` gives for the whole
series (:func:`wallguard.runs.motion_figures`): comfort peaks, RMS jerk and unintended
motion from the executed positions, emergencies from the guard's decisions, the
intervention from the decisions against the commands. It replaces
``wallguard.runtime.guarding.RunningSafetyFigures``, which computed every figure from the
commanded velocities (a zero command whose robot still moved reported no motion).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from avoidance.safety.metrics import EMERGENCY_GUARD, NO_COMMAND_SPEED


class RunningMotionFigures:
    """Feed it every tick (:meth:`__call__`: its ``t``, ``true_pose`` or ``pose``,
    ``nominal``, ``velocity`` and ``emergency``), or samples (:meth:`add`); ticks with a
    repeated time are left out, as :func:`wallguard.runs.motion_figures` leaves them out.

    Period k is [t_k, t_k+1]: the robot moved by p_k+1 - p_k under frame k's command and
    emergency flag (docs/safety.md, "Figures of a run"). A period's comfort samples are
    kept until every period within ``emergency_guard`` seconds after it is known (the
    comfort peaks leave out the motion within that time of an emergency, either side), so
    the memory is bounded by the guard time, not the run's length.
    """

    def __init__(self, small_speed: float = 0.05, emergency_guard: float = EMERGENCY_GUARD) -> None:
        self.small_speed = small_speed
        self.emergency_guard = emergency_guard
        # periods not yet judged: (mid, half length, accel norm or None, jerk norm or None)
        self._pending: deque[tuple[float, float, float | None, float | None]] = deque()
        self._emergency_mids: deque[float] = deque()  # emergency periods' middles, recent
        self._calm: deque[bool] = deque(maxlen=3)  # the last judged periods, calm or not
        self.n = 0
        self._t = 0.0
        self._p = (0.0, 0.0)
        self._op = (0.0, 0.0)
        self._emergency = False
        self._u: tuple[float, float] | None = None  # the last period's executed velocity
        self._mid = 0.0  # its middle, seconds
        self._speed = 0.0
        self._accel: tuple[float, float] | None = None
        self._accel_t = 0.0
        self.comfort_accel = 0.0
        self.comfort_jerk = 0.0
        self._jerk_sq = 0.0
        self._jerks = 0
        self.events = 0
        self.emergency_time = 0.0
        self.unintended = 0.0
        self._deviation = 0.0

    def __call__(self, tick: Any) -> None:
        pose = tick.true_pose if tick.true_pose is not None else tick.pose
        self.add(
            round(float(tick.t), 9),  # as the trajectory's rows stamp it
            (float(pose[0]), float(pose[1])),
            (float(tick.nominal[0]), float(tick.nominal[1])),
            (float(tick.velocity[0]), float(tick.velocity[1])),
            bool(tick.emergency),
        )

    def add(
        self,
        t: float,
        position: tuple[float, float],
        command: tuple[float, float],
        output: tuple[float, float],
        emergency: bool,
    ) -> None:
        """One sample: time s, executed position m, command and output m/s, the flag."""
        if self.n and not t > self._t:
            return
        self._deviation += math.hypot(output[0] - command[0], output[1] - command[1]) / max(
            math.hypot(*command), self.small_speed
        )
        if self.n == 0:
            self.events += int(emergency)
        else:
            self.events += int(emergency and not self._emergency)
            self._period(t, position)
        self.n += 1
        self._t, self._p, self._op, self._emergency = t, position, command, emergency

    def _period(self, t: float, position: tuple[float, float]) -> None:
        """The period that ended at ``t`` (it ran under the previous sample's command)."""
        dt = t - self._t
        step = (position[0] - self._p[0], position[1] - self._p[1])
        u = (step[0] / dt, step[1] / dt)
        mid = 0.5 * (t + self._t)
        emergency = self._emergency  # this period's flag
        if emergency:
            self.emergency_time += dt
        speed = math.hypot(*u)
        command_speed = math.hypot(*self._op)
        if command_speed > NO_COMMAND_SPEED:
            along = (step[0] * self._op[0] + step[1] * self._op[1]) / command_speed
            self.unintended += max(-along, 0.0)
        elif not (self._u is not None and speed < self._speed - 1e-9):
            self.unintended += math.hypot(*step)
        accel_norm: float | None = None
        jerk_norm: float | None = None
        if self._u is not None:
            span = mid - self._mid
            accel = ((u[0] - self._u[0]) / span, (u[1] - self._u[1]) / span)
            accel_t = 0.5 * (mid + self._mid)
            accel_norm = math.hypot(*accel)
            if self._accel is not None:
                span = accel_t - self._accel_t
                jerk_norm = math.hypot(
                    (accel[0] - self._accel[0]) / span, (accel[1] - self._accel[1]) / span
                )
                self._jerk_sq += jerk_norm * jerk_norm
                self._jerks += 1
            self._accel, self._accel_t = accel, accel_t
        self._u, self._mid, self._speed = u, mid, speed
        if emergency:
            self._emergency_mids.append(mid)
        self._pending.append((mid, 0.5 * dt, accel_norm, jerk_norm))
        self._judge(mid)

    def _judge(self, now: float | None) -> None:
        """Judge the pending periods whose guard time after them has passed by ``now``
        (the latest period's middle; None: all, the run is over): a period is calm when no
        emergency period's middle lies within the guard (and half its length) of its own;
        an acceleration counts when both its periods are calm, a jerk when all three are."""
        guard = self.emergency_guard
        while self._pending:
            mid, half, accel_norm, jerk_norm = self._pending[0]
            if now is not None and now - mid <= guard + half:
                break
            self._pending.popleft()
            while self._emergency_mids and self._emergency_mids[0] < mid - guard - half - 1.0:
                self._emergency_mids.popleft()  # too old to matter for what comes
            calm = not any(abs(e - mid) <= guard + half for e in self._emergency_mids)
            self._calm.append(calm)
            flags = list(self._calm)
            if accel_norm is not None and len(flags) >= 2 and flags[-1] and flags[-2]:
                self.comfort_accel = max(self.comfort_accel, accel_norm)
            if jerk_norm is not None and len(flags) >= 3 and all(flags[-3:]):
                self.comfort_jerk = max(self.comfort_jerk, jerk_norm)

    def figures(self) -> dict[str, float | int]:
        """comfort_max_accel_mps2, comfort_max_jerk_mps3, rms_jerk_mps3, emergency_events,
        emergency_time_s, unintended_motion_m, intervention."""
        self._judge(None)
        return {
            "comfort_max_accel_mps2": self.comfort_accel,
            "comfort_max_jerk_mps3": self.comfort_jerk,
            "rms_jerk_mps3": math.sqrt(self._jerk_sq / self._jerks) if self._jerks else 0.0,
            "emergency_events": self.events,
            "emergency_time_s": self.emergency_time,
            "unintended_motion_m": self.unintended,
            "intervention": self._deviation / self.n if self.n else 0.0,
        }


__all__ = ["RunningMotionFigures"]
