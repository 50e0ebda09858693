"""Robot profiles: footprint, limits and the safety layer's settings, from one TOML file.

Profile file (TOML; every number SI, angles where named)::

    name = "wheelchair"
    description = "mid-size powered wheelchair, rear-wheel drive"
    reference_radius = 0.17       # m: the presets' walls q_i act at q_i - 0.17 m from the boundary

    [footprint]
    shape = "rectangle"           # or "circle" with radius = ...
    length = 1.10                 # m, along x (forward)
    width = 0.66                  # m, along y
    rotation_centre = [-0.25, 0.0]  # m, from the footprint's centre: the drive axle

    [limits]
    max_speed = 1.5               # m/s, operator commands are clipped to it
    max_angular_speed = 1.5       # rad/s, the drive's yaw rate limit
    comfort_acceleration = 1.0    # m/s^2, outside emergencies
    comfort_jerk = 2.0            # m/s^3, outside emergencies
    emergency_deceleration = 2.0  # m/s^2, what the drive delivers when braking hard
    angular_deceleration = 2.0    # rad/s^2, stopping a turn

    [drive]                       # how the drive follows its command (interfaces.drive)
    max_acceleration = 1.5        # m/s^2, (0, 20], at least comfort_acceleration
    yaw_acceleration = 3.0        # rad/s^2, (0, 100], at least angular_deceleration
    response_time = 0.2           # s, [0, 2]: first-order time constant of the response
    # the drive's hardest braking is limits.emergency_deceleration

    [safety]
    enabled = true                # false: the layer passes the model's velocity through
    yield = false                 # true: the paper's evasive motion, into seen space only
    latency_budget = 0.15         # s: the reaction time assumed at least (frame age + period)
    stop_margin = 0.05            # m: the robot stops this far from what it sees
    field_of_view_deg = 87.0      # the forward camera's view when seen space is unknown

Shipped profiles (``profile_names()``): ``create2``, ``wheelchair``, ``paper`` (the paper's
point mass: the layer off, no limits; ``inf`` is TOML's infinity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from avoidance.footprint import Footprint, FootprintError
from avoidance.safety.errors import ProfileError
from interfaces.drive import DriveLimits
from interfaces.errors import ValidationError
from interfaces.toml_files import read_toml
from interfaces.validation import check_number

PROFILES_DIR = Path(__file__).resolve().parent.parent / "profiles"

FloatArray = npt.NDArray[np.float64]

_TOP = {"name", "description", "reference_radius", "footprint", "limits", "drive", "safety"}
_DRIVE = {"max_acceleration", "yaw_acceleration", "response_time"}
#: The response time assumed when a profile file has no [drive] table (s): a powered
#: chair's, the slowest of the drives WallGuard ships.
DEFAULT_RESPONSE_TIME = 0.2
_FOOTPRINT = {"shape", "radius", "length", "width", "rotation_centre"}
_LIMITS = {
    "max_speed",
    "max_angular_speed",
    "comfort_acceleration",
    "comfort_jerk",
    "emergency_deceleration",
    "angular_deceleration",
}
_SAFETY = {"enabled", "yield", "latency_budget", "stop_margin", "field_of_view_deg"}


@dataclass(frozen=True, slots=True)
class Limits:
    """What the robot may do, SI units; ``inf`` means no limit (only with the layer off).

    Attributes:
        max_speed: m/s, (0, 5] (ISO 7176-6 allows a chair at most 4.2 m/s).
        max_angular_speed: rad/s, (0, 10].
        comfort_acceleration: m/s^2, (0, 10]: the output's acceleration outside emergencies.
        comfort_jerk: m/s^3, (0, 100]: the output's jerk outside emergencies.
        emergency_deceleration: m/s^2, (0, 10] and >= comfort_acceleration: braking the
            drive can deliver; used only when something is closer than a comfortable stop.
        angular_deceleration: rad/s^2, (0, 50]: stopping a turn.
    """

    max_speed: float
    max_angular_speed: float
    comfort_acceleration: float
    comfort_jerk: float
    emergency_deceleration: float
    angular_deceleration: float

    def __post_init__(self) -> None:
        ranges = {
            "max_speed": 5.0,
            "max_angular_speed": 10.0,
            "comfort_acceleration": 10.0,
            "comfort_jerk": 100.0,
            "emergency_deceleration": 10.0,
            "angular_deceleration": 50.0,
        }
        for name, high in ranges.items():
            value = getattr(self, name)
            if value == math.inf:
                continue
            checked = check_number(
                f"limits.{name}", value, low=0.0, low_open=True, high=high, error=ProfileError
            )
            object.__setattr__(self, name, checked)
        if self.emergency_deceleration < self.comfort_acceleration:
            message = (
                "limits.emergency_deceleration must be >= limits.comfort_acceleration "
                f"(emergency braking is the harder one), got {self.emergency_deceleration!r} "
                f"< {self.comfort_acceleration!r}"
            )
            raise ProfileError(message)

    @property
    def finite(self) -> bool:
        """Whether every limit is a number (the safety layer needs them all)."""
        return all(
            math.isfinite(getattr(self, name))
            for name in (
                "max_speed",
                "max_angular_speed",
                "comfort_acceleration",
                "comfort_jerk",
                "emergency_deceleration",
                "angular_deceleration",
            )
        )


@dataclass(frozen=True, slots=True)
class Drive:
    """How the robot's drive follows its command (the ``[drive]`` table).

    Attributes:
        max_acceleration: m/s^2, (0, 20] and >= the comfort acceleration (inf: ideal).
        yaw_acceleration: rad/s^2, (0, 100] and >= the angular deceleration (inf: ideal).
        response_time: seconds, [0, 2]: the first-order time constant (about 0.2 s for a
            powered chair; 0: the drive follows at once).
    """

    max_acceleration: float = math.inf
    yaw_acceleration: float = math.inf
    response_time: float = DEFAULT_RESPONSE_TIME


@dataclass(frozen=True, slots=True)
class SafetySettings:
    """The safety layer's switches and margins.

    Attributes:
        enabled: False passes the model's velocity through untouched (the paper).
        yield_: the paper's evasive motion (moving with no command, or against it) is
            allowed, into seen space only (TOML key ``yield``).
        latency_budget: seconds, [0, 2]: the reaction time the braking rule assumes at
            least; a request that reports more uses its own.
        stop_margin: metres, [0, 1]: the gap left at a stop.
        field_of_view: radians, (0, 2 pi]: the forward camera's horizontal view, centred on
            the heading, used when a request does not say what the sensors see.
    """

    enabled: bool = True
    yield_: bool = False
    latency_budget: float = 0.1
    stop_margin: float = 0.05
    field_of_view: float = math.radians(87.0)

    def __post_init__(self) -> None:
        for name in ("enabled", "yield_"):
            if not isinstance(getattr(self, name), bool):
                key = name.rstrip("_")
                message = f"safety.{key} must be true or false, got {getattr(self, name)!r}"
                raise ProfileError(message)
        latency = check_number(
            "safety.latency_budget (s)", self.latency_budget, low=0.0, high=2.0, error=ProfileError
        )
        margin = check_number(
            "safety.stop_margin (m)", self.stop_margin, low=0.0, high=1.0, error=ProfileError
        )
        fov = check_number(
            "safety.field_of_view (rad)",
            self.field_of_view,
            low=0.0,
            low_open=True,
            high=2 * math.pi,
            error=ProfileError,
        )
        object.__setattr__(self, "latency_budget", latency)
        object.__setattr__(self, "stop_margin", margin)
        object.__setattr__(self, "field_of_view", fov)


@dataclass(frozen=True, slots=True)
class RobotProfile:
    """One robot: footprint, limits, safety settings.

    Attributes:
        name: the profile's name (file stem unless the file says).
        footprint: the robot's outline about its rotation centre.
        reference_radius: r_ref, metres, [0, 2]: the impedance presets' walls q_i are
            measured from a circle of this radius, so wall i acts at q_i - r_ref from the
            footprint's boundary (see :func:`avoidance.footprint.model_points`).
        limits: speed, comfort and braking limits.
        safety: the layer's settings.
        description: free text.
        source: the file it was read from ("" when built in code).
    """

    name: str
    footprint: Footprint
    limits: Limits
    safety: SafetySettings = field(default_factory=SafetySettings)
    reference_radius: float = 0.17
    description: str = ""
    source: str = ""
    drive_table: Drive | None = None

    def __post_init__(self) -> None:
        r = check_number(
            "reference_radius (m)", self.reference_radius, low=0.0, high=2.0, error=ProfileError
        )
        object.__setattr__(self, "reference_radius", r)
        if self.safety.enabled and not self.limits.finite:
            message = (
                "the safety layer needs finite limits: set every [limits] value or "
                "safety.enabled = false"
            )
            raise ProfileError(message)
        table = self.drive_table
        if table is not None:
            lim = self.limits
            if table.max_acceleration < lim.comfort_acceleration:
                message = (
                    "drive.max_acceleration must be >= limits.comfort_acceleration (the drive "
                    f"must deliver the comfortable output), got {table.max_acceleration!r} "
                    f"< {lim.comfort_acceleration!r}"
                )
                raise ProfileError(message)
            if table.yaw_acceleration < lim.angular_deceleration:
                message = (
                    "drive.yaw_acceleration must be >= limits.angular_deceleration, got "
                    f"{table.yaw_acceleration!r} < {lim.angular_deceleration!r}"
                )
                raise ProfileError(message)
        try:
            self.drive  # noqa: B018 - the drive's own ranges, checked once here
        except ValidationError as exc:
            message = f"[drive] {exc}"
            raise ProfileError(message) from exc

    @property
    def drive(self) -> DriveLimits:
        """The drive's response (:mod:`interfaces.drive`): the ``[drive]`` table, its
        hardest braking the emergency deceleration. Without a table: accelerating and
        turning as hard as it brakes, with :data:`DEFAULT_RESPONSE_TIME` of lag (an ideal
        drive for a profile with no limits, the ``paper`` one)."""
        lim = self.limits
        table = self.drive_table
        if table is None:
            if not lim.finite:
                return DriveLimits()
            table = Drive(
                max_acceleration=max(lim.emergency_deceleration, lim.comfort_acceleration),
                yaw_acceleration=lim.angular_deceleration,
            )
        return DriveLimits(
            max_acceleration=table.max_acceleration,
            max_deceleration=lim.emergency_deceleration,
            max_yaw_acceleration=table.yaw_acceleration,
            response_time=table.response_time,
        )

    def clip_command(self, velocity: npt.ArrayLike) -> FloatArray:
        """(2,) m/s: ``velocity`` with its speed cut to ``limits.max_speed`` (direction kept);
        a non-finite command is no command (zero)."""
        v = np.asarray(velocity, dtype=np.float64).reshape(2).copy()
        if not np.all(np.isfinite(v)):
            return np.zeros(2)
        speed = float(np.hypot(*v))
        if speed > self.limits.max_speed:
            v *= self.limits.max_speed / speed
        return v

    def to_dict(self) -> dict[str, Any]:
        """The profile file's structure (round-trips through :func:`profile_from_dict`)."""
        lim = self.limits
        drive = self.drive_table
        return {
            "name": self.name,
            "description": self.description,
            "reference_radius": self.reference_radius,
            "footprint": self.footprint.to_dict(),
            "limits": {name: getattr(lim, name) for name in sorted(_LIMITS)},
            **(
                {}
                if drive is None
                else {"drive": {name: getattr(drive, name) for name in sorted(_DRIVE)}}
            ),
            "safety": {
                "enabled": self.safety.enabled,
                "yield": self.safety.yield_,
                "latency_budget": self.safety.latency_budget,
                "stop_margin": self.safety.stop_margin,
                "field_of_view_deg": math.degrees(self.safety.field_of_view),
            },
        }


def _table(data: dict[str, Any], key: str, allowed: set[str], where: str) -> dict[str, Any]:
    table = data.get(key, {})
    if not isinstance(table, dict):
        message = f"{where}: [{key}] must be a table, got {table!r}"
        raise ProfileError(message)
    unknown = set(table) - allowed
    if unknown:
        message = (
            f"{where}: [{key}] has unknown field(s) {sorted(unknown)!r}; "
            f"expected some of {sorted(allowed)!r}"
        )
        raise ProfileError(message)
    return table


def profile_from_dict(data: dict[str, Any], where: str = "profile") -> RobotProfile:
    """Validate a profile file's structure; ``where`` names the source in every error."""
    unknown = set(data) - _TOP
    if unknown:
        message = (
            f"{where}: unknown field(s) {sorted(unknown)!r}; expected some of {sorted(_TOP)!r}"
        )
        raise ProfileError(message)
    fp = _table(data, "footprint", _FOOTPRINT, where)
    limits = _table(data, "limits", _LIMITS, where)
    safety = _table(data, "safety", _SAFETY, where)
    drive = _table(data, "drive", _DRIVE, where) if "drive" in data else None
    missing = sorted(_LIMITS - set(limits))
    if missing:
        message = f"{where}: [limits] is missing {missing!r} (use inf with the layer off)"
        raise ProfileError(message)
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            message = f"{where}: field {key!r} must be a string, got {data[key]!r}"
            raise ProfileError(message)
    try:
        shape = fp.get("shape")
        if shape not in ("circle", "rectangle"):
            message = f"[footprint] shape must be 'circle' or 'rectangle', got {shape!r}"
            raise ProfileError(message)
        needed = ("radius",) if shape == "circle" else ("length", "width")
        absent = [k for k in needed if k not in fp]
        if absent:
            message = f"[footprint] a {shape} needs {absent!r} (metres)"
            raise ProfileError(message)
        footprint = Footprint(
            shape=shape,
            radius=fp.get("radius", 0.0),
            length=fp.get("length", 0.0),
            width=fp.get("width", 0.0),
            rotation_centre=tuple(fp.get("rotation_centre", (0.0, 0.0))),  # type: ignore[arg-type]
        )
        fov_deg = check_number(
            "safety.field_of_view_deg",
            safety.get("field_of_view_deg", 87.0),
            low=0.0,
            low_open=True,
            high=360.0,
            error=ProfileError,
        )
        settings = SafetySettings(
            enabled=safety.get("enabled", True),
            yield_=safety.get("yield", False),
            latency_budget=safety.get("latency_budget", 0.1),
            stop_margin=safety.get("stop_margin", 0.05),
            field_of_view=math.radians(fov_deg),
        )
        drive_table = None
        if drive is not None:
            values = {}
            for key, high, low_open in (
                ("max_acceleration", 20.0, True),
                ("yaw_acceleration", 100.0, True),
                ("response_time", 2.0, False),
            ):
                if key not in drive:
                    message = f"[drive] is missing {key!r}; expected {sorted(_DRIVE)!r}"
                    raise ProfileError(message)
                values[key] = check_number(
                    f"[drive] {key}",
                    drive[key],
                    low=0.0,
                    low_open=low_open,
                    high=high,
                    allow_inf=key != "response_time",
                    error=ProfileError,
                )
            drive_table = Drive(**values)
        return RobotProfile(
            drive_table=drive_table,
            name=data.get("name", ""),
            description=data.get("description", ""),
            footprint=footprint,
            limits=Limits(**limits),
            safety=settings,
            reference_radius=data.get("reference_radius", 0.17),
            source="" if where == "profile" else where,
        )
    except (ProfileError, FootprintError) as exc:
        message = f"{where}: {exc}"
        raise ProfileError(message) from exc


def load_profile(name_or_path: str | Path) -> RobotProfile:
    """A shipped profile by name (``create2``, ``wheelchair``, ``paper``) or a TOML file."""
    text = str(name_or_path)
    if text in profile_names():
        path = PROFILES_DIR / f"{text}.toml"
    else:
        path = Path(text)
        if path.suffix != ".toml" and not path.exists():
            message = f"{text!r} is neither a robot profile ({profile_names()}) nor a .toml file"
            raise ProfileError(message)
        if not path.is_file():
            message = f"robot profile file not found: {text!r}"
            raise FileNotFoundError(message)
    data = read_toml(path, ProfileError)
    profile = profile_from_dict(data, where=str(path))
    if not profile.name:
        profile = replace(profile, name=path.stem)
    return profile


def profile_names() -> list[str]:
    """The shipped profiles."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))


__all__ = [
    "DEFAULT_RESPONSE_TIME",
    "PROFILES_DIR",
    "Drive",
    "Limits",
    "RobotProfile",
    "SafetySettings",
    "load_profile",
    "profile_from_dict",
    "profile_names",
]
