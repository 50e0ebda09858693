"""Reading single frames from files: depth images (PNG, TIFF, NPY) and point clouds
(PCD, PLY), for ``wallguard perceive`` and for tests.

Depth images: one channel, uint16 raw units (metres = value / depth_scale; TUM PNGs use
5000, Kinect/RealSense millimetres 1000) or float32/float64 metres (TIFF, NPY); 0, NaN
and inf mean no data. Clouds are read through Open3D and are (N, 3) float64 metres in
the sensor body frame (x forward, y left, z up), or in the camera optical frame (z
forward, x right, y down) when ``frame = "optical"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np

from interfaces.frames import CloudFrame, DepthFrame
from interfaces.sensor import SensorDescription
from perception.camera import DEPTH_DTYPES
from perception.errors import InputFileError

DEPTH_SUFFIXES = (".png", ".tif", ".tiff", ".npy")
CLOUD_SUFFIXES = (".pcd", ".ply")


def read_depth_image(path: str | Path) -> np.ndarray[Any, Any]:
    """The (H, W) depth array of a PNG/TIFF/NPY file, as stored (uint16 or float)."""
    p = Path(path)
    if not p.is_file():
        message = f"depth image not found: {str(p)!r}"
        raise FileNotFoundError(message)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            depth = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as exc:
            message = f"{p}: not a readable .npy array: {exc}"
            raise InputFileError(message) from exc
    elif suffix in (".png", ".tif", ".tiff"):
        import cv2

        depth = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if depth is None:
            message = f"{p}: OpenCV cannot decode it as a {suffix[1:].upper()} image"
            raise InputFileError(message)
    else:
        message = (
            f"{p}: unsupported depth image type {suffix!r}; expected one of "
            f"{', '.join(DEPTH_SUFFIXES)}"
        )
        raise InputFileError(message)
    if depth.ndim != 2:
        message = f"{p}: a depth image has one channel, this one has shape {depth.shape}" + (
            " (a colour image?)" if depth.ndim == 3 else ""
        )
        raise InputFileError(message)
    if depth.dtype not in DEPTH_DTYPES:
        message = (
            f"{p}: depth must be uint16 (raw units) or float32/float64 (metres), got {depth.dtype}"
        )
        raise InputFileError(message)
    return depth


def read_cloud(path: str | Path) -> np.ndarray[Any, Any]:
    """The (N, 3) float64 points of a .pcd or .ply file (NaN rows kept)."""
    p = Path(path)
    if not p.is_file():
        message = f"point cloud not found: {str(p)!r}"
        raise FileNotFoundError(message)
    suffix = p.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        message = f"{p}: unsupported cloud type {suffix!r}; expected .pcd or .ply"
        raise InputFileError(message)
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.io.read_point_cloud(
            p, format=suffix[1:], remove_nan_points=False, remove_infinite_points=False
        )
    points = np.asarray(cloud.points, dtype=np.float64)
    if points.shape[0] == 0:
        message = f"{p}: no points read (not a valid {suffix[1:].upper()} file, or an empty cloud)"
        raise InputFileError(message)
    return points.reshape(-1, 3)


def load_frame(
    path: str | Path,
    sensor: SensorDescription,
    *,
    timestamp: float = 0.0,
    cloud_frame: Literal["body", "optical"] = "body",
) -> DepthFrame | CloudFrame:
    """A frame from a depth image or cloud file; the sensor's kind must match the file."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in DEPTH_SUFFIXES:
        if sensor.kind != "depth":
            message = f"{p} is a depth image but the sensor description has kind {sensor.kind!r}"
            raise InputFileError(message)
        return DepthFrame(timestamp, read_depth_image(p), sensor, meta={"file": str(p)})
    if suffix in CLOUD_SUFFIXES:
        if sensor.kind != "cloud":
            message = f"{p} is a point cloud but the sensor description has kind {sensor.kind!r}"
            raise InputFileError(message)
        return CloudFrame(
            timestamp, read_cloud(p), sensor, meta={"file": str(p), "frame": cloud_frame}
        )
    message = (
        f"{p}: unsupported input type {suffix!r}; expected a depth image "
        f"({', '.join(DEPTH_SUFFIXES)}) or a cloud ({', '.join(CLOUD_SUFFIXES)})"
    )
    raise InputFileError(message)


def load_sensor(path: str | Path) -> SensorDescription:
    """A sensor description TOML file; a ``[noise]`` table (the renderer's noise model in
    the datasets' sensor presets) is allowed and ignored."""
    return SensorDescription.load(path, ignore=("noise",))
