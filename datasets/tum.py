"""Sequences on disk in the TUM RGB-D layout: reader and (atomic) writer.

A sequence folder::

    depth/<timestamp>.png   16-bit PNG depth; metres = value / depth_scale (TUM: 5000); 0 = no data
    depth.txt               "timestamp filename" per frame, in increasing time ('#' = comment)
    groundtruth.txt         "timestamp tx ty tz qx qy qz qw": camera optical frame -> world
    sensor.toml             the sensor description (intrinsics, depth_scale, mount)
    obstacles.jsonl         ground truth per frame (robot pose, obstacles; datasets.truth)
    labels/<timestamp>.png  16-bit per-pixel labels (0 nothing, 1 floor, 2 + k obstacle k)
    sequence.json           how the sequence was made (scene, sensor preset, noise, seed)

Only ``depth.txt`` and the PNGs it names are required, so a sequence downloaded from the
TUM RGB-D benchmark reads unchanged: without ``sensor.toml`` the intrinsics are the
freiburg camera's named by the folder (``rgbd_dataset_freiburg2_desk`` -> fr2), else
the TUM default (fx = fy = 525, cx = 319.5, cy = 239.5), with depth scale 5000 and the
floor estimated from the data (``ground = "auto"``, no mount).

A 2-D scan sequence has ``scans.txt`` ("timestamp r_0 ... r_{N-1}", metres, ``inf`` =
no return) instead of ``depth.txt``; its ``sensor.toml`` holds the ``[scan]`` geometry.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import socket
import tempfile
import time
from collections import deque
from collections.abc import Callable, Generator, Iterator
from contextlib import closing
from functools import partial
from itertools import islice
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import DatasetError, RecordingError
from datasets.reader import FrameSource, log
from datasets.truth import FrameTruth
from interfaces.frames import DepthFrame, Frame, ScanFrame
from interfaces.sensor import Intrinsics, SensorDescription, SensorFileError
from interfaces.validation import check_integer

#: Intrinsics of the TUM RGB-D cameras (depth registered to RGB: the RGB intrinsics).
FREIBURG_INTRINSICS = {
    "fr1": Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3),
    "fr2": Intrinsics(640, 480, 520.9, 521.0, 325.1, 249.7),
    "fr3": Intrinsics(640, 480, 535.4, 539.2, 320.1, 247.6),
    "default": Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5),
}
#: The TUM depth scale: raw units per metre.
TUM_DEPTH_SCALE = 5000.0
#: Largest gap, seconds, between a frame and the ground-truth pose matched to it
#: (the ``max_difference`` of TUM's associate.py).
DEFAULT_MAX_DIFFERENCE = 0.02

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Most PNG decoding threads a sequence reader starts by default.
MAX_DEFAULT_DECODE_THREADS = 4


def default_decode_threads() -> int:
    """PNG decoding threads of a :class:`TumSequence` by default: one per CPU core, at
    least two, at most :data:`MAX_DEFAULT_DECODE_THREADS`. A decoding thread also waits
    for the GIL between its calls while the caller's thread holds it, so two threads
    keep a core decoding where one would stall (2 cores, the demo's 640x480 sequence
    under the pipeline: 1 thread 13.5-14.6 frames/s, 2 threads 17.4-18.6, 3 threads
    15.4-20.7, at a load average of 11)."""
    cores = os.cpu_count() or 1
    return max(2, min(MAX_DEFAULT_DECODE_THREADS, cores))


class OutputExistsError(DatasetError, FileExistsError):
    """The output folder already exists (and overwriting was not asked for)."""


def tum_sensor(folder: str | Path) -> SensorDescription:
    """The sensor description of a TUM sequence without ``sensor.toml``: the freiburg
    camera named in the folder name, else the TUM default intrinsics."""
    name = Path(folder).resolve().name.lower()
    match = re.search(r"(?:freiburg|fr)([123])(?![0-9])", name)
    key = f"fr{match.group(1)}" if match else "default"
    return SensorDescription(
        kind="depth",
        intrinsics=FREIBURG_INTRINSICS[key],
        depth_scale=TUM_DEPTH_SCALE,
        min_range=0.3,
        max_range=10.0,
        mount=None,
        ground="auto",
        name=f"tum-{key}",
    )


# -- PNG --------------------------------------------------------------------------------


def read_depth_png(path: Path) -> npt.NDArray[np.uint16]:
    """Decode a 16-bit single-channel PNG (or a 16-bit PGM), checking that it is complete.

    Raises:
        RecordingError: not a PNG, truncated (no IEND chunk), undecodable, or not
            16-bit single channel; the message names the file.
    """
    import cv2

    if path.suffix.lower() == ".pgm":
        # 16-bit PGM, which many tools dump depth in: the strict reader of datasets.images
        # (imported here: images imports this module)
        from datasets.images import read_depth_image

        pgm = read_depth_image(path)
        if pgm.dtype != np.uint16 or pgm.ndim != 2:
            message = f"{path}: expected a 16-bit single-channel PGM depth image, got {pgm.dtype} {pgm.shape}"
            raise RecordingError(message)
        return pgm
    data = path.read_bytes()
    if not data.startswith(_PNG_SIGNATURE):
        message = f"{path}: not a PNG file (first bytes {data[:8]!r})"
        raise RecordingError(message)
    if b"IEND" not in data[-256:]:
        message = f"{path}: truncated PNG ({len(data)} bytes, no IEND chunk at the end)"
        raise RecordingError(message)
    image: npt.NDArray[Any] | None = cv2.imdecode(
        np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED
    )
    if image is None:
        message = f"{path}: PNG data cannot be decoded (corrupt)"
        raise RecordingError(message)
    if image.dtype != np.uint16 or image.ndim != 2:
        channels = 1 if image.ndim == 2 else image.shape[2]
        message = (
            f"{path}: depth PNG must be 16-bit single-channel, got {image.dtype} "
            f"with {channels} channel(s)"
        )
        raise RecordingError(message)
    return image


def write_png(path: Path, image: npt.NDArray[np.uint16]) -> None:
    """Write a 16-bit PNG (fast compression)."""
    import cv2

    ok, buffer = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:  # pragma: no cover - OpenCV failure
        message = f"{path}: OpenCV could not encode the PNG"
        raise DatasetError(message)
    path.write_bytes(buffer.tobytes())


def depth_to_raw(
    depth: npt.NDArray[np.floating[Any]], depth_scale: float
) -> npt.NDArray[np.uint16]:
    """Metres -> raw uint16 units (rounded); no data (0, NaN, inf, negative) and depths
    beyond the 16-bit range become 0."""
    z = np.asarray(depth, dtype=np.float64)
    raw = np.rint(np.where(np.isfinite(z) & (z > 0), z, 0.0) * depth_scale)
    raw[raw > 65535] = 0
    return raw.astype(np.uint16)


# -- rotations --------------------------------------------------------------------------


def matrix_to_quaternion(r: npt.NDArray[np.float64]) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation matrix, qw >= 0."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(r, dtype=np.float64)).as_quat()
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def pose_matrix(values: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(4, 4) transform from ``tx ty tz qx qy qz qw``."""
    from scipy.spatial.transform import Rotation

    v = np.asarray(values, dtype=np.float64)
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(v[3:7]).as_matrix()
    t[:3, 3] = v[:3]
    return t


# -- writer -----------------------------------------------------------------------------


#: In a writer's temporary folder: who writes it (pid, host, start time), as JSON.
OWNER_FILE = ".owner"
#: A temporary folder without an owner file is stale once this old (seconds).
STALE_AFTER_S = 3600.0


def _owner_alive(folder: Path) -> bool | None:
    """Whether the writer of a temporary folder still runs (None: unknown)."""
    try:
        owner = json.loads((folder / OWNER_FILE).read_text(encoding="utf-8"))
        pid, host = int(owner["pid"]), str(owner["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if host != socket.gethostname():
        return None  # another machine's writer (a shared folder): cannot tell
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def remove_stale_partials(out: str | Path) -> list[Path]:
    """Remove what killed writers of ``out`` left beside it; returns what was removed.

    A temporary folder ``.NAME.XXXX.partial`` is stale when its writer (its owner file)
    no longer runs on this machine, or, without an owner file, when it was last changed
    more than :data:`STALE_AFTER_S` ago. A stale ``.NAME.XXXX.old`` (a writer killed
    while replacing ``out``) goes back to ``out`` if ``out`` is missing, else is removed.
    """
    target = Path(out)
    parent = target.parent
    if not parent.is_dir():
        return []
    prefix = f".{target.name}."
    removed: list[Path] = []
    for entry in sorted(parent.iterdir()):
        name = entry.name
        if not name.startswith(prefix) or not entry.is_dir() or entry.is_symlink():
            continue
        middle = name[len(prefix) :]
        if middle.endswith(".partial"):
            alive = _owner_alive(entry)
            if alive is None:
                try:
                    alive = time.time() - entry.stat().st_mtime < STALE_AFTER_S
                except OSError:
                    continue
            if alive:
                continue
        elif middle.endswith(".old"):
            if not target.exists():
                entry.rename(target)
                log.warning("restored %s from %s (a writer was killed replacing it)", target, entry)
                continue
        else:
            continue
        shutil.rmtree(entry, ignore_errors=True)
        log.warning("removed %s, left by a writer of %s that was killed", entry, target)
        removed.append(entry)
    return removed


class SequenceWriter:
    """Writes a sequence folder atomically.

    Everything goes into a hidden temporary folder beside ``out``
    (``.NAME.XXXX.partial``), renamed to ``out`` only when the ``with`` block ends
    without an error; on an error the temporary folder is removed, so a half-written
    sequence never looks complete. An existing ``out`` is replaced only with
    ``overwrite=True`` (and only once the new one is complete). A writer that was
    killed leaves its temporary folder behind: the next writer of the same ``out``
    removes it (:func:`remove_stale_partials`).

    Args:
        out: the sequence folder to create.
        sensor: written as ``sensor.toml``; its ``depth_scale`` converts metres to raw.
        overwrite: replace an existing ``out``.
        metadata: written as ``sequence.json``.
    """

    def __init__(
        self,
        out: str | Path,
        sensor: SensorDescription,
        overwrite: bool = False,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        self.out = Path(out)
        self.sensor = sensor
        self.overwrite = overwrite
        self.metadata = dict(metadata or {})
        self._tmp: Path | None = None
        self._index: list[tuple[float, str]] = []
        self._poses: list[tuple[float, npt.NDArray[np.float64]]] = []
        self._truth: list[dict[str, Any]] = []
        self._scans: list[tuple[float, npt.NDArray[np.float32]]] = []
        self.overflow_pixels = 0

    def __enter__(self) -> SequenceWriter:
        if self.out.exists() and not self.overwrite:
            message = f"output folder {str(self.out)!r} already exists (use overwrite / --force to replace it)"
            raise OutputExistsError(message)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_partials(self.out)
        self._tmp = Path(
            tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".partial", dir=self.out.parent)
        )
        owner = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        (self._tmp / OWNER_FILE).write_text(json.dumps(owner) + "\n", encoding="utf-8")
        if self.sensor.kind == "depth":
            (self._tmp / "depth").mkdir()
            (self._tmp / "labels").mkdir()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._tmp is not None
        if exc_type is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            return
        try:
            self._finish(self._tmp)
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise

    def _check_time(self, timestamp: float) -> None:
        last = self._index[-1][0] if self._index else (self._scans[-1][0] if self._scans else None)
        if not math.isfinite(timestamp):
            message = f"frame timestamp must be finite, got {timestamp!r}"
            raise DatasetError(message)
        if last is not None and timestamp <= last:
            message = f"frame timestamps must increase: {timestamp!r} after {last!r}"
            raise DatasetError(message)

    def _add_truth(self, truth: FrameTruth | None, name: str) -> None:
        if truth is not None:
            entry = truth.to_json()
            entry["file"] = name
            self._truth.append(entry)

    def add_depth(
        self,
        timestamp: float,
        depth: npt.NDArray[Any],
        optical2world: npt.NDArray[np.float64] | None = None,
        labels: npt.NDArray[np.uint16] | None = None,
        truth: FrameTruth | None = None,
    ) -> str:
        """Add one depth frame: ``depth`` (H, W) float metres (0 = no data) or raw
        uint16; returns its file name relative to the sequence folder."""
        assert self._tmp is not None, "use SequenceWriter in a with block"
        if self.sensor.kind != "depth" or self.sensor.intrinsics is None:
            message = f"add_depth needs a depth sensor, this sequence's is {self.sensor.kind!r}"
            raise DatasetError(message)
        self._check_time(timestamp)
        intr = self.sensor.intrinsics
        if depth.shape != (intr.height, intr.width):
            message = (
                f"depth image has shape {depth.shape}, the sensor's is {(intr.height, intr.width)}"
            )
            raise DatasetError(message)
        if depth.dtype == np.uint16:
            raw = depth
        else:
            raw = depth_to_raw(depth, self.sensor.depth_scale)
            self.overflow_pixels += int(np.count_nonzero((raw == 0) & (np.nan_to_num(depth) > 0)))
        stem = f"{timestamp:.6f}"
        name = f"depth/{stem}.png"
        write_png(self._tmp / name, raw)
        if labels is not None:
            write_png(self._tmp / "labels" / f"{stem}.png", np.asarray(labels, dtype=np.uint16))
        self._index.append((timestamp, name))
        if optical2world is not None:
            self._poses.append((timestamp, np.asarray(optical2world, dtype=np.float64)))
        self._add_truth(truth, name)
        return name

    def add_scan(
        self,
        timestamp: float,
        ranges: npt.NDArray[np.floating[Any]],
        body2world: npt.NDArray[np.float64] | None = None,
        truth: FrameTruth | None = None,
    ) -> None:
        """Add one scan: ``ranges`` (N,) metres, inf = no return."""
        assert self._tmp is not None, "use SequenceWriter in a with block"
        if self.sensor.kind != "scan" or self.sensor.scan is None:
            message = "add_scan needs a scan sensor with a [scan] geometry"
            raise DatasetError(message)
        self._check_time(timestamp)
        r = np.asarray(ranges, dtype=np.float32)
        if r.shape != (self.sensor.scan.n_beams,):
            message = f"scan has {r.shape} ranges, the sensor has {self.sensor.scan.n_beams} beams"
            raise DatasetError(message)
        self._scans.append((timestamp, r))
        if body2world is not None:
            self._poses.append((timestamp, np.asarray(body2world, dtype=np.float64)))
        self._add_truth(truth, "scans.txt")

    def _finish(self, tmp: Path) -> None:
        if not self._index and not self._scans:
            message = f"{self.out}: no frames were written; not creating an empty sequence"
            raise DatasetError(message)
        if self.sensor.kind == "depth":
            lines = ["# depth maps", f"# file: '{self.out.name}'", "# timestamp filename"]
            lines += [f"{t:.6f} {name}" for t, name in self._index]
            (tmp / "depth.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
        else:
            lines = [
                "# 2-D scans",
                f"# file: '{self.out.name}'",
                "# timestamp range_0 ... range_N-1 (metres, inf = no return)",
            ]
            for t, r in self._scans:
                values = " ".join("inf" if not math.isfinite(v) else f"{v:.4f}" for v in r.tolist())
                lines.append(f"{t:.6f} {values}")
            (tmp / "scans.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
        if self._poses:
            frame = "camera optical frame" if self.sensor.kind == "depth" else "scanner body frame"
            lines = [
                "# ground truth trajectory",
                f"# {frame} -> world",
                "# timestamp tx ty tz qx qy qz qw",
            ]
            for t, pose in self._poses:
                q = matrix_to_quaternion(pose[:3, :3])
                tx, ty, tz = pose[:3, 3]
                lines.append(
                    f"{t:.6f} {tx:.6f} {ty:.6f} {tz:.6f} {q[0]:.7f} {q[1]:.7f} {q[2]:.7f} {q[3]:.7f}"
                )
            (tmp / "groundtruth.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
        if self._truth:
            text = "".join(json.dumps(entry, separators=(",", ":")) + "\n" for entry in self._truth)
            (tmp / "obstacles.jsonl").write_text(text, encoding="utf-8")
        labels = tmp / "labels"
        if labels.is_dir() and not any(labels.iterdir()):
            labels.rmdir()
        self.sensor.save(tmp / "sensor.toml")
        meta = dict(self.metadata)
        meta["frames"] = len(self._index) or len(self._scans)
        (tmp / "sequence.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        (tmp / OWNER_FILE).unlink()
        if self.out.exists():
            old = Path(
                tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".old", dir=self.out.parent)
            )
            old.rmdir()
            self.out.rename(old)
            tmp.rename(self.out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(self.out)


# -- reader -----------------------------------------------------------------------------


def _parse_index(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, whitespace-separated fields) of the non-comment lines of a file."""
    out = []
    with path.open(encoding="utf-8", errors="replace") as handle:
        for number, line in enumerate(handle, start=1):
            text = line.strip()
            if text and not text.startswith("#"):
                out.append((number, text.split()))
    return out


class TumSequence(FrameSource):
    """Frames of a sequence folder (TUM layout, depth or scans), in file order.

    Args:
        path: the folder.
        sensor: overrides ``sensor.toml`` (or the TUM defaults).
        skip_bad: skip and count bad frames (missing, truncated or undecodable PNGs,
            malformed or out-of-order lines) instead of raising.
        max_difference: seconds; a ground-truth pose farther in time from a frame is
            not attached to it.

        decode_threads: PNG decoding threads working ahead of the consumer, in order
            (OpenCV releases the GIL while it decodes, so decoding overlaps with what
            the caller does with each frame); at most ``2 * decode_threads`` frames are
            decoded ahead. None: :func:`default_decode_threads`; 0: decode each frame
            in the caller's thread when it is asked for.

    Each frame's ``meta`` holds ``file`` and ``line`` (where it came from), and where
    available ``optical2world`` / ``body2world`` (4, 4), ``truth``
    (:class:`datasets.truth.FrameTruth`) and ``labels`` (path of the label PNG).
    The frames, their order and the errors (and skips) are the same with any number of
    decoding threads.
    """

    kind = "tum"

    def __init__(
        self,
        path: str | Path,
        sensor: SensorDescription | None = None,
        skip_bad: bool = False,
        max_difference: float = DEFAULT_MAX_DIFFERENCE,
        decode_threads: int | None = None,
    ) -> None:
        folder = Path(path)
        super().__init__(str(folder), skip_bad)
        threads = default_decode_threads() if decode_threads is None else decode_threads
        check_integer("TumSequence.decode_threads", threads, low=0, high=64)
        self.decode_threads = int(threads)
        if not folder.is_dir():
            message = f"sequence folder not found: {str(folder)!r}"
            raise FileNotFoundError(message)
        self.folder = folder
        self.max_difference = max_difference
        depth_index = folder / "depth.txt"
        scan_index = folder / "scans.txt"
        if depth_index.is_file():
            self.index_file = depth_index
        elif scan_index.is_file():
            self.index_file = scan_index
        else:
            message = f"{folder}: neither depth.txt nor scans.txt; not a sequence folder"
            raise RecordingError(message)
        self._sensor = sensor or self._load_sensor()
        if self.index_file is scan_index and (
            self._sensor.kind != "scan" or self._sensor.scan is None
        ):
            message = (
                f"{folder}: scans.txt needs a sensor.toml with kind = 'scan' and a [scan] table"
            )
            raise RecordingError(message)
        if self.index_file is depth_index and self._sensor.kind != "depth":
            message = f"{folder}: depth.txt needs a depth sensor, sensor.toml says kind = {self._sensor.kind!r}"
            raise RecordingError(message)
        self._entries = self._read_entries()
        self._poses = self._read_groundtruth()
        self._truth = self._read_truth()

    # -- index files ----------------------------------------------------------------

    def _load_sensor(self) -> SensorDescription:
        file = self.folder / "sensor.toml"
        if file.is_file():
            try:
                return SensorDescription.load(file)
            except SensorFileError as exc:
                raise RecordingError(str(exc)) from exc
        return tum_sensor(self.folder)

    def _read_entries(self) -> list[tuple[int, float, list[str]]]:
        """(line, timestamp, rest of the fields) of the valid index lines."""
        name = self.index_file.name
        is_depth = name == "depth.txt"
        entries: list[tuple[int, float, list[str]]] = []
        last: tuple[int, float] | None = None
        for number, fields in _parse_index(self.index_file):
            where = f"{self.index_file} line {number}"
            if is_depth and len(fields) != 2:
                self._bad(where, f"expected 'timestamp filename', got {' '.join(fields)!r}")
                continue
            try:
                timestamp = float(fields[0])
            except ValueError:
                self._bad(where, f"timestamp {fields[0]!r} is not a number")
                continue
            if not math.isfinite(timestamp):
                self._bad(where, f"timestamp {fields[0]!r} is not finite")
                continue
            if last is not None and timestamp <= last[1]:
                self._bad(
                    where,
                    f"timestamp {fields[0]} is not after {last[1]:.6f} on line {last[0]} "
                    "(timestamps must increase)",
                )
                continue
            if is_depth:
                file = self.folder / fields[1]
                if not file.is_file():
                    self._bad(where, f"names {fields[1]!r}, which does not exist in {self.folder}")
                    continue
            else:
                assert self._sensor.scan is not None
                n = self._sensor.scan.n_beams
                if len(fields) != n + 1:
                    self._bad(
                        where, f"expected a timestamp and {n} ranges, got {len(fields) - 1} ranges"
                    )
                    continue
            entries.append((number, timestamp, fields[1:]))
            last = (number, timestamp)
        return entries

    def _read_groundtruth(self) -> tuple[npt.NDArray[np.float64], list[npt.NDArray[np.float64]]]:
        file = self.folder / "groundtruth.txt"
        times: list[float] = []
        poses: list[npt.NDArray[np.float64]] = []
        if not file.is_file():
            return np.zeros(0), poses
        for number, fields in _parse_index(file):
            where = f"{file} line {number}"
            try:
                values = [float(v) for v in fields]
            except ValueError:
                values = []
            if len(values) != 8 or not all(math.isfinite(v) for v in values):
                message = f"{where}: expected 'timestamp tx ty tz qx qy qz qw' (8 numbers), got {' '.join(fields)!r}"
                raise RecordingError(message)
            if np.linalg.norm(values[4:8]) < 1e-6:
                message = f"{where}: the quaternion (qx qy qz qw) is zero"
                raise RecordingError(message)
            times.append(values[0])
            poses.append(pose_matrix(values[1:]))
        order = np.argsort(times, kind="stable")
        return np.asarray(times)[order], [poses[i] for i in order]

    def _read_truth(self) -> dict[str, FrameTruth]:
        file = self.folder / "obstacles.jsonl"
        out: dict[str, FrameTruth] = {}
        if not file.is_file():
            return out
        with file.open(encoding="utf-8", errors="replace") as handle:
            for number, line in enumerate(handle, start=1):
                if not line.strip():
                    continue
                where = f"{file} line {number}"
                try:
                    data = json.loads(line)
                except json.JSONDecodeError as exc:
                    message = f"{where}: not valid JSON: {exc}"
                    raise RecordingError(message) from exc
                truth = FrameTruth.from_json(data, where)
                out[f"{truth.timestamp:.6f}"] = truth
        return out

    def _pose_at(self, timestamp: float) -> npt.NDArray[np.float64] | None:
        times, poses = self._poses
        if len(times) == 0:
            return None
        i = int(np.searchsorted(times, timestamp))
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(times) and (
                best is None or abs(times[j] - timestamp) < abs(times[best] - timestamp)
            ):
                best = j
        assert best is not None
        if abs(times[best] - timestamp) > self.max_difference:
            return None
        return poses[best]

    # -- FrameSource ----------------------------------------------------------------

    @property
    def sensor(self) -> SensorDescription:
        return self._sensor

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def timestamps(self) -> list[float]:
        """The frames' timestamps, seconds, as listed."""
        return [t for _, t, _ in self._entries]

    def _decoded(self) -> Generator[tuple[Callable[[], npt.NDArray[np.uint16]], Path]]:
        """Per depth entry, in order: a call that returns its decoded image (or raises
        what :func:`read_depth_png` raises), and the file. With decoding threads the
        images are decoded ahead in a bounded window."""
        files = [self.folder / fields[0] for _, _, fields in self._entries]
        if self.decode_threads == 0:
            for file in files:
                yield partial(read_depth_png, file), file
            return
        from concurrent.futures import Future, ThreadPoolExecutor

        window = 2 * self.decode_threads
        pool = ThreadPoolExecutor(self.decode_threads, thread_name_prefix="tum-decode")
        pending: deque[tuple[Future[npt.NDArray[np.uint16]], Path]] = deque()
        try:
            upcoming = iter(files)
            for file in islice(upcoming, window):
                pending.append((pool.submit(read_depth_png, file), file))
            while pending:
                future, file = pending.popleft()
                for ahead in islice(upcoming, 1):
                    pending.append((pool.submit(read_depth_png, ahead), ahead))
                yield future.result, file
        finally:
            # the consumer stopped (or failed): drop what was queued, wait for the rest
            pool.shutdown(wait=True, cancel_futures=True)

    def _frames(self) -> Iterator[Frame]:
        if self.index_file.name == "scans.txt":
            yield from self._scan_frames()
            return
        intr = self._sensor.intrinsics
        assert intr is not None
        with closing(self._decoded()) as decoded:  # its threads end with the iteration
            for index, ((number, timestamp, fields), (image, file)) in enumerate(
                zip(self._entries, decoded)
            ):
                where = f"{self.index_file} line {number}"
                try:
                    depth = image()
                except FileNotFoundError as exc:
                    self._bad(where, f"{fields[0]!r} disappeared while reading", exc)
                    continue
                except RecordingError as exc:
                    self._bad(where, str(exc), exc)
                    continue
                if depth.shape != (intr.height, intr.width):
                    self._bad(
                        where,
                        f"{fields[0]!r} is {depth.shape[1]}x{depth.shape[0]}, the sensor is "
                        f"{intr.width}x{intr.height}",
                    )
                    continue
                meta: dict[str, Any] = {"file": str(file), "line": number, "source": self.kind}
                pose = self._pose_at(timestamp)
                if pose is not None:
                    meta["optical2world"] = pose
                truth = self._truth.get(f"{timestamp:.6f}")
                if truth is not None:
                    meta["truth"] = truth
                labels = self.folder / "labels" / Path(fields[0]).name
                if labels.is_file():
                    meta["labels"] = str(labels)
                yield DepthFrame(
                    timestamp=timestamp, depth=depth, sensor=self._sensor, index=index, meta=meta
                )

    def _scan_frames(self) -> Iterator[Frame]:
        scan = self._sensor.scan
        assert scan is not None
        for index, (number, timestamp, fields) in enumerate(self._entries):
            where = f"{self.index_file} line {number}"
            try:
                ranges = np.array([float(v) for v in fields], dtype=np.float32)
            except ValueError as exc:
                self._bad(where, f"a range is not a number: {exc}", exc)
                continue
            meta: dict[str, Any] = {
                "file": str(self.index_file),
                "line": number,
                "source": self.kind,
            }
            pose = self._pose_at(timestamp)
            if pose is not None:
                meta["body2world"] = pose
            truth = self._truth.get(f"{timestamp:.6f}")
            if truth is not None:
                meta["truth"] = truth
            yield ScanFrame(
                timestamp=timestamp,
                ranges=ranges,
                angle_min=scan.angle_min,
                angle_increment=scan.angle_increment,
                range_min=self._sensor.min_range,
                range_max=self._sensor.max_range,
                sensor=self._sensor,
                index=index,
                meta=meta,
            )


def read_labels(frame: DepthFrame) -> npt.NDArray[np.uint16] | None:
    """The label image of a frame read from a rendered sequence (None if it has none)."""
    path = frame.meta.get("labels")
    return None if path is None else read_depth_png(Path(path))


__all__ = [
    "DEFAULT_MAX_DIFFERENCE",
    "FREIBURG_INTRINSICS",
    "TUM_DEPTH_SCALE",
    "OutputExistsError",
    "SequenceWriter",
    "TumSequence",
    "default_decode_threads",
    "depth_to_raw",
    "matrix_to_quaternion",
    "pose_matrix",
    "read_depth_png",
    "read_labels",
    "remove_stale_partials",
    "tum_sensor",
    "write_png",
]
