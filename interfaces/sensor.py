"""The sensor description: what a frame's numbers mean and where the sensor sits.

One TOML file per sensor, shared by ``perception`` (which reads frames with it) and
``datasets`` (which writes it next to every sequence)::

    kind = "depth"            # "depth", "cloud" or "scan"
    depth_scale = 1000.0      # raw depth units per metre (TUM: 5000, Kinect/RealSense mm: 1000)
    min_range = 0.3           # metres; nearer returns are "no data"
    max_range = 5.0           # metres; farther returns are "no data"
    ground = "known"          # "known": trust the mount; "auto": estimate the floor plane

    [intrinsics]              # required for kind = "depth" (and organized clouds)
    width = 640
    height = 480
    fx = 525.0
    fy = 525.0
    cx = 319.5
    cy = 239.5

    [mount]                   # sensor body frame (x forward, y left, z up) in the robot base frame
    x = 0.10                  # metres
    y = 0.0
    z = 0.50
    roll = 0.0                # radians, intrinsic z-y'-x'' (yaw, then pitch, then roll)
    pitch = 0.20              # positive pitch tilts the sensor down towards the floor
    yaw = 0.0
    # or instead of roll/pitch/yaw: rotation = [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]

For a depth camera the optical frame (z forward, x right, y down) is fixed to the body
frame: ``x_body = z_opt``, ``y_body = -x_opt``, ``z_body = -y_opt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import tomli_w

from interfaces.errors import ValidationError
from interfaces.toml_files import read_toml
from interfaces.validation import check_integer, check_number

SensorKind = Literal["depth", "cloud", "scan"]
GroundMode = Literal["known", "auto"]

#: Rotation from the camera optical frame (z fwd, x right, y down) to the body frame.
OPTICAL2BODY: npt.NDArray[np.float64] = np.array(
    [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], dtype=np.float64
)


class SensorFileError(ValidationError):
    """A sensor description file is missing, unreadable, or has a bad field."""


#: Largest image side, pixels (today's depth cameras stop near 1,300 pixels).
MAX_IMAGE_SIDE = 16384
#: Focal lengths, pixels: 1 pixel is a field of view near 180 degrees at any size.
MIN_FOCAL, MAX_FOCAL = 1.0, 1.0e6
#: The widest field of view a pinhole description may have on either axis, degrees.
MAX_FIELD_OF_VIEW_DEG = 170.0
#: Farthest a sensor may sit from the robot's origin, metres.
MAX_MOUNT_OFFSET = 100.0
#: Largest range limit, metres (long-range lidars reach a few hundred).
MAX_RANGE = 1000.0
#: Raw depth units per metre: from a unit of a kilometre to one of a micrometre (real
#: sensors store millimetres, 1000, or fifths of one, 5000).
MIN_DEPTH_SCALE, MAX_DEPTH_SCALE = 1.0e-3, 1.0e6
#: Most beams a scan geometry may have.
MAX_BEAMS = 1_000_000


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole intrinsics, pixels; pixel centres at integer coordinates."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                message = f"Intrinsics.{name} must be an integer (pixels), got {value!r}"
                raise ValidationError(message)
            check_integer(f"Intrinsics.{name}", value, low=1, high=MAX_IMAGE_SIDE)
        for name in ("fx", "fy"):
            check_number(f"Intrinsics.{name}", getattr(self, name), low=MIN_FOCAL, high=MAX_FOCAL)
        # The principal point may lie off the image (perception checks that it fits the
        # frames it reads); here it must only be a pixel position of a real sensor.
        for name in ("cx", "cy"):
            check_number(f"Intrinsics.{name}", getattr(self, name), low=-MAX_FOCAL, high=MAX_FOCAL)
        limit = math.tan(math.radians(MAX_FIELD_OF_VIEW_DEG / 2.0))
        for focal, size in (("fx", self.width), ("fy", self.height)):
            half_extent = 0.5 * size / getattr(self, focal)
            if half_extent > limit:
                fov = 2.0 * math.degrees(math.atan(half_extent))
                message = (
                    f"Intrinsics.{focal} = {getattr(self, focal)!r} gives a field of view of "
                    f"{fov:.1f} degrees over {size} pixels; a pinhole description must stay "
                    f"within {MAX_FIELD_OF_VIEW_DEG:g} degrees"
                )
                raise ValidationError(message)

    @property
    def matrix(self) -> npt.NDArray[np.float64]:
        """(3, 3) float64 camera matrix K."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]],
            dtype=np.float64,
        )


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> npt.NDArray[np.float64]:
    """(3, 3) rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True, slots=True)
class Mount:
    """Pose of the sensor body frame in the robot base frame.

    ``rotation`` is a (3, 3) row-major tuple; built from roll/pitch/yaw by
    :meth:`from_rpy`, or given directly (then checked to be a proper rotation).
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    rotation: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):
            check_number(
                f"Mount.{name} (metres)",
                getattr(self, name),
                low=-MAX_MOUNT_OFFSET,
                high=MAX_MOUNT_OFFSET,
            )
        r = np.asarray(self.rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            message = f"Mount.rotation must be a finite 3x3 matrix, got {self.rotation!r}"
            raise ValidationError(message)
        orthogonality = float(np.abs(r @ r.T - np.eye(3)).max())
        determinant = float(np.linalg.det(r))
        if orthogonality > 1e-6 or abs(determinant - 1.0) > 1e-6:
            message = (
                "Mount.rotation is not a rotation matrix: "
                f"max |R R^T - I| = {orthogonality:.3g}, det R = {determinant:.6g} "
                "(expected 0 and 1)"
            )
            raise ValidationError(message)

    @classmethod
    def from_rpy(cls, x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> Mount:
        for name, angle in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
            check_number(f"Mount.{name} (radians)", angle, low=-4 * math.pi, high=4 * math.pi)
        r = rpy_to_matrix(roll, pitch, yaw)
        return cls(x, y, z, tuple(tuple(float(v) for v in row) for row in r))

    @property
    def rpy(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) radians of the rotation."""
        r = np.asarray(self.rotation)
        pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
        return roll, pitch, yaw

    def body2base(self) -> npt.NDArray[np.float64]:
        """(4, 4) float64 homogeneous transform, sensor body frame -> robot base frame."""
        t = np.eye(4)
        t[:3, :3] = np.asarray(self.rotation, dtype=np.float64)
        t[:3, 3] = (self.x, self.y, self.z)
        return t

    def optical2base(self) -> npt.NDArray[np.float64]:
        """(4, 4) float64 transform, camera optical frame -> robot base frame."""
        t = self.body2base()
        t[:3, :3] = t[:3, :3] @ OPTICAL2BODY
        return t


@dataclass(frozen=True, slots=True)
class ScanGeometry:
    """Fixed geometry of a 2-D range scanner (sensor_msgs/LaserScan fields)."""

    angle_min: float
    angle_increment: float
    n_beams: int

    def __post_init__(self) -> None:
        check_number("ScanGeometry.angle_min", self.angle_min, low=-2 * math.pi, high=2 * math.pi)
        step = check_number(
            "ScanGeometry.angle_increment", self.angle_increment, low=-math.pi, high=math.pi
        )
        if step == 0:
            message = "ScanGeometry.angle_increment must be non-zero, got 0"
            raise ValidationError(message)
        check_integer("ScanGeometry.n_beams", self.n_beams, low=1, high=MAX_BEAMS)


@dataclass(frozen=True, slots=True)
class SensorDescription:
    """What a sensor's frames mean and where the sensor sits on the robot.

    Attributes:
        kind: "depth" (image of z-depths), "cloud" (N x 3 or H x W x 3 points, metres,
            sensor frame) or "scan" (2-D ranges).
        intrinsics: pinhole intrinsics (depth images, organized clouds); None otherwise.
        depth_scale: raw depth units per metre for integer depth images (1000 for mm).
        min_range, max_range: metres; returns outside are treated as "no data".
        mount: the sensor pose on the robot, or None when unknown.
        ground: "known" trusts the mount's height for ground removal; "auto" estimates
            the floor plane from the data (required when ``mount`` is None).
        scan: fixed scan geometry for kind "scan" (optional; frames carry their own).
        name: free text (camera model, preset name).
    """

    kind: SensorKind
    intrinsics: Intrinsics | None = None
    depth_scale: float = 1000.0
    min_range: float = 0.1
    max_range: float = 10.0
    mount: Mount | None = None
    ground: GroundMode = "known"
    scan: ScanGeometry | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("depth", "cloud", "scan"):
            message = (
                f"SensorDescription.kind must be 'depth', 'cloud' or 'scan', got {self.kind!r}"
            )
            raise ValidationError(message)
        if self.kind == "depth" and self.intrinsics is None:
            message = "SensorDescription.intrinsics is required for kind 'depth'"
            raise ValidationError(message)
        check_number(
            "SensorDescription.depth_scale (raw units per metre)",
            self.depth_scale,
            low=MIN_DEPTH_SCALE,
            high=MAX_DEPTH_SCALE,
        )
        check_number("SensorDescription.min_range (m)", self.min_range, low=0.0, high=MAX_RANGE)
        check_number(
            "SensorDescription.max_range (m)",
            self.max_range,
            low=0.0,
            low_open=True,
            high=MAX_RANGE,
            allow_inf=True,
        )
        if not (self.max_range > self.min_range):
            message = (
                "SensorDescription.max_range must exceed min_range, got "
                f"min_range={self.min_range!r}, max_range={self.max_range!r}"
            )
            raise ValidationError(message)
        if self.ground not in ("known", "auto"):
            message = f"SensorDescription.ground must be 'known' or 'auto', got {self.ground!r}"
            raise ValidationError(message)
        if self.ground == "known" and self.mount is None:
            message = "SensorDescription: ground = 'known' needs a [mount]; use ground = 'auto'"
            raise ValidationError(message)

    # -- TOML -------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "sensor") -> SensorDescription:
        """Build from the TOML structure; ``where`` names the source in errors."""
        return _sensor_from_dict(data, where)

    @classmethod
    def load(cls, path: str | Path, ignore: tuple[str, ...] = ()) -> SensorDescription:
        """Read a sensor description TOML file.

        ``ignore`` names top-level tables another reader owns (the datasets' sensor presets
        carry a ``[noise]`` table for the renderer), dropped before validation.
        """
        p = Path(path)
        if not p.is_file():
            message = f"sensor description file not found: {str(p)!r}"
            raise FileNotFoundError(message)
        data = read_toml(p, SensorFileError)
        for key in ignore:
            data.pop(key, None)
        return _sensor_from_dict(data, str(p))

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure (round-trips through :meth:`from_dict`)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "depth_scale": float(self.depth_scale),
            "min_range": float(self.min_range),
            "max_range": float(self.max_range),
            "ground": self.ground,
        }
        if self.name:
            out["name"] = self.name
        if self.intrinsics is not None:
            i = self.intrinsics
            out["intrinsics"] = {
                "width": i.width,
                "height": i.height,
                "fx": float(i.fx),
                "fy": float(i.fy),
                "cx": float(i.cx),
                "cy": float(i.cy),
            }
        if self.mount is not None:
            m = self.mount
            out["mount"] = {
                "x": float(m.x),
                "y": float(m.y),
                "z": float(m.z),
                "rotation": [list(row) for row in m.rotation],
            }
        if self.scan is not None:
            out["scan"] = {
                "angle_min": float(self.scan.angle_min),
                "angle_increment": float(self.scan.angle_increment),
                "n_beams": int(self.scan.n_beams),
            }
        return out

    def to_toml(self) -> str:
        """Serialise as TOML text (``tomli-w``: scalars first, then one table each)."""
        return tomli_w.dumps(self.to_dict())

    def save(self, path: str | Path) -> None:
        """Write the TOML file atomically (temporary file, then rename)."""
        p = Path(path)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(self.to_toml(), encoding="utf-8")
        tmp.replace(p)


_TOP_FIELDS = {
    "kind",
    "intrinsics",
    "depth_scale",
    "min_range",
    "max_range",
    "mount",
    "ground",
    "scan",
    "name",
}


def _number(where: str, table: dict[str, Any], key: str, default: float | None = None) -> float:
    if key not in table:
        if default is None:
            message = f"{where}: missing field {key!r} (a number)"
            raise SensorFileError(message)
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        message = f"{where}: field {key!r} must be a number, got {value!r}"
        raise SensorFileError(message)
    return float(value)


def _sensor_from_dict(data: dict[str, Any], where: str) -> SensorDescription:
    unknown = set(data) - _TOP_FIELDS
    if unknown:
        message = f"{where}: unknown field(s) {sorted(unknown)!r}; expected some of {sorted(_TOP_FIELDS)!r}"
        raise SensorFileError(message)
    if "kind" not in data:
        message = f"{where}: missing field 'kind' ('depth', 'cloud' or 'scan')"
        raise SensorFileError(message)
    try:
        intrinsics = None
        if "intrinsics" in data:
            t = data["intrinsics"]
            if not isinstance(t, dict):
                message = f"{where}: [intrinsics] must be a table, got {t!r}"
                raise SensorFileError(message)
            w = f"{where} [intrinsics]"
            allowed = {"width", "height", "fx", "fy", "cx", "cy"}
            extra = set(t) - allowed
            if extra:
                message = (
                    f"{w}: unknown field(s) {sorted(extra)!r}; expected some of {sorted(allowed)!r}"
                )
                raise SensorFileError(message)
            for key in ("width", "height"):
                if key not in t:
                    message = f"{w}: missing field {key!r} (an integer, pixels)"
                    raise SensorFileError(message)
                if isinstance(t[key], bool) or not isinstance(t[key], int):
                    message = f"{w}: field {key!r} must be an integer, got {t[key]!r}"
                    raise SensorFileError(message)
            try:
                intrinsics = Intrinsics(
                    width=t["width"],
                    height=t["height"],
                    fx=_number(w, t, "fx"),
                    fy=_number(w, t, "fy"),
                    cx=_number(w, t, "cx"),
                    cy=_number(w, t, "cy"),
                )
            except SensorFileError:
                raise
            except ValidationError as exc:
                message = f"{w}: {exc}"
                raise SensorFileError(message) from exc
        mount = None
        if "mount" in data:
            t = data["mount"]
            if not isinstance(t, dict):
                message = f"{where}: [mount] must be a table, got {t!r}"
                raise SensorFileError(message)
            w = f"{where} [mount]"
            allowed = {"x", "y", "z", "roll", "pitch", "yaw", "rotation"}
            extra = set(t) - allowed
            if extra:
                message = (
                    f"{w}: unknown field(s) {sorted(extra)!r}; expected some of {sorted(allowed)!r}"
                )
                raise SensorFileError(message)
            xyz = (_number(w, t, "x", 0.0), _number(w, t, "y", 0.0), _number(w, t, "z", 0.0))
            if "rotation" in t:
                if {"roll", "pitch", "yaw"} & set(t):
                    message = f"{w}: give either 'rotation' or roll/pitch/yaw, not both"
                    raise SensorFileError(message)
                rot = t["rotation"]
                try:
                    arr = np.asarray(rot, dtype=np.float64)
                except (TypeError, ValueError) as exc:
                    message = f"{w}: 'rotation' must be a 3x3 array of numbers, got {rot!r}"
                    raise SensorFileError(message) from exc
                if arr.shape != (3, 3):
                    message = f"{w}: 'rotation' must be 3x3, got shape {arr.shape}"
                    raise SensorFileError(message)
                mount = Mount(*xyz, rotation=tuple(tuple(float(v) for v in row) for row in arr))
            else:
                mount = Mount.from_rpy(
                    *xyz,
                    _number(w, t, "roll", 0.0),
                    _number(w, t, "pitch", 0.0),
                    _number(w, t, "yaw", 0.0),
                )
        scan = None
        if "scan" in data:
            t = data["scan"]
            w = f"{where} [scan]"
            if not isinstance(t, dict):
                message = f"{where}: [scan] must be a table, got {t!r}"
                raise SensorFileError(message)
            n = t.get("n_beams")
            if isinstance(n, bool) or not isinstance(n, int):
                message = f"{w}: field 'n_beams' must be an integer, got {n!r}"
                raise SensorFileError(message)
            scan = ScanGeometry(_number(w, t, "angle_min"), _number(w, t, "angle_increment"), n)
        ground = data.get("ground", "known" if mount is not None else "auto")
        name = data.get("name", "")
        if not isinstance(name, str):
            message = f"{where}: field 'name' must be a string, got {name!r}"
            raise SensorFileError(message)
        return SensorDescription(
            kind=data["kind"],
            intrinsics=intrinsics,
            depth_scale=_number(where, data, "depth_scale", 1000.0),
            min_range=_number(where, data, "min_range", 0.1),
            max_range=_number(where, data, "max_range", 10.0),
            mount=mount,
            ground=ground,
            scan=scan,
            name=name,
        )
    except SensorFileError:
        raise
    except ValidationError as exc:
        message = f"{where}: {exc}"
        raise SensorFileError(message) from exc


__all__ = [
    "OPTICAL2BODY",
    "Intrinsics",
    "Mount",
    "ScanGeometry",
    "SensorDescription",
    "SensorFileError",
    "rpy_to_matrix",
]
