"""Single depth images (PNG, TIFF, PGM, NPY), one file or a folder of them, as frames.

Accepted content: 16-bit unsigned integers (raw units; metres = raw / depth_scale) or
floating point metres (TIFF, NPY), one channel; 0, NaN and inf mean "no data".

The sensor description comes from, in order: the ``sensor`` argument, a
``sensor.toml`` in the image's folder, or a guess logged as a warning: pinhole
intrinsics of a 525-pixel focal length at 640 pixels width (scaled with the width),
principal point at the image centre, depth scale 5000 for PNG (the TUM convention) and
1000 (millimetres) for the other formats, no mount (``ground = "auto"``). Pass the real
sensor whenever you know it.

Timestamps come from the file name when it holds one (``1305031102.175304.png``,
``kinect_20121214T142255.814212_depth.tiff`` as UTC), else from the position in the
folder at ``fps`` frames per second.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import itertools
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import RecordingError
from datasets.reader import FrameSource, log
from datasets.tum import TUM_DEPTH_SCALE, read_depth_png
from interfaces.frames import DepthFrame, Frame
from interfaces.sensor import Intrinsics, SensorDescription, SensorFileError

#: File suffixes read as depth images.
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".pgm", ".npy")

_ISO = re.compile(r"(\d{8})T(\d{6})(\.\d+)?")
_UNIX = re.compile(r"^(\d{9,11}\.\d+)$")


def read_depth_image(path: str | Path) -> npt.NDArray[Any]:
    """Read one depth image: (H, W) uint16 raw units, or float32 metres.

    Raises:
        FileNotFoundError: no such file.
        RecordingError: unreadable, truncated, multi-channel or of an unusable type;
            the message names the file.
    """
    p = Path(path)
    if not p.is_file():
        message = f"depth image not found: {str(p)!r}"
        raise FileNotFoundError(message)
    suffix = p.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        message = f"{p}: not a depth image format; expected one of {', '.join(IMAGE_SUFFIXES)}"
        raise RecordingError(message)
    if suffix == ".png":
        return read_depth_png(p)
    if suffix == ".npy":
        try:
            image = np.load(p, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            message = f"{p}: not a readable .npy array ({exc})"
            raise RecordingError(message) from exc
    else:
        import cv2

        image = cv2.imdecode(np.fromfile(p, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            message = f"{p}: cannot be decoded as {suffix[1:].upper()} (truncated or corrupt)"
            raise RecordingError(message)
    if image.ndim != 2:
        message = f"{p}: a depth image must have one channel, got shape {image.shape}"
        raise RecordingError(message)
    if image.dtype == np.uint16:
        return image
    if np.issubdtype(image.dtype, np.floating):
        return image.astype(np.float32, copy=False)
    message = (
        f"{p}: depth must be 16-bit unsigned (raw units) or floating point (metres), "
        f"got {image.dtype}"
    )
    raise RecordingError(message)


def guess_sensor(width: int, height: int, suffix: str) -> SensorDescription:
    """The sensor assumed for an image without a sensor description (see module doc)."""
    f = 525.0 * width / 640.0
    return SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(width, height, f, f, (width - 1) / 2, (height - 1) / 2),
        depth_scale=TUM_DEPTH_SCALE if suffix.lower() == ".png" else 1000.0,
        min_range=0.1,
        max_range=10.0,
        mount=None,
        ground="auto",
        name="guessed",
    )


def timestamp_from_name(path: str | Path) -> float | None:
    """Seconds since the epoch encoded in a file name, or None."""
    stem = Path(path).name
    for suffix in IMAGE_SUFFIXES:
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
    unix = _UNIX.match(stem)
    if unix:
        return float(unix.group(1))
    iso = _ISO.search(stem)
    if iso:
        when = dt.datetime.strptime(iso.group(1) + iso.group(2), "%Y%m%d%H%M%S").replace(
            tzinfo=dt.UTC
        )
        fraction = float(iso.group(3)) if iso.group(3) else 0.0
        return when.timestamp() + fraction
    return None


def _image_files(spec: str | Path | Sequence[str | Path]) -> list[Path]:
    if isinstance(spec, (str, Path)):
        p = Path(spec)
        if p.is_dir():
            files = sorted(
                f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES
            )
            if not files:
                message = f"{p}: no depth images ({', '.join(IMAGE_SUFFIXES)}) in this folder"
                raise RecordingError(message)
            return files
        if not p.is_file():
            message = f"depth image not found: {str(p)!r}"
            raise FileNotFoundError(message)
        return [p]
    files = [Path(s) for s in spec]
    if not files:
        message = "no depth image files given"
        raise RecordingError(message)
    for f in files:
        if not f.is_file():
            message = f"depth image not found: {str(f)!r}"
            raise FileNotFoundError(message)
    return files


class ImageSource(FrameSource):
    """Depth images as frames.

    Args:
        spec: an image file, a folder of images (sorted by name) or a list of files.
        sensor: the sensor description (see the module doc for the fallbacks).
        depth_scale: overrides the sensor's raw units per metre.
        fps: frame rate for timestamps when the names carry none.
        skip_bad: skip and count unreadable images instead of raising.
    """

    kind = "images"

    def __init__(
        self,
        spec: str | Path | Sequence[str | Path],
        sensor: SensorDescription | None = None,
        depth_scale: float | None = None,
        fps: float = 30.0,
        skip_bad: bool = False,
    ) -> None:
        self.files = _image_files(spec)
        super().__init__(
            str(spec) if isinstance(spec, (str, Path)) else str(self.files[0].parent), skip_bad
        )
        self.fps = fps
        self._depth_scale = depth_scale
        self._given = sensor
        self._sensor: SensorDescription | None = sensor
        if sensor is None:
            beside = self.files[0].parent / "sensor.toml"
            if beside.is_file():
                try:
                    self._sensor = SensorDescription.load(beside)
                except SensorFileError as exc:
                    raise RecordingError(str(exc)) from exc
        if self._sensor is not None and depth_scale is not None:
            self._sensor = dataclasses.replace(self._sensor, depth_scale=float(depth_scale))
        self.guessed = False
        stamps = [timestamp_from_name(f) for f in self.files]
        if all(s is not None for s in stamps) and all(b > a for a, b in itertools.pairwise(stamps)):  # type: ignore[operator]
            self._stamps = [float(s) for s in stamps]  # type: ignore[arg-type]
        else:
            self._stamps = [i / fps for i in range(len(self.files))]

    @property
    def sensor(self) -> SensorDescription | None:
        """The sensor (None until the first image was read, when it must be guessed)."""
        return self._sensor

    def __len__(self) -> int:
        return len(self.files)

    def _sensor_for(self, image: npt.NDArray[Any], path: Path) -> SensorDescription:
        if self._sensor is None:
            guessed = guess_sensor(image.shape[1], image.shape[0], path.suffix)
            if self._depth_scale is not None:
                guessed = dataclasses.replace(guessed, depth_scale=float(self._depth_scale))
            log.warning(
                "%s: no sensor description; assuming %dx%d, fx = fy = %.1f, cx = %.1f, cy = %.1f, "
                "depth scale %g per metre (pass a sensor file to be exact)",
                path,
                image.shape[1],
                image.shape[0],
                guessed.intrinsics.fx if guessed.intrinsics else 0.0,
                guessed.intrinsics.cx if guessed.intrinsics else 0.0,
                guessed.intrinsics.cy if guessed.intrinsics else 0.0,
                guessed.depth_scale,
            )
            self._sensor = guessed
            self.guessed = True
        return self._sensor

    def _frames(self) -> Iterator[Frame]:
        for index, (path, stamp) in enumerate(zip(self.files, self._stamps)):
            try:
                image = read_depth_image(path)
            except (RecordingError, FileNotFoundError) as exc:
                self._bad(str(path), str(exc).removeprefix(f"{path}: "), exc)
                continue
            sensor = self._sensor_for(image, path)
            intr = sensor.intrinsics
            if intr is not None and image.shape != (intr.height, intr.width):
                self._bad(
                    str(path),
                    f"image is {image.shape[1]}x{image.shape[0]}, the sensor is {intr.width}x{intr.height}",
                )
                continue
            meta = {"file": str(path), "source": self.kind, "sensor_guessed": self.guessed}
            yield DepthFrame(timestamp=stamp, depth=image, sensor=sensor, index=index, meta=meta)


__all__ = [
    "IMAGE_SUFFIXES",
    "ImageSource",
    "guess_sensor",
    "read_depth_image",
    "timestamp_from_name",
]
