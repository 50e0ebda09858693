"""Parameters of the perception pipeline: frozen, validated, loadable from TOML.

Parameter file (TOML; every field optional, defaults shown)::

    voxel_size = 0.05          # m, side of the ground-plane grid cells (voxel columns)
    min_height = 0.05          # m above the floor: lower points are floor
    max_height = 2.0           # m above the floor: higher points are overhead, ignored
    stride = 1                 # use every stride-th pixel of a depth image, in both directions
    min_cell_points = 2        # a cell needs this many points to count (depth and cloud input)
    min_cluster_points = 10    # a cluster needs this many points (depth and cloud input)
    min_cluster_cells = 1      # ... and this many cells
    scan_min_cluster_points = 3  # a cluster of a 2-D scan needs this many returns
    connectivity = 8           # cells touching at corners (8) or only at sides (4) connect
    max_grid_cells = 4000000   # refuse grids larger than this (voxel too small for the range)
    threads = 1                # threads for the depth passes (0: one per core; 1 is the most predictable)

    [ground]                   # ground = "auto": floor-plane estimation
    inlier_distance = 0.02     # m, a sample this close to the plane is floor
    iterations = 100           # RANSAC hypotheses per estimation
    samples = 4096             # pixels (or points) sampled per frame for the floor
    min_inliers = 100          # floor samples needed to accept (and to keep) a plane
    max_tilt = 0.26            # rad, floor normal vs. the stated mount's up axis
    max_tilt_unmounted = 1.05  # rad, floor normal vs. the camera's up axis when there is no mount
    max_offset = 0.3           # m, floor height vs. the stated mount's base origin
    min_sensor_height = 0.05   # m, the sensor is at least this far above the floor...
    max_sensor_height = 3.0    # m, ... and at most this far (no mount)
    below_distance = 0.1       # m; a plane with more than max_below_fraction of the samples
    max_below_fraction = 0.05  #     farther than this below it is not the floor (a table top)
    drift_angle = 0.0175       # rad; the kept plane is re-estimated when a refit on this
    drift_offset = 0.02        # m    frame's floor differs by more than these
    keep_fraction = 0.5        # ... or when its inliers fall below this share of those at estimation
    seed = 0                   # RANSAC random seed (reproducible runs)

    [tracking]
    confirm_frames = 3         # a track is reported after this many hits
    max_misses = 3             # a confirmed track is dropped after this many missed frames
    gate = 0.5                 # m, the farthest a detection may be from a track's prediction
    accel_sigma = 2.0          # m/s^2, white-noise acceleration of the constant-velocity model
    measurement_sigma = 0.05   # m, standard deviation of a cluster's centroid
    initial_velocity_sigma = 1.0  # m/s, velocity uncertainty of a new track
    max_dt = 1.0               # s; a longer gap between frames restarts all tracks
    memory_s = 3.0             # s, a confirmed track out of the sensor's view is kept this long (0: off)
    memory_decay_s = 0.5       # s, time constant of a remembered track's velocity decay to zero

    [dropoffs]                 # steps down, curbs, stair openings (perception.dropoffs)
    enabled = true
    min_drop = 0.05            # m: a return this far below the floor is the lower level
    max_range = 3.0            # m from the robot centre: the near field searched
    max_incidence = 1.22       # rad: a ray returning nothing counts only if it meets the floor this steeply
    stride = 0                 # pixel stride (0: about 160 columns sampled)
    block = 4                  # samples per side of the image blocks judged together
    min_cell_points = 4        # evidence samples per drop-off block
    min_fraction = 0.6         # share of a block's samples that must be evidence
    min_cluster_points = 16    # evidence samples per drop-off
    min_extent = 0.08          # m, a drop-off spans at least this in x or y
    max_walk = 2               # unknown samples crossed when bounding the edge towards the robot
    no_return = false          # a steep ray returning nothing is evidence too (off: real cameras have holes)

    [hazards]                  # unconfirmed detections that may brake (perception.hazards)
    enabled = true
    min_points = 40            # points a detection needs
    min_extent = 0.05          # m, its largest side
    min_cell_density = 3.0     # mean points per ground-plane cell
    max_range = 5.0            # m from the robot centre
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from interfaces.toml_files import read_toml
from interfaces.validation import check_integer, check_number
from perception.dropoffs import DropoffParams
from perception.errors import ParameterError
from perception.hazards import HazardParams

Connectivity = Literal[4, 8]


def _check_number(where: str, name: str, value: object, **bounds: Any) -> None:
    check_number(f"{where}.{name}", value, error=ParameterError, **bounds)


def _check_int(where: str, name: str, value: object, *, low: int, high: int | None = None) -> None:
    check_integer(
        f"{where}.{name}", value, low=low, high=high, allow_float=False, error=ParameterError
    )


@dataclass(frozen=True, slots=True)
class GroundParams:
    """Floor-plane estimation for ``ground = "auto"`` (see the module docstring)."""

    inlier_distance: float = 0.02
    iterations: int = 100
    samples: int = 4096
    min_inliers: int = 100
    max_tilt: float = 0.26
    max_tilt_unmounted: float = 1.05
    max_offset: float = 0.3
    min_sensor_height: float = 0.05
    max_sensor_height: float = 3.0
    below_distance: float = 0.1
    max_below_fraction: float = 0.05
    drift_angle: float = 0.0175
    drift_offset: float = 0.02
    keep_fraction: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        w = "GroundParams"
        _check_number(w, "inlier_distance", self.inlier_distance, low=0.0, low_open=True)
        _check_int(w, "iterations", self.iterations, low=1, high=100_000)
        _check_int(w, "samples", self.samples, low=16, high=10_000_000)
        _check_int(w, "min_inliers", self.min_inliers, low=3)
        _check_number(w, "max_tilt", self.max_tilt, low=0.0, low_open=True, high=math.pi / 2)
        _check_number(
            w,
            "max_tilt_unmounted",
            self.max_tilt_unmounted,
            low=0.0,
            low_open=True,
            high=math.pi / 2,
        )
        _check_number(w, "max_offset", self.max_offset, low=0.0, low_open=True)
        _check_number(w, "min_sensor_height", self.min_sensor_height, low=0.0)
        _check_number(w, "max_sensor_height", self.max_sensor_height, low=0.0, low_open=True)
        if self.max_sensor_height <= self.min_sensor_height:
            message = (
                f"{w}.max_sensor_height must exceed min_sensor_height, got "
                f"{self.max_sensor_height!r} <= {self.min_sensor_height!r}"
            )
            raise ParameterError(message)
        _check_number(w, "below_distance", self.below_distance, low=0.0, low_open=True)
        _check_number(w, "max_below_fraction", self.max_below_fraction, low=0.0, high=1.0)
        _check_number(w, "drift_angle", self.drift_angle, low=0.0, low_open=True)
        _check_number(w, "drift_offset", self.drift_offset, low=0.0, low_open=True)
        _check_number(w, "keep_fraction", self.keep_fraction, low=0.0, high=1.0)
        _check_int(w, "seed", self.seed, low=0)


@dataclass(frozen=True, slots=True)
class TrackingParams:
    """Data association and the constant-velocity Kalman filter (see the module docstring)."""

    confirm_frames: int = 3
    max_misses: int = 3
    gate: float = 0.5
    accel_sigma: float = 2.0
    measurement_sigma: float = 0.05
    initial_velocity_sigma: float = 1.0
    max_dt: float = 1.0
    memory_s: float = 3.0
    memory_decay_s: float = 0.5

    def __post_init__(self) -> None:
        w = "TrackingParams"
        _check_int(w, "confirm_frames", self.confirm_frames, low=1)
        _check_int(w, "max_misses", self.max_misses, low=0)
        _check_number(w, "gate", self.gate, low=0.0, low_open=True)
        _check_number(w, "accel_sigma", self.accel_sigma, low=0.0, low_open=True)
        _check_number(w, "measurement_sigma", self.measurement_sigma, low=0.0, low_open=True)
        _check_number(
            w, "initial_velocity_sigma", self.initial_velocity_sigma, low=0.0, low_open=True
        )
        _check_number(w, "max_dt", self.max_dt, low=0.0, low_open=True)
        _check_number(w, "memory_s", self.memory_s, low=0.0)
        _check_number(w, "memory_decay_s", self.memory_decay_s, low=0.0, low_open=True)


@dataclass(frozen=True, slots=True)
class PerceptionParams:
    """Everything the pipeline needs besides the sensor description.

    Lengths in metres. Obstacle points are those between ``min_height`` and ``max_height``
    above the floor; they are binned into square cells of ``voxel_size`` in the ground
    plane (voxel columns spanning the height band), cells with fewer than
    ``min_cell_points`` points are dropped as noise, and connected cells form clusters.
    """

    voxel_size: float = 0.05
    min_height: float = 0.05
    max_height: float = 2.0
    stride: int = 1
    min_cell_points: int = 2
    min_cluster_points: int = 10
    min_cluster_cells: int = 1
    scan_min_cluster_points: int = 3
    connectivity: Connectivity = 8
    max_grid_cells: int = 4_000_000
    threads: int = 1
    ground: GroundParams = field(default_factory=GroundParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    dropoffs: DropoffParams = field(default_factory=DropoffParams)
    hazards: HazardParams = field(default_factory=HazardParams)

    def __post_init__(self) -> None:
        w = "PerceptionParams"
        _check_number(w, "voxel_size", self.voxel_size, low=0.001, high=2.0)
        _check_number(w, "min_height", self.min_height, low=0.0)
        _check_number(w, "max_height", self.max_height, low=0.0, low_open=True)
        if self.max_height <= self.min_height:
            message = (
                f"{w}.max_height must exceed min_height, got max_height={self.max_height!r}, "
                f"min_height={self.min_height!r}"
            )
            raise ParameterError(message)
        _check_int(w, "stride", self.stride, low=1, high=64)
        _check_int(w, "min_cell_points", self.min_cell_points, low=1)
        _check_int(w, "min_cluster_points", self.min_cluster_points, low=1)
        _check_int(w, "min_cluster_cells", self.min_cluster_cells, low=1)
        _check_int(w, "scan_min_cluster_points", self.scan_min_cluster_points, low=1)
        if self.connectivity not in (4, 8) or isinstance(self.connectivity, bool):
            message = f"{w}.connectivity must be 4 or 8, got {self.connectivity!r}"
            raise ParameterError(message)
        _check_int(w, "max_grid_cells", self.max_grid_cells, low=1)
        _check_int(w, "threads", self.threads, low=0, high=256)
        if not isinstance(self.ground, GroundParams):
            message = f"{w}.ground must be a GroundParams, got {type(self.ground).__name__}"
            raise ParameterError(message)
        if not isinstance(self.tracking, TrackingParams):
            message = f"{w}.tracking must be a TrackingParams, got {type(self.tracking).__name__}"
            raise ParameterError(message)
        for name, kind in (("dropoffs", DropoffParams), ("hazards", HazardParams)):
            if not isinstance(getattr(self, name), kind):
                got = type(getattr(self, name)).__name__
                message = f"{w}.{name} must be a {kind.__name__}, got {got}"
                raise ParameterError(message)

    # -- TOML -------------------------------------------------------------------------

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], where: str = "perception parameters"
    ) -> PerceptionParams:
        """Build from the TOML structure; errors name ``where`` and the field."""
        if not isinstance(data, dict):
            message = f"{where}: expected a table, got {data!r}"
            raise ParameterError(message)
        top = {f.name for f in fields(cls)}
        unknown = set(data) - top
        if unknown:
            message = (
                f"{where}: unknown field(s) {sorted(unknown)!r}; expected some of {sorted(top)!r}"
            )
            raise ParameterError(message)
        tables: tuple[tuple[str, Any], ...] = (
            ("ground", GroundParams),
            ("tracking", TrackingParams),
            ("dropoffs", DropoffParams),
            ("hazards", HazardParams),
        )
        kwargs: dict[str, Any] = {k: v for k, v in data.items() if k not in dict(tables)}
        for key, sub in tables:
            if key in data:
                table = data[key]
                if not isinstance(table, dict):
                    message = f"{where}: [{key}] must be a table, got {table!r}"
                    raise ParameterError(message)
                names = {f.name for f in fields(sub)}
                extra = set(table) - names
                if extra:
                    message = (
                        f"{where} [{key}]: unknown field(s) {sorted(extra)!r}; "
                        f"expected some of {sorted(names)!r}"
                    )
                    raise ParameterError(message)
                try:
                    kwargs[key] = sub(**table)
                except ParameterError as exc:
                    message = f"{where} [{key}]: {exc}"
                    raise ParameterError(message) from exc
        try:
            return cls(**kwargs)
        except ParameterError as exc:
            message = f"{where}: {exc}"
            raise ParameterError(message) from exc

    @classmethod
    def load(cls, path: str | Path) -> PerceptionParams:
        """Read a parameter TOML file."""
        p = Path(path)
        if not p.is_file():
            message = f"perception parameter file not found: {str(p)!r}"
            raise FileNotFoundError(message)
        data = read_toml(p, ParameterError)
        return cls.from_dict(data, str(p))

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure (round-trips through :meth:`from_dict`)."""
        out: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("ground", "tracking", "dropoffs", "hazards")
        }
        for name in ("ground", "tracking", "dropoffs", "hazards"):
            table = getattr(self, name)
            out[name] = {f.name: getattr(table, f.name) for f in fields(table)}
        return out
