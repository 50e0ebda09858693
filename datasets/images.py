"""Single depth images (PNG, TIFF, PGM, NPY), one file or a folder of them, as frames.

Accepted content: 16-bit unsigned integers (raw units; metres = raw / depth_scale) or
floating point metres (TIFF, NPY), one channel; 0, NaN and inf mean "no data".

Decoders are strict: a file whose compressed data does not decode to exactly the image's
size is an error naming the file and the strip, never a warning (libtiff, behind OpenCV,
only warns about a corrupt PackBits strip and fills it with garbage). TIFF is read with
``tifffile`` and ``imagecodecs`` (every strip's decoded size checked), PGM (binary ``P5`` and text
``P2``, 8 or 16 bits, big-endian as the format says) by a reader here, PNG by OpenCV
after a completeness check (:func:`datasets.tum.read_depth_png`).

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
    elif suffix == ".pgm":
        image = read_pgm(p)
    else:
        image = read_tiff(p)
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


def read_pgm(path: str | Path) -> npt.NDArray[Any]:
    """A PGM image (binary ``P5`` or text ``P2``) as (H, W) uint16, or uint8 for 8-bit files.

    16-bit samples are big-endian (the Netpbm rule). Raises :class:`RecordingError`
    naming the file for a bad header, a sample above ``maxval``, or data that is cut
    short or too long.
    """
    p = Path(path)
    data = p.read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        message = f"{p}: not a PGM file (starts with {data[:2]!r}, expected b'P5' or b'P2')"
        raise RecordingError(message)
    # The header: magic, width, height, maxval, each separated by whitespace and
    # comments (# to the end of the line), then one whitespace byte before binary data.
    fields: list[int] = []
    i = 2
    while len(fields) < 3:
        while i < len(data) and (data[i : i + 1].isspace() or data[i : i + 1] == b"#"):
            if data[i : i + 1] == b"#":
                end = data.find(b"\n", i)
                i = len(data) if end < 0 else end + 1
            else:
                i += 1
        start = i
        while i < len(data) and data[i : i + 1].isdigit():
            i += 1
        if i == start:
            names = ("width", "height", "maxval")
            message = f"{p}: PGM header has no {names[len(fields)]} (byte {start})"
            raise RecordingError(message)
        fields.append(int(data[start:i]))
    width, height, maxval = fields
    if not (1 <= width <= 65535 and 1 <= height <= 65535):
        message = f"{p}: PGM size {width}x{height} is outside 1..65535 pixels"
        raise RecordingError(message)
    if not 1 <= maxval <= 65535:
        message = f"{p}: PGM maxval must be 1..65535, got {maxval}"
        raise RecordingError(message)
    dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
    count = width * height
    if magic == b"P5":
        if i >= len(data) or not data[i : i + 1].isspace():
            message = f"{p}: PGM header must end with one whitespace byte (byte {i})"
            raise RecordingError(message)
        body = data[i + 1 :]
        expected = count * dtype.itemsize
        if len(body) != expected:
            cut = "cut short" if len(body) < expected else "too long"
            message = (
                f"{p}: PGM data is {cut}: {len(body)} bytes for {width}x{height} "
                f"{8 * dtype.itemsize}-bit samples, expected {expected}"
            )
            raise RecordingError(message)
        samples = np.frombuffer(body, dtype=dtype)
    else:
        try:
            samples = np.array(data[i:].split(), dtype=np.int64)
        except ValueError as exc:
            message = f"{p}: PGM (P2) samples must be decimal integers"
            raise RecordingError(message) from exc
        if samples.size != count:
            message = (
                f"{p}: PGM (P2) holds {samples.size} samples, expected {width}x{height} = {count}"
            )
            raise RecordingError(message)
    if samples.size and int(samples.max()) > maxval:
        message = f"{p}: PGM sample {int(samples.max())} exceeds maxval {maxval}"
        raise RecordingError(message)
    native = np.uint16 if maxval > 255 else np.uint8
    return samples.astype(native).reshape(height, width)


def read_tiff(path: str | Path) -> npt.NDArray[Any]:
    """The first image of a TIFF file, as stored (``tifffile``), checked strip by strip.

    Raises :class:`RecordingError` naming the file (and the strip) when the file is not
    a TIFF, is cut short, or a strip's compressed data does not decode to its size;
    any warning the decoder logs is an error too.
    """
    import logging

    import tifffile

    p = Path(path)
    warned: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                warned.append(record.getMessage())

    handler = _Collect()
    logger = logging.getLogger("tifffile")
    logger.addHandler(handler)
    try:
        with tifffile.TiffFile(p) as tif:
            if len(tif.pages) == 0:
                message = f"{p}: the TIFF file holds no image"
                raise RecordingError(message)
            page = tif.pages.first
            image = _tiff_page(p, tif, page)
    except RecordingError:
        raise
    except (tifffile.TiffFileError, ValueError, OSError, EOFError, KeyError, IndexError) as exc:
        message = f"{p}: not a readable TIFF ({type(exc).__name__}: {exc})"
        raise RecordingError(message) from exc
    finally:
        logger.removeHandler(handler)
    if warned:
        message = f"{p}: the TIFF decoder reported a problem: {warned[0]}"
        raise RecordingError(message)
    return image


def _tiff_page(p: Path, tif: Any, page: Any) -> npt.NDArray[Any]:
    """One TIFF page's pixels, after every strip (or tile) was decompressed and found to
    hold exactly the bytes the image needs there (``tifffile`` itself would truncate a
    strip that decodes too long, as libtiff does with a warning)."""
    import tifffile

    if page.samplesperpixel != 1:
        message = f"{p}: a depth image must have one channel, this TIFF has {page.samplesperpixel}"
        raise RecordingError(message)
    if page.dtype is None:
        message = f"{p}: TIFF samples of {page.bitspersample} bits (format {page.sampleformat}) are not numbers numpy can hold"
        raise RecordingError(message)
    height, width = int(page.imagelength), int(page.imagewidth)
    itemsize = page.dtype.itemsize
    if page.is_tiled:
        tile = int(page.tilelength) * int(page.tilewidth) * itemsize
        need = [tile] * len(page.dataoffsets)
    else:
        rows = int(page.rowsperstrip) or height
        need = [
            min(rows, height - k * rows) * width * itemsize for k in range(len(page.dataoffsets))
        ]
    compression = int(page.compression)
    try:
        decode = tifffile.TIFF.DECOMPRESSORS[compression]
    except KeyError as exc:
        message = f"{p}: TIFF compression {compression} cannot be decoded here ({exc})"
        raise RecordingError(message) from exc
    fh = tif.filehandle
    file_size = fh.size
    fh.seek(0)
    whole = memoryview(fh.read(file_size))
    segments = zip(page.dataoffsets, page.databytecounts, need, strict=True)
    decoded: list[bytes] = []
    for k, (offset, count, size) in enumerate(segments):
        if offset + count > file_size:
            message = (
                f"{p}: TIFF strip {k} lies past the end of the file "
                f"(bytes {offset}..{offset + count}, the file has {file_size}): truncated"
            )
            raise RecordingError(message)
        raw = whole[offset : offset + count]
        if compression == 1:
            if count < size:
                message = f"{p}: TIFF strip {k} holds {count} bytes, the image needs {size}"
                raise RecordingError(message)
            decoded.append(bytes(raw[:size]))
            continue
        try:
            out = bytes(decode(bytes(raw)))
        except Exception as exc:  # each codec raises its own exception types
            message = (
                f"{p}: TIFF strip {k} is corrupt: its {page.compression.name} data cannot be "
                f"decompressed ({type(exc).__name__}: {exc})"
            )
            raise RecordingError(message) from exc
        if len(out) != size:
            message = (
                f"{p}: TIFF strip {k} is corrupt: its {page.compression.name} data decodes to "
                f"{len(out)} bytes, the image needs {size} there"
            )
            raise RecordingError(message)
        decoded.append(out)
    if page.predictor == 1 and page.fillorder == 1 and not page.is_tiled:
        pixels = np.frombuffer(b"".join(decoded), dtype=page.dtype.newbyteorder(tif.byteorder))
        return pixels.reshape(height, width).astype(page.dtype.newbyteorder("="), copy=False)
    return np.asarray(page.asarray())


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
    "read_pgm",
    "read_tiff",
    "timestamp_from_name",
]
