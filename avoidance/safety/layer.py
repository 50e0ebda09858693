"""The safety layer: after the impedance model, before the tracker (see docs/safety.md).

Each command period, in this order:

1. **Intent (§2).** The model's velocity X'_v is split along the operator's command X'_e
   (already clipped to the profile's speed): the part along it is kept within
   [0, |X'_e|] (never against the command, never faster), the sideways part is kept only
   as far as the sensors see (the sideways part is shortened until the direction lies in
   a seen sector), and the result is cut to |X'_e|. A zero command gives zero. With
   ``yield = true`` the model may also move with no command or against it (the paper's
   yielding), but only in a direction the sensors see now.
2. **Stopping rule (§1), shaping.** For every reported point (the guard's points: outlines,
   memory, drop-off edges, hazards, predicted walkers), the speed along the chosen direction
   is capped so that a comfortable stop (comfort deceleration, jerk-limited S-curve, after
   the latency and the drive's response, less the drive's lag) ends ``stop_margin`` and the
   motion check's spacing short of it (:mod:`avoidance.safety.braking`).
3. **Comfort (§3).** The output follows that target with its acceleration and jerk limited
   to the profile's comfort limits (a jerk-limited second-order tracker, its speed's rate
   jerk-limited too, aiming at :data:`TRACK_JERK_SHARE` of the jerk), so a jump of the
   model's velocity (an obstacle leaving the outer wall with M_e = 0) never reaches the
   wheels; the output then keeps to the intent rules and lies in seen space (or brakes
   along its own direction).
4. **Emergency (§1).** If the comfortable output is faster than an emergency stop
   (emergency deceleration, no jerk ramp) allows, the output is cut to that speed:
   ``emergency = True``. A cut that the drive could not deliver along the new direction
   (more than the emergency deceleration in one period) brakes along the previous
   direction instead. A period beyond :data:`COMFORT_TOLERANCE` of the comfort limits is an
   emergency too.
5. **The last word (§1), :meth:`SafetyLayer.admit`.** The drive's own command (after the
   tracker) is checked along the motion the drive will make against every reported point
   (:mod:`avoidance.safety.motion`); one that fails is replaced by the admissible motion
   closest to it (:mod:`avoidance.safety.choose`), or a stop.

The layer keeps its previous output velocity and acceleration, the drive's last command and
its measured speed (for the lag). Its shaping period runs in
one compiled call (:mod:`avoidance.safety.kernels`, about 20 times faster than numpy on
2-vectors); ``SafetyLayer(profile, compiled=False)`` runs this module's numpy code, the
reference the compiled one is tested against (``tests/avoidance/test_safety_compiled.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from avoidance.safety.braking import speed_cap
from avoidance.safety.choose import candidates
from avoidance.safety.contract import (
    MotionDecision,
    MotionRequest,
    SafetyDecision,
    SafetyRequest,
)
from avoidance.safety.motion import CHECK_SPACING, MotionCheck
from avoidance.safety.profile import RobotProfile
from avoidance.safety.seen import check_sectors, forward_sector, in_sectors
from interfaces.drive import respond
from interfaces.validation import check_number

FloatArray = npt.NDArray[np.float64]

#: cos of the largest angle (rad) between two directions that count as the same one
#: (the compiled kernel's own copy must be equal).
ALIGNED = math.cos(1e-3)
#: Share of the comfort jerk the layer's output aims at (the stopping rule's S-curve, the
#: tracker, the speed's rate): the drive's response and a differential drive's turn add to
#: the executed motion's jerk, which the figures hold to the limit itself.
TRACK_JERK_SHARE = 0.9
#: A period whose commanded acceleration or jerk exceeds the comfort limits by more than
#: this factor is an emergency (docs/safety.md §3; the kernel's own copy must be equal).
COMFORT_TOLERANCE = 1.05
#: Speeds below this (m/s) are no motion.
SMALL_SPEED = 1e-6
#: How finely the sideways part is shortened to reach seen space (steps from 1 to 0).
_SEEN_STEPS = np.linspace(1.0, 0.0, 65)
#: The shares of a command the motion check tries, after the whole one, when that one is
#: not admissible (largest first; the last is a stop).
ADMIT_SCALES = np.array([0.85, 0.7, 0.55, 0.4, 0.3, 0.2, 0.12, 0.06, 0.0])


def _norm(v: FloatArray) -> float:
    return float(math.hypot(float(v[0]), float(v[1])))


def _clip_norm(v: FloatArray, limit: float) -> FloatArray:
    n = _norm(v)
    return v * (limit / n) if n > limit else v


def _vector(name: str, value: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size != 2:
        message = f"SafetyRequest.{name} must have shape (2,), got {arr.shape}"
        raise ValueError(message)
    return arr.reshape(2).copy()


def _read_vector(name: str, value: npt.ArrayLike) -> FloatArray:
    """:func:`_vector` without the copy, for a reader that does not keep it."""
    arr = np.asarray(value, dtype=np.float64)
    return arr if arr.shape == (2,) else _vector(name, value)


def _points(name: str, value: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        message = f"SafetyRequest.{name} must have shape (P, 2), got {arr.shape}"
        raise ValueError(message)
    return arr


class SafetyLayer:
    """The guard between the impedance model and the tracker (a ``VelocityGuard``).

    Args:
        profile: the robot's footprint, limits and safety settings; with
            ``profile.safety.enabled = False`` the model's velocity passes untouched.
        compiled: run each period in the compiled kernel (the default); False runs the
            numpy reference (the same decisions, to rounding).
    """

    def __init__(self, profile: RobotProfile, *, compiled: bool = True) -> None:
        self.profile = profile
        self.compiled = compiled
        self._v = np.zeros(2)
        self._a = np.zeros(2)
        self._last_out: FloatArray | None = None  # the compiled step's output, if _v/_a are its views
        self._drive_speed = 0.0  # m/s: how fast the drive moves (it lags its command)
        self._last_command = np.zeros(3)  # the last twist the drive was told (body frame)
        self._kernel: tuple[FloatArray, Any, tuple[str, ...]] | None = None
        self._forward = np.ascontiguousarray(forward_sector(profile.safety.field_of_view))
        self._checks: dict[bool, MotionCheck] = {}

    @property
    def velocity(self) -> FloatArray:
        """(2,) m/s, the last output velocity, world frame."""
        return self._v.copy()

    @property
    def acceleration(self) -> FloatArray:
        """(2,) m/s^2, the comfort tracker's acceleration state."""
        return self._a.copy()

    def reset(self, velocity: npt.ArrayLike = (0.0, 0.0)) -> None:
        """Forget the past: the robot moves at ``velocity`` (2,) m/s and does not accelerate."""
        self._v = np.asarray(velocity, dtype=np.float64).reshape(2).copy()
        self._a = np.zeros(2)
        self._last_out = None
        self._drive_speed = _norm(self._v)
        self._last_command = np.zeros(3)

    def motion_check(self, *, holonomic: bool = False) -> MotionCheck:
        """The profile's admissibility check for a differential drive or a holonomic base."""
        check = self._checks.get(holonomic)
        if check is None:
            p = self.profile
            check = MotionCheck(
                p.footprint,
                p.drive,
                p.safety.stop_margin,
                holonomic=holonomic,
                compiled=self.compiled,
            )
            self._checks[holonomic] = check
        return check

    def admit(self, request: MotionRequest) -> MotionDecision:
        """The last word on the drive's command (docs/safety.md §1): ``request.command`` when
        its motion — the drive told it for the reaction time, then to stop — keeps the
        footprint off every reported point (:class:`~avoidance.safety.motion.MotionCheck`);
        else the admissible motion closest to it that the operator's intent allows
        (:func:`avoidance.safety.choose.candidates`: turning, arcs along what is in the
        way, slower), or a stop when none is. A stop is kept as it is. Without ``request.operator_velocity`` the command is only cut
        along its own path (:data:`ADMIT_SCALES`). A motion beyond one period's comfort
        change is an emergency; after any choice the layer's comfort state restarts from
        the motion kept."""
        command = np.asarray(request.command, dtype=np.float64).reshape(3)
        if not self.profile.safety.enabled:
            return MotionDecision(command=command.copy())
        holonomic = bool(request.holonomic)
        check = self.motion_check(holonomic=holonomic)
        dt = check_number("MotionRequest.dt (s)", request.dt, low=0.0, low_open=True, high=10.0)
        state = np.asarray(request.state, dtype=np.float64).reshape(3)
        points = _points("points_world", request.points_world)
        pose = tuple(float(p) for p in request.pose)
        operator = (
            None
            if request.operator_velocity is None
            else np.asarray(request.operator_velocity, dtype=np.float64).reshape(2)
        )
        if not (
            len(pose) == 3
            and all(math.isfinite(p) for p in pose)
            and bool(np.all(np.isfinite(command)))
            and bool(np.all(np.isfinite(state)))
            and bool(np.all(np.isfinite(points)))
            and math.isfinite(float(request.latency))
            and (operator is None or bool(np.all(np.isfinite(operator))))
        ):
            self.reset((0.0, 0.0))
            self._last_command = np.zeros(3)
            return MotionDecision(
                command=np.zeros(3), scale=0.0, admissible=False, emergency=True, slack=-math.inf
            )
        hold = max(float(request.latency), self.profile.safety.latency_budget, dt)
        self._drive_speed = float(math.hypot(state[0], state[1]))  # measured: the next step's lag
        x, y, theta = pose
        c, s = math.cos(theta), math.sin(theta)
        to_base = np.array(((c, -s), (s, c)))
        base = np.ascontiguousarray((points - (x, y)) @ to_base)  # world -> base
        asked = operator @ to_base if operator is not None else None
        whole = float(check.slack(state, command[None, :], hold, base)[0])
        if whole >= 0.0 or not np.any(command):
            # a stop stays a stop: the walls or the stopping rule hold the robot (moving
            # off again from rest is the shaping's, jerk-limited, not a choice here)
            self._last_command = command.copy()
            return MotionDecision(command=command.copy(), admissible=whole >= 0.0, slack=whole)
        if asked is None:
            slacks = check.slack(state, ADMIT_SCALES[:, None] * command[None, :], hold, base)
            ok = np.flatnonzero(slacks >= 0.0)
            k = int(ok[0]) if len(ok) else len(ADMIT_SCALES) - 1
            return self._kept(
                command * float(ADMIT_SCALES[k]), command, c, s, bool(len(ok)), True, float(slacks[k])
            )
        limits = self.profile.limits
        options = candidates(
            command,
            self._last_command,
            asked,
            holonomic=holonomic,
            max_speed=limits.max_speed,
            max_angular_speed=limits.max_angular_speed,
            comfort_acceleration=limits.comfort_acceleration,
            angular_deceleration=limits.angular_deceleration,
            dt=dt,
            hold=hold,
            sectors=self._sectors(request.seen_sectors),
            yield_=self.profile.safety.yield_,
        )
        index, slack = check.first_admissible(state, options.twists, hold, base)
        if index < 0:
            return self._kept(np.zeros(3), command, c, s, False, True, slack)
        kept = options.twists[index]
        # a choice beyond one period's comfort change, or a cut that jerks the speed by more
        # than the comfort jerk allows in one period, is an emergency (and counted)
        jolt = float(np.hypot(kept[0] - command[0], kept[1] - command[1])) / (dt * dt)
        harsh = jolt > COMFORT_TOLERANCE * limits.comfort_jerk
        return self._kept(
            kept, command, c, s, True, harsh or not bool(options.comfortable[index]), slack
        )

    def _kept(
        self,
        kept: FloatArray,
        command: FloatArray,
        c: float,
        s: float,
        admissible: bool,
        emergency: bool,
        slack: float,
    ) -> MotionDecision:
        """The decision for a motion the layer chose in place of ``command``: the comfort
        tracker restarts from what the drive is told (world frame)."""
        kept = np.asarray(kept, dtype=np.float64).reshape(3).copy()
        self._v = np.array((c * kept[0] - s * kept[1], s * kept[0] + c * kept[1]))
        self._a = np.zeros(2)
        self._last_out = None
        self._last_command = kept.copy()
        asked_speed = float(np.hypot(command[0], command[1]))
        scale = float(np.hypot(kept[0], kept[1])) / asked_speed if asked_speed > 0 else math.inf
        return MotionDecision(
            command=kept, scale=scale, admissible=admissible, emergency=emergency, slack=slack
        )

    def step(self, request: SafetyRequest) -> SafetyDecision:
        """One command period: the velocity the robot is commanded (see the module docstring)."""
        if self.compiled and self.profile.safety.enabled:
            return self._step_compiled(request)
        return self._step_reference(request)

    def _lag_distance(self, dt: float) -> float:
        """Metres the drive will still cover beyond what the stopping rule charges its
        command for: its speed runs ahead of a falling command by (x - s), and a first-order
        drive covers (x - s) tau more than its command before it settles. ``x`` is the
        drive's speed (measured at the last ``admit``, else predicted from the commands),
        moved on by this period; (x - s) is at least a tau, its value during a comfortable
        stop."""
        drive = self.profile.drive
        if drive.response_time == 0.0 or not math.isfinite(dt) or dt <= 0.0:
            return 0.0
        command = _norm(self._v)
        x = respond((self._drive_speed, 0.0, 0.0), (command, 0.0, 0.0), dt, drive)[0]
        self._drive_speed = x
        # while the command falls at the comfort deceleration a, a first-order drive runs
        # a tau ahead of it: that much is kept in reserve from the start, so the cap does
        # not shrink under a stop already under way
        steady = self.profile.limits.comfort_acceleration * drive.response_time
        return max(x - command, steady) * drive.response_time

    def _compiled(self) -> tuple[FloatArray, Any, tuple[str, ...]]:
        """The profile's constants as the kernel reads them, the kernel and its reason
        names (loaded on the first step: importing the layer does not load numba)."""
        if self._kernel is None:
            from avoidance.safety import kernels as k

            footprint, limits, settings = (
                self.profile.footprint,
                self.profile.limits,
                self.profile.safety,
            )
            packed = np.zeros(k.N_PARAMS)
            packed[k.P_YIELD] = 1.0 if settings.yield_ else 0.0
            packed[k.P_MAX_SPEED] = limits.max_speed
            packed[k.P_LATENCY_BUDGET] = settings.latency_budget
            packed[k.P_STOP_MARGIN] = settings.stop_margin + CHECK_SPACING
            packed[k.P_MAX_ANGULAR] = limits.max_angular_speed
            packed[k.P_COMFORT_ACCEL] = limits.comfort_acceleration
            packed[k.P_COMFORT_JERK] = TRACK_JERK_SHARE * limits.comfort_jerk
            packed[k.P_JERK_LIMIT] = limits.comfort_jerk
            packed[k.P_EMERGENCY_DECEL] = limits.emergency_deceleration
            packed[k.P_RECTANGLE] = 0.0 if footprint.shape == "circle" else 1.0
            packed[k.P_RADIUS] = footprint.radius
            packed[k.P_HALF_X] = footprint.length / 2
            packed[k.P_HALF_Y] = footprint.width / 2
            packed[k.P_CENTRE_X : k.P_CENTRE_Y + 1] = footprint.centre_base
            packed[k.P_SMALL_SPEED] = SMALL_SPEED
            packed[k.P_RESPONSE] = self.profile.drive.response_time
            self._kernel = (packed, k.decide, k.REASONS)
        return self._kernel

    def _step_compiled(self, request: SafetyRequest) -> SafetyDecision:
        """:meth:`step` in one compiled call (the inputs checked as the reference does)."""
        constants, decide, reasons = self._compiled()
        dt = request.dt
        if not (isinstance(dt, float) and 0.0 < dt <= 10.0):
            dt = check_number("SafetyRequest.dt (s)", dt, low=0.0, low_open=True, high=10.0)
        # the kernel only reads its inputs: no copies (the reference copies, as it keeps them)
        model = _read_vector("model_velocity", request.model_velocity)
        operator = _read_vector("operator_velocity", request.operator_velocity)
        obstacles = _points("obstacles_world", request.obstacles_world)
        hazards = _points("hazards_world", request.hazards_world)
        points = obstacles if len(hazards) == 0 else np.concatenate([obstacles, hazards], axis=0)
        p = request.pose
        pose = (
            (float(p[0]), float(p[1]), float(p[2]))
            if len(p) == 3
            else (math.nan, math.nan, math.nan)  # a fault: the kernel stops the robot
        )
        sectors = self._sectors(request.seen_sectors)
        last = self._last_out
        previous = (
            last[0:4]
            if last is not None
            else np.array((self._v[0], self._v[1], self._a[0], self._a[1]))
        )
        out = np.empty(9)
        decide(
            constants,
            previous,
            model,
            operator,
            pose[0],
            pose[1],
            pose[2],
            float(dt),
            float(request.latency),
            self._lag_distance(float(dt)),
            points if points.flags.c_contiguous else np.ascontiguousarray(points),
            sectors,
            _SEEN_STEPS,
            out,
        )
        self._v, self._a = out[0:2], out[2:4]  # views of this period's own output
        self._last_out = out
        values = out.tolist()
        return SafetyDecision(
            velocity=out[0:2].copy(),
            emergency=bool(values[4]),
            limited=bool(values[5]),
            reason=reasons[int(values[6])],
            max_angular_speed=values[7],
            clearance=values[8],
        )

    def _sectors(self, seen: npt.ArrayLike | None) -> FloatArray:
        """(S, 2) contiguous checked sectors: the forward view for None."""
        if seen is None:
            return self._forward
        return np.ascontiguousarray(check_sectors(seen))

    def _step_reference(self, request: SafetyRequest) -> SafetyDecision:
        """:meth:`step` in numpy, 2-vector by 2-vector: the reference."""
        dt = check_number("SafetyRequest.dt (s)", request.dt, low=0.0, low_open=True, high=10.0)
        model = _vector("model_velocity", request.model_velocity)
        operator = _vector("operator_velocity", request.operator_velocity)
        if not self.profile.safety.enabled:
            self._v, self._a = model.copy(), np.zeros(2)
            self._last_out = None
            return SafetyDecision(velocity=model, reason="off")
        obstacles = _points("obstacles_world", request.obstacles_world)
        hazards = _points("hazards_world", request.hazards_world)
        points = np.concatenate([obstacles, hazards], axis=0)
        pose = tuple(float(p) for p in request.pose)
        finite = (
            len(pose) == 3
            and all(math.isfinite(p) for p in pose)
            and bool(np.all(np.isfinite(model)))
            and bool(np.all(np.isfinite(operator)))
            and bool(np.all(np.isfinite(points)))
            and math.isfinite(float(request.latency))
        )
        if not finite:
            # a fault in what the layer is told: stop (the drive brakes as hard as it can)
            self._v, self._a = np.zeros(2), np.zeros(2)
            self._last_out = None
            return SafetyDecision(
                velocity=np.zeros(2),
                emergency=True,
                limited=True,
                reason="fault",
                max_angular_speed=0.0,
            )
        x, y, theta = pose
        sectors = (
            self._forward if request.seen_sectors is None else check_sectors(request.seen_sectors)
        )
        limits = self.profile.limits
        settings = self.profile.safety

        # §2: what the operator asked for
        command = self.profile.clip_command(operator)
        wanted, reason = self._intent(command, model, theta, sectors)
        wanted = _clip_norm(wanted, limits.max_speed)

        # §1: free distances from the footprint; the reaction time includes the drive's
        # response. Turning is checked exactly along the drive's motion (``admit``).
        latency = (
            max(float(request.latency), settings.latency_budget, dt)
            + self.profile.drive.response_time
        )
        distance, _, normals = self.profile.footprint.nearest((x, y, theta), points)
        # the shaping aims one check spacing beyond the margin: the motion check's own
        # tolerance (``motion.CHECK_SPACING``), so a comfortable stop never meets it
        lag = self._lag_distance(dt)
        free = distance - (settings.stop_margin + CHECK_SPACING) - lag
        omega = limits.max_angular_speed
        target = wanted
        speed = _norm(target)
        if speed > SMALL_SPEED:
            cap = speed_cap(
                target / speed,
                free,
                normals,
                latency,
                limits.comfort_acceleration,
                TRACK_JERK_SHARE * limits.comfort_jerk,
            )
            previous = _norm(self._v)
            if previous > SMALL_SPEED:
                # the output still moves along its old direction while it turns to the new
                # one: slow for what lies along that one too
                cap = min(
                    cap,
                    speed_cap(
                        self._v / previous,
                        free,
                        normals,
                        latency,
                        limits.comfort_acceleration,
                        TRACK_JERK_SHARE * limits.comfort_jerk,
                    ),
                )
            if cap < speed:
                target = target * (cap / speed)
                reason = "stop-distance"

        # §3: comfort limits on the output
        asked = max(_norm(command), _norm(wanted) if settings.yield_ else 0.0)
        out, accel = self._track(target, dt, asked)
        out, accel = self._smooth_speed(out, accel, dt, command)
        if reason == "free" and _norm(out - target) > 1e-9:
            reason = "comfort"
        # never faster than the operator asked, except while braking down to it
        out_speed, before = _norm(out), _norm(self._v)
        if out_speed > asked and out_speed > before:
            out = out * (max(asked, before) / out_speed)
            accel = (out - self._v) / dt
        # never a new component against the command (one left from before may brake down)
        if not settings.yield_ and _norm(command) > SMALL_SPEED:
            u = command / _norm(command)
            floor = min(0.0, float(self._v @ u))
            along = float(out @ u)
            if along < floor:
                out = out + (floor - along) * u
                accel = (out - self._v) / dt
        # §2: the output itself lies in seen space, along the operator's own direction,
        # or brakes down along the direction it already had
        out_speed, before = _norm(out), _norm(self._v)
        if out_speed > SMALL_SPEED and not in_sectors(
            [math.atan2(out[1], out[0]) - theta], sectors
        )[0]:
            asked_speed = _norm(command)
            along_command = (
                asked_speed > SMALL_SPEED
                and float(out @ command) >= out_speed * asked_speed * ALIGNED
            )
            along_before = (
                before > SMALL_SPEED and float(out @ self._v) >= out_speed * before * ALIGNED
            )
            if not along_command and not (along_before and out_speed <= before):
                keep = min(out_speed, before) / before if before > SMALL_SPEED else 0.0
                out = self._v * keep
                accel = (out - self._v) / dt

        # §1: an emergency stop where the comfortable output cannot stop in time
        emergency = False
        out_speed = _norm(out)
        if out_speed > SMALL_SPEED:
            direction = out / out_speed
            # the emergency cut charges no lag reserve: the hard rule is ``admit``'s
            free_e = free + lag
            cap_e = speed_cap(direction, free_e, normals, latency, limits.emergency_deceleration)
            if out_speed > cap_e + 1e-9:
                reason = "stop-distance"
                out = self._emergency(direction, out_speed, cap_e, free_e, normals, latency, dt)
                accel = (out - self._v) / dt
                # an emergency is a cut beyond the comfort limits: braking harder than the
                # comfort acceleration, or changing the acceleration faster than its jerk
                braking = (_norm(self._v) - _norm(out)) / dt
                jolt = _norm(accel - self._a) / dt
                emergency = (
                    braking > limits.comfort_acceleration + 1e-9
                    or jolt > limits.comfort_jerk * (1.0 + 1e-9)
                )
                if emergency:
                    accel = np.zeros(2)  # the comfort tracker starts afresh from here
        if not emergency and np.any(out):
            # §3: a period beyond the comfort limits (an intent cut, a landing on a moving
            # cap) is an emergency, and counted as one; a stop's last period, landing on
            # zero, is not (docs/safety.md §3)
            jolt = _norm(accel - self._a) / dt
            emergency = (
                jolt > COMFORT_TOLERANCE * limits.comfort_jerk
                or _norm(accel) > COMFORT_TOLERANCE * limits.comfort_acceleration
            )
        self._v, self._a = out.copy(), accel
        self._last_out = None
        return SafetyDecision(
            velocity=out,
            emergency=emergency,
            limited=bool(_norm(out - model) > 1e-9),
            reason=reason,
            max_angular_speed=float(omega),
            clearance=float(distance.min()) if len(distance) else math.inf,
        )

    def _intent(
        self, operator: FloatArray, model: FloatArray, theta: float, sectors: FloatArray
    ) -> tuple[FloatArray, str]:
        """§2: the part of the model's velocity the operator asked for, into seen space."""
        yield_ = self.profile.safety.yield_
        command = _norm(operator)
        if command <= SMALL_SPEED:
            if not yield_ or _norm(model) <= SMALL_SPEED:
                return np.zeros(2), "intent"
            bearing = math.atan2(model[1], model[0]) - theta
            seen = bool(in_sectors([bearing], sectors)[0])
            return (model.copy(), "yield") if seen else (np.zeros(2), "yield")
        u = operator / command
        along = float(model @ u)
        side = model - along * u
        reason = "free"
        if not yield_ and not 0.0 <= along <= command:
            along = min(max(along, 0.0), command)
            reason = "intent"
        if _norm(side) > SMALL_SPEED or along < 0.0:
            candidates = along * u[None, :] + _SEEN_STEPS[:, None] * side[None, :]
            bearings = np.arctan2(candidates[:, 1], candidates[:, 0]) - theta
            ok = in_sectors(bearings, sectors)
            ok[-1] |= along >= 0.0  # the operator's own direction needs no sensor
            first = np.flatnonzero(ok)
            if len(first) == 0:
                return np.zeros(2), "yield"
            if first[0] > 0:
                reason = "intent" if not yield_ else "yield"
            v = candidates[first[0]].copy()
        else:
            v = along * u
        if not yield_ and _norm(v) > command:
            v = v * (command / _norm(v))
            reason = "intent"
        return v, reason

    def _track(
        self, target: FloatArray, dt: float, bound: float = math.inf
    ) -> tuple[FloatArray, FloatArray]:
        """§3: one step of a jerk-limited tracker of ``target``: (velocity, acceleration).

        The acceleration heads for the largest value from which ramping down at the jerk
        limit still ends exactly on the target (discrete form of a = sqrt(2 j |e|)), moves
        there by at most j dt, and stays within the comfort acceleration. Its component
        along the velocity is held, the same way, to what still ends within the speed
        ``bound`` (the operator's speed), so a turn at full speed does not swing out past it.
        """
        a_max = self.profile.limits.comfort_acceleration
        j_max = TRACK_JERK_SHARE * self.profile.limits.comfort_jerk
        v, a = self._v, self._a
        jd = j_max * dt

        def reach(room: float) -> float:
            return 0.5 * (-jd + math.sqrt(jd * jd + 8.0 * j_max * max(room, 0.0)))

        error = target - v
        gap = _norm(error)
        desired = error / gap * min(a_max, reach(gap)) if gap > 0.0 else np.zeros(2)
        speed = _norm(v)
        change = desired - a
        if math.isfinite(bound) and speed > SMALL_SPEED:
            ahead = v / speed
            excess = float(desired @ ahead) - reach(bound - speed)
            if excess > 0.0:
                desired = desired - excess * ahead
                change = desired - a
            # the part along the velocity first (it keeps the speed within the bound), the
            # turning part with what is left of the jerk budget
            radial = min(max(float(change @ ahead), -jd), jd)
            turning = _clip_norm(
                change - float(change @ ahead) * ahead, math.sqrt(jd * jd - radial * radial)
            )
            change = radial * ahead + turning
        else:
            change = _clip_norm(change, jd)
        accel = _clip_norm(a + change, a_max)
        out = v + accel * dt
        if gap > 0.0 and float(error @ (target - out)) <= 0.0:
            # this step reaches (or would pass) the target: land on it where the jerk limit
            # allows (a target that moved towards the output may not allow it: then pass it
            # by a little and come back), and always on a stop (never through zero)
            landing = (target - v) / dt
            through_zero = _norm(target) <= SMALL_SPEED and float(out @ v) <= 0.0
            if _norm(landing - a) <= j_max * dt * (1.0 + 1e-9) or through_zero:
                out = target.copy()
                accel = landing
        return out, accel

    def _smooth_speed(
        self, out: FloatArray, accel: FloatArray, dt: float, command: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """§3: the output's speed, not only its vector, within the comfort jerk: a drive
        follows the speed |v| (a differential drive's forward speed) and while the vector
        turns, |v| can change its rate faster than the vector's jerk limit lets the vector.
        The speed's rate moves by at most jerk dt from the previous one (the previous
        acceleration along the previous velocity) and stays within the comfort
        acceleration; a stop landing on zero is left as it is, and so is an output with a
        part against the ``command`` (2,) that the limit would make slow down later: intent
        ranks above comfort."""
        before = _norm(self._v)
        speed = _norm(out)
        if speed == 0.0 or before <= SMALL_SPEED:
            return out, accel
        limits = self.profile.limits
        rate_before = float(self._a @ self._v) / before
        rate = (speed - before) / dt
        step = TRACK_JERK_SHARE * limits.comfort_jerk * dt
        limited = min(max(rate, rate_before - step), rate_before + step)
        limited = min(max(limited, -limits.comfort_acceleration), limits.comfort_acceleration)
        if limited == rate or (limited > rate and float(out @ command) < 0.0):
            return out, accel
        kept = max(before + limited * dt, 0.0)
        out = out * (kept / speed)
        return out, (out - self._v) / dt

    def _emergency(
        self,
        direction: FloatArray,
        speed: float,
        cap: float,
        free: FloatArray,
        normals: FloatArray,
        latency: float,
        dt: float,
    ) -> FloatArray:
        """§1: the velocity that stops in time, braking at most at the emergency deceleration
        where that is enough."""
        decel = self.profile.limits.emergency_deceleration
        previous = _norm(self._v)
        floor = max(0.0, previous - decel * dt)  # the slowest the drive reaches this period
        if cap >= floor - 1e-9 or previous <= SMALL_SPEED:
            return direction * min(cap, speed)
        back = self._v / previous
        cap_back = speed_cap(back, free, normals, latency, decel)
        if cap_back >= floor - 1e-9:
            return back * min(cap_back, max(floor, speed))
        # too late for the drive (something appeared inside the emergency distance): the
        # slowest command that is still safe, zero when the margin is already gone
        return direction * min(cap, speed)


__all__ = ["ADMIT_SCALES", "SafetyLayer"]
