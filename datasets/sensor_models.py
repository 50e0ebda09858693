"""Sensor models: what a real depth camera or laser scanner does to an exact render.

A :class:`DepthNoise` turns an exact z-depth image into a sensor-like one, in this
order (the Redwood / simkinect recipe, ``../shared/reference/perception.md`` section 3):

1. lateral jitter: each pixel takes the depth of a neighbour displaced by
   N(0, ``lateral_sigma``) pixels (rounded to the nearest pixel);
2. axial noise growing with the square of the distance,
   ``sigma_z(z) = sigma0 + sigma2 * (z - z_ref)**2`` metres (Kinect v1, Nguyen 2012:
   sigma0 = 1.2 mm, sigma2 = 1.9 mm/m^2, z_ref = 0.4 m; a stereo camera:
   sigma0 = 0, sigma2 = subpixel / (f * B), z_ref = 0);
3. disparity quantisation: ``d = f*B / z`` rounded to ``disparity_step`` pixels, then
   ``z = f*B / d`` (steps of about ``z**2 * step / (f*B)``);
4. holes: isolated dropouts, dropouts at depth discontinuities (edge / flying pixels),
   dropouts at grazing incidence, optional speckle blobs of bogus depth;
5. the range limits of the sensor description: depths outside
   [``min_range``, ``max_range``] become 0 ("no data").

Quantisation to the raw depth unit (``1 / depth_scale`` metres) happens when a frame is
written (:func:`depth_to_raw`). A :class:`ScanNoise` does the same for 2-D scans.

Presets (``kinect``, ``realsense-d435``, ``realsense-d455``, ``ideal``,
``hokuyo-urg04lx``) are TOML files in ``datasets/sensors/``: a sensor description
(:class:`interfaces.sensor.SensorDescription`) plus a ``[noise]`` table. Randomness
always comes from an explicit ``np.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import SensorPresetError
from interfaces.errors import ValidationError
from interfaces.sensor import SensorDescription, SensorFileError
from interfaces.toml_files import read_toml
from interfaces.validation import check_number

#: Folder of the shipped sensor presets.
SENSORS_DIR = Path(__file__).resolve().parent / "sensors"


def _check_range(owner: str, name: str, value: float, lo: float, hi: float = math.inf) -> None:
    check_number(f"{owner}.{name}", value, low=lo, high=hi if math.isfinite(hi) else None)


@dataclass(frozen=True, slots=True)
class DepthNoise:
    """Parameters of the depth camera model (all default to "no effect").

    Attributes:
        sigma0: axial noise at ``z_ref``, metres.
        sigma2: growth of the axial noise, metres per square metre of (z - z_ref).
        z_ref: metres.
        disparity_fb: focal length times baseline, pixel metres; 0 disables disparity
            quantisation.
        disparity_step: disparity resolution, pixels (Kinect 1/8, RealSense 1/32).
        lateral_sigma: pixels, standard deviation of the lateral jitter.
        dropout: probability that any pixel is a hole.
        edge_dropout: probability that a pixel at a depth discontinuity is a hole.
        edge_threshold: a neighbour differing by more than this fraction of the depth
            makes a discontinuity.
        grazing_start: radians; beyond this angle between ray and surface normal the
            probability of a hole rises linearly, reaching 1 at 90 degrees.
        speckles: expected number of speckle blobs (3 x 3 pixel patches of bogus depth
            between ``min_range`` and 1.5 m) per frame.
    """

    sigma0: float = 0.0
    sigma2: float = 0.0
    z_ref: float = 0.0
    disparity_fb: float = 0.0
    disparity_step: float = 0.125
    lateral_sigma: float = 0.0
    dropout: float = 0.0
    edge_dropout: float = 0.0
    edge_threshold: float = 0.05
    grazing_start: float = math.pi / 2
    speckles: float = 0.0

    def __post_init__(self) -> None:
        owner = "DepthNoise"
        _check_range(owner, "sigma0", self.sigma0, 0.0, 1.0)
        _check_range(owner, "sigma2", self.sigma2, 0.0, 1.0)
        _check_range(owner, "z_ref", self.z_ref, 0.0, 100.0)
        _check_range(owner, "disparity_fb", self.disparity_fb, 0.0, 1e5)
        _check_range(owner, "disparity_step", self.disparity_step, 1e-6, 10.0)
        _check_range(owner, "lateral_sigma", self.lateral_sigma, 0.0, 10.0)
        _check_range(owner, "dropout", self.dropout, 0.0, 1.0)
        _check_range(owner, "edge_dropout", self.edge_dropout, 0.0, 1.0)
        _check_range(owner, "edge_threshold", self.edge_threshold, 1e-6, 10.0)
        _check_range(owner, "grazing_start", self.grazing_start, 0.0, math.pi / 2)
        _check_range(owner, "speckles", self.speckles, 0.0, 1000.0)

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing (beyond the range limits)."""
        return self == DepthNoise()

    def sigma(self, z: npt.NDArray[np.floating[Any]]) -> npt.NDArray[np.float64]:
        """Axial standard deviation, metres, at depths ``z`` metres (same shape)."""
        dz = np.asarray(z, dtype=np.float64) - self.z_ref
        return self.sigma0 + self.sigma2 * dz * dz

    def apply(
        self,
        depth: npt.NDArray[np.floating[Any]],
        sensor: SensorDescription,
        rng: np.random.Generator,
        incidence_cos: npt.NDArray[np.floating[Any]] | None = None,
    ) -> npt.NDArray[np.float32]:
        """A sensor-like copy of an exact depth image.

        Args:
            depth: (H, W) float metres, camera z-depth; 0, NaN or inf = no surface.
            sensor: supplies ``min_range`` and ``max_range``.
            rng: the random generator (``np.random.default_rng(seed)``).
            incidence_cos: (H, W) |cos| of the angle between ray and surface normal
                (from the renderer); needed only for grazing-angle holes.

        Returns:
            (H, W) float32 metres, 0 = no data.
        """
        z = np.array(depth, dtype=np.float64)
        if z.ndim != 2:
            message = f"depth must be an (H, W) image, got shape {z.shape}"
            raise ValueError(message)
        valid = np.isfinite(z) & (z > 0)
        z[~valid] = 0.0
        h, w = z.shape
        cos = None
        if incidence_cos is not None:
            cos = np.asarray(incidence_cos, dtype=np.float64)
            if cos.shape != z.shape:
                message = f"incidence_cos has shape {cos.shape}, expected {z.shape}"
                raise ValueError(message)
        # 1. lateral jitter
        if self.lateral_sigma > 0:
            rows = np.arange(h)[:, None] + np.rint(rng.normal(0.0, self.lateral_sigma, (h, w)))
            cols = np.arange(w)[None, :] + np.rint(rng.normal(0.0, self.lateral_sigma, (h, w)))
            rows = np.clip(rows, 0, h - 1).astype(np.intp)
            cols = np.clip(cols, 0, w - 1).astype(np.intp)
            z = z[rows, cols]
            if cos is not None:
                cos = cos[rows, cols]
            valid = z > 0
        # 2. axial noise
        if self.sigma0 > 0 or self.sigma2 > 0:
            noise = rng.standard_normal((h, w)) * self.sigma(z)
            z = np.where(valid, z + noise, 0.0)
            valid &= z > 0
            z[~valid] = 0.0
        # 3. disparity quantisation
        if self.disparity_fb > 0:
            with np.errstate(divide="ignore", invalid="ignore"):
                disparity = self.disparity_fb / z
                steps = np.rint(disparity / self.disparity_step)
                z = np.where(
                    valid & (steps > 0), self.disparity_fb / (steps * self.disparity_step), 0.0
                )
            valid = z > 0
        # 4. holes
        holes = np.zeros((h, w), dtype=bool)
        if self.dropout > 0:
            holes |= rng.random((h, w)) < self.dropout
        if self.edge_dropout > 0:
            edges = _discontinuities(z, valid, self.edge_threshold)
            holes |= edges & (rng.random((h, w)) < self.edge_dropout)
        if cos is not None and self.grazing_start < math.pi / 2:
            angle = np.arccos(np.clip(cos, 0.0, 1.0))
            p = np.clip((angle - self.grazing_start) / (math.pi / 2 - self.grazing_start), 0.0, 1.0)
            holes |= rng.random((h, w)) < p
        z[holes] = 0.0
        if self.speckles > 0:
            for _ in range(int(rng.poisson(self.speckles))):
                r0 = int(rng.integers(0, max(1, h - 2)))
                c0 = int(rng.integers(0, max(1, w - 2)))
                z[r0 : r0 + 3, c0 : c0 + 3] = rng.uniform(max(sensor.min_range, 0.2), 1.5)
        # 5. range limits
        z[(z < sensor.min_range) | (z > sensor.max_range)] = 0.0
        return z.astype(np.float32)


def _discontinuities(
    z: npt.NDArray[np.float64], valid: npt.NDArray[np.bool_], threshold: float
) -> npt.NDArray[np.bool_]:
    """(H, W) True where a 4-neighbour's depth differs by more than ``threshold * z``
    (a valid pixel next to a hole counts as a discontinuity too)."""
    edges = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a = np.moveaxis(z, axis, 0)
        va = np.moveaxis(valid, axis, 0)
        jump = np.abs(a[1:] - a[:-1]) > threshold * np.maximum(a[1:], a[:-1])
        jump |= va[1:] != va[:-1]
        e = np.moveaxis(edges, axis, 0)
        e[1:] |= jump
        e[:-1] |= jump
    return edges & valid


@dataclass(frozen=True, slots=True)
class ScanNoise:
    """Parameters of the 2-D laser scanner model.

    Attributes:
        sigma0: metres, the noise floor.
        sigma_rel: fraction of the range; sigma = max(sigma0, sigma_rel * r).
        dropout: probability that a beam returns nothing.
    """

    sigma0: float = 0.0
    sigma_rel: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        _check_range("ScanNoise", "sigma0", self.sigma0, 0.0, 10.0)
        _check_range("ScanNoise", "sigma_rel", self.sigma_rel, 0.0, 1.0)
        _check_range("ScanNoise", "dropout", self.dropout, 0.0, 1.0)

    def apply(
        self,
        ranges: npt.NDArray[np.floating[Any]],
        sensor: SensorDescription,
        rng: np.random.Generator,
    ) -> npt.NDArray[np.float32]:
        """A scanner-like copy of exact ranges: (N,) float metres, inf = no surface.

        Returns (N,) float32 metres; beams without a return (no surface, dropout, out
        of [min_range, max_range]) are ``inf`` (REP 117: +inf = nothing in range).
        """
        r = np.array(ranges, dtype=np.float64)
        valid = np.isfinite(r) & (r > 0)
        if self.sigma0 > 0 or self.sigma_rel > 0:
            sigma = np.maximum(self.sigma0, self.sigma_rel * np.where(valid, r, 0.0))
            r = np.where(valid, r + rng.standard_normal(r.shape) * sigma, np.inf)
        if self.dropout > 0:
            r[rng.random(r.shape) < self.dropout] = np.inf
        r[~valid] = np.inf
        r[(r < sensor.min_range) | (r > sensor.max_range)] = np.inf
        return r.astype(np.float32)


NoiseModel = DepthNoise | ScanNoise


@dataclass(frozen=True, slots=True)
class SensorPreset:
    """A sensor description with its noise model."""

    sensor: SensorDescription
    noise: NoiseModel

    def __post_init__(self) -> None:
        expected = ScanNoise if self.sensor.kind == "scan" else DepthNoise
        if not isinstance(self.noise, expected):
            message = (
                f"SensorPreset: a {self.sensor.kind!r} sensor needs a {expected.__name__}, "
                f"got {type(self.noise).__name__}"
            )
            raise ValidationError(message)

    def ideal(self) -> SensorPreset:
        """The same sensor without noise (range limits and raw units stay)."""
        return SensorPreset(self.sensor, type(self.noise)())


def preset_names() -> list[str]:
    """Names of the shipped presets."""
    return sorted(p.stem for p in SENSORS_DIR.glob("*.toml"))


def _noise_from_table(kind: str, table: Any, where: str) -> NoiseModel:
    cls: type[DepthNoise] | type[ScanNoise] = ScanNoise if kind == "scan" else DepthNoise
    if table is None:
        return cls()
    if not isinstance(table, dict):
        message = f"{where}: [noise] must be a table, got {table!r}"
        raise SensorPresetError(message)
    allowed = {f.name for f in fields(cls)}
    unknown = set(table) - allowed
    if unknown:
        message = (
            f"{where} [noise]: unknown field(s) {sorted(unknown)!r} for a {kind!r} sensor; "
            f"expected some of {sorted(allowed)!r}"
        )
        raise SensorPresetError(message)
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            message = f"{where} [noise]: field {key!r} must be a number, got {value!r}"
            raise SensorPresetError(message)
    try:
        return cls(**{k: float(v) for k, v in table.items()})
    except ValidationError as exc:
        message = f"{where} [noise]: {exc}"
        raise SensorPresetError(message) from exc


def preset_from_dict(data: dict[str, Any], where: str = "preset") -> SensorPreset:
    """A preset from the TOML structure: sensor description fields plus ``[noise]``."""
    sensor_data = {k: v for k, v in data.items() if k != "noise"}
    try:
        sensor = SensorDescription.from_dict(sensor_data, where=where)
    except SensorFileError as exc:
        raise SensorPresetError(str(exc)) from exc
    noise = _noise_from_table(sensor.kind, data.get("noise"), where)
    return SensorPreset(sensor, noise)


def noise_to_dict(noise: NoiseModel) -> dict[str, float]:
    """The ``[noise]`` table of a noise model."""
    return {f.name: float(getattr(noise, f.name)) for f in fields(noise)}


def load_preset(spec: str | Path) -> SensorPreset:
    """A shipped preset by name (``kinect``), or a preset / sensor TOML file.

    A plain sensor description file (no ``[noise]`` table) gives an ideal sensor.
    """
    path = Path(spec)
    if not path.is_file():
        candidate = SENSORS_DIR / f"{spec}.toml"
        if str(spec) and path.parent == Path(".") and candidate.is_file():
            path = candidate
        elif path.suffix == ".toml" or path.parent != Path("."):
            message = f"sensor file not found: {str(path)!r}"
            raise FileNotFoundError(message)
        else:
            message = f"unknown sensor preset {str(spec)!r}; presets: {preset_names()}, or give a TOML file"
            raise SensorPresetError(message)
    data = read_toml(path, SensorPresetError)
    return preset_from_dict(data, where=str(path))


__all__ = [
    "SENSORS_DIR",
    "DepthNoise",
    "NoiseModel",
    "ScanNoise",
    "SensorPreset",
    "load_preset",
    "noise_to_dict",
    "preset_from_dict",
    "preset_names",
]
