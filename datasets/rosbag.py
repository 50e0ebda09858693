"""ROS 1 and ROS 2 bags (``rosbags``, no ROS installation): scans, clouds and depth images.

Topics of these types become frames:

* ``sensor_msgs/LaserScan`` -> :class:`interfaces.frames.ScanFrame`;
* ``sensor_msgs/PointCloud2`` -> :class:`interfaces.frames.CloudFrame` (x, y, z in the
  message's frame; organized clouds keep their (H, W, 3) shape);
* ``sensor_msgs/Image`` (``16UC1``/``mono16`` millimetres per REP 118, ``32FC1``
  metres) and ``sensor_msgs/CompressedImage`` (``compressedDepth`` or PNG) ->
  :class:`interfaces.frames.DepthFrame`; intrinsics from the ``camera_info`` topic
  beside the image topic (or the ``sensor`` argument).

Sensor mounts come from static transforms: the bag's ``/tf_static`` topic, a ROS launch
file (``static_transform_publisher`` nodes, ROS 1 or ROS 2 XML) given as ``launch`` or
lying beside the bag with the same stem, or explicit ``mounts``. A sensor's mount is its
frame's pose in ``base_frame`` (default: the first of ``base_link``,
``base_footprint``, ``robot``, ``base`` the frames know, else the root below
``map``/``odom``/``world``).

Timestamps are the message header stamps (the bag's receive time when a stamp is zero).
"""

from __future__ import annotations

import math
import shlex
import struct
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import RecordingError, TopicNotFoundError
from datasets.reader import FrameSource, log
from interfaces.frames import CloudFrame, DepthFrame, Frame, ScanFrame
from interfaces.sensor import (
    OPTICAL2BODY,
    Intrinsics,
    Mount,
    ScanGeometry,
    SensorDescription,
    rpy_to_matrix,
)


class BagReadError(RecordingError):
    """A bag is damaged: from some message on, its records cannot be read."""


SCAN = "sensor_msgs/msg/LaserScan"
CLOUD = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_STATIC = "tf2_msgs/msg/TFMessage"
#: Message types read as frames.
FRAME_TYPES = (SCAN, CLOUD, IMAGE, COMPRESSED)
_BASE_NAMES = ("base_link", "base_footprint", "robot", "base")
_WORLD_NAMES = ("map", "odom", "world", "earth")

Transforms = dict[str, tuple[str, npt.NDArray[np.float64]]]


# -- static transforms --------------------------------------------------------------------


def _quaternion_matrix(qx: float, qy: float, qz: float, qw: float) -> npt.NDArray[np.float64]:
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if n < 1e-9:
        message = f"zero quaternion ({qx}, {qy}, {qz}, {qw})"
        raise ValueError(message)
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _transform(
    translation: Sequence[float], rotation: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def _static_args(args: list[str], where: str) -> tuple[str, str, npt.NDArray[np.float64]]:
    """(parent, child, child2parent) from ``static_transform_publisher`` arguments:
    ``x y z yaw pitch roll parent child [period_ms]``, ``x y z qx qy qz qw parent child
    [period_ms]`` (ROS 1 tf / tf2_ros, old ROS 2), or ROS 2's ``--x .. --yaw ..
    --frame-id parent --child-frame-id child``."""
    text = " ".join(args)
    try:
        if any(a.startswith("--") for a in args):
            named = {}
            for key, value in zip(args[::2], args[1::2]):
                if not key.startswith("--"):
                    raise ValueError(f"expected an --option before {value!r}")
                named[key[2:].replace("-", "_")] = value
            xyz = [float(named.get(k, 0.0)) for k in ("x", "y", "z")]
            if {"qx", "qy", "qz", "qw"} & set(named):
                q = [
                    float(named.get(k, 1.0 if k == "qw" else 0.0)) for k in ("qx", "qy", "qz", "qw")
                ]
                rotation = _quaternion_matrix(*q)
            else:
                rotation = rpy_to_matrix(
                    *(float(named.get(k, 0.0)) for k in ("roll", "pitch", "yaw"))
                )
            return named["frame_id"], named["child_frame_id"], _transform(xyz, rotation)
        numbers: list[float] = []
        for value in args:
            try:
                numbers.append(float(value))
            except ValueError:
                break
        rest = args[len(numbers) :]
        if len(numbers) in (6, 7) and len(rest) in (2, 3):
            if len(rest) == 3:
                float(rest[2])  # the ROS 1 tf period, milliseconds
            if len(numbers) == 6:
                yaw, pitch, roll = numbers[3:6]
                rotation = rpy_to_matrix(roll, pitch, yaw)
            else:
                rotation = _quaternion_matrix(*numbers[3:7])
            return rest[0], rest[1], _transform(numbers[:3], rotation)
    except (KeyError, ValueError) as exc:
        message = f"{where}: cannot read static transform arguments {text!r} ({exc})"
        raise RecordingError(message) from exc
    message = (
        f"{where}: static transform arguments {text!r}; expected "
        "'x y z yaw pitch roll parent child' or 'x y z qx qy qz qw parent child'"
    )
    raise RecordingError(message)


def _finite_static_args(args: list[str], where: str) -> tuple[str, str, npt.NDArray[np.float64]]:
    parent, child, child2parent = _static_args(args, where)
    if not np.all(np.isfinite(child2parent)):
        message = (
            f"{where}: static transform arguments {' '.join(args)!r} are not all finite numbers"
        )
        raise RecordingError(message)
    return parent, child, child2parent


def launch_transforms(path: str | Path) -> Transforms:
    """Static transforms of the ``static_transform_publisher`` nodes of a ROS launch
    file: child frame -> (parent frame, (4, 4) child -> parent)."""
    p = Path(path)
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        message = f"{p}: not valid launch XML ({exc})"
        raise RecordingError(message) from exc
    out: Transforms = {}
    for node in root.iter("node"):
        node_type = node.get("type") or node.get("exec") or ""
        if node_type != "static_transform_publisher":
            continue
        args = node.get("args", "")
        where = f"{p} node {node.get('name', '?')!r}"
        try:
            words = shlex.split(args)
        except ValueError as exc:
            message = f"{where}: cannot split args {args!r} ({exc})"
            raise RecordingError(message) from exc
        parent, child, child2parent = _finite_static_args(words, where)
        out[child] = (parent, child2parent)
    return out


def _tf_message_transforms(message: Any) -> Transforms:
    out: Transforms = {}
    for stamped in message.transforms:
        t = stamped.transform.translation
        q = stamped.transform.rotation
        out[stamped.child_frame_id.lstrip("/")] = (
            stamped.header.frame_id.lstrip("/"),
            _transform((t.x, t.y, t.z), _quaternion_matrix(q.x, q.y, q.z, q.w)),
        )
    return out


def choose_base_frame(transforms: Transforms) -> str | None:
    """The robot base frame of a transform tree (see the module doc), or None."""
    frames = set(transforms) | {parent for parent, _ in transforms.values()}
    for name in _BASE_NAMES:
        if name in frames:
            return name
    roots = sorted(f for f in frames if f not in transforms)
    for root in roots:
        if root in _WORLD_NAMES:
            children = sorted(c for c, (parent, _) in transforms.items() if parent == root)
            if len(children) == 1:
                return children[0]
    return roots[0] if len(roots) == 1 else None


def frame_to_base(transforms: Transforms, frame: str, base: str) -> npt.NDArray[np.float64] | None:
    """(4, 4) transform ``frame`` -> ``base`` through the tree, or None if unconnected."""

    def to_ancestors(name: str) -> dict[str, npt.NDArray[np.float64]]:
        # ancestor -> (name -> ancestor), nearest first
        chain = {name: np.eye(4)}
        current = np.eye(4)
        while name in transforms:
            parent, child2parent = transforms[name]
            if parent in chain:  # a loop: stop
                break
            current = child2parent @ current
            chain[parent] = current
            name = parent
        return chain

    up_frame = to_ancestors(frame.lstrip("/"))
    up_base = to_ancestors(base.lstrip("/"))
    for ancestor, frame2ancestor in up_frame.items():
        if ancestor in up_base:
            return np.asarray(np.linalg.inv(up_base[ancestor]) @ frame2ancestor)
    return None


def _mount_from_matrix(m: npt.NDArray[np.float64]) -> Mount:
    u, _, vt = np.linalg.svd(m[:3, :3])
    rotation = u @ vt  # re-orthonormalise rounding noise
    return Mount(
        float(m[0, 3]),
        float(m[1, 3]),
        float(m[2, 3]),
        tuple(tuple(float(v) for v in row) for row in rotation),
    )


# -- message decoding -----------------------------------------------------------------------

_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def cloud_points(msg: Any, where: str) -> npt.NDArray[np.float32]:
    """x, y, z of a PointCloud2: (H, W, 3) float32 if organized (height > 1), else (N, 3)."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        message = f"{where}: PointCloud2 lacks field(s) {missing!r} (has {sorted(fields)!r})"
        raise RecordingError(message)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for n in ("x", "y", "z"):
        f = fields[n]
        if f.datatype not in _FIELD_TYPES:
            message = f"{where}: PointCloud2 field {n!r} has unknown datatype {f.datatype!r}"
            raise RecordingError(message)
        names.append(n)
        formats.append(order + _FIELD_TYPES[f.datatype])
        offsets.append(f.offset)
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step}
    )
    data = np.asarray(msg.data, dtype=np.uint8)
    h, w = int(msg.height), int(msg.width)
    if msg.point_step <= 0 or msg.row_step < w * msg.point_step or len(data) < h * msg.row_step:
        message = (
            f"{where}: PointCloud2 of {h}x{w} points, point_step {msg.point_step}, row_step "
            f"{msg.row_step} needs {h * msg.row_step} bytes, has {len(data)}"
        )
        raise RecordingError(message)
    rows = data[: h * msg.row_step].reshape(h, msg.row_step)[:, : w * msg.point_step]
    structured = np.ascontiguousarray(rows).view(dtype).reshape(h, w)
    xyz = np.stack([structured[n].astype(np.float32) for n in names], axis=-1)
    return xyz if h > 1 else xyz.reshape(-1, 3)


def image_depth(msg: Any, where: str) -> npt.NDArray[Any]:
    """(H, W) uint16 millimetres or float32 metres of a sensor_msgs/Image."""
    encoding = msg.encoding.lower()
    types = {
        "16uc1": ">u2" if msg.is_bigendian else "<u2",
        "mono16": ">u2" if msg.is_bigendian else "<u2",
        "32fc1": ">f4" if msg.is_bigendian else "<f4",
    }
    if encoding not in types:
        message = f"{where}: image encoding {msg.encoding!r} is not a depth encoding (16UC1, mono16, 32FC1)"
        raise RecordingError(message)
    dtype = np.dtype(types[encoding])
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * dtype.itemsize or len(data) < h * step:
        message = f"{where}: image {w}x{h} with step {step} needs {h * step} bytes, has {len(data)}"
        raise RecordingError(message)
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    image = np.ascontiguousarray(rows).view(dtype).reshape(h, w)
    return image.astype(np.uint16 if dtype.kind == "u" else np.float32)


def compressed_depth(msg: Any, where: str) -> npt.NDArray[Any]:
    """(H, W) depth of a sensor_msgs/CompressedImage: ``compressedDepth`` (a 12-byte
    header, then a PNG; 32FC1 as quantised inverse depth) or a plain 16-bit PNG."""
    import cv2

    fmt = msg.format.lower()
    data = np.asarray(msg.data, dtype=np.uint8)
    if "compresseddepth" in fmt:
        header, payload = data[:12], data[12:]
    else:
        header, payload = None, data
    image = cv2.imdecode(payload, cv2.IMREAD_UNCHANGED)
    if image is None:
        message = f"{where}: compressed image ({msg.format!r}) cannot be decoded"
        raise RecordingError(message)
    if image.ndim != 2:
        message = (
            f"{where}: compressed image ({msg.format!r}) has {image.shape[2]} channels, expected 1"
        )
        raise RecordingError(message)
    if fmt.startswith("32fc1") and header is not None:
        quant_a, quant_b = np.frombuffer(header[4:12].tobytes(), dtype="<f4")
        raw = image.astype(np.float32)
        with np.errstate(divide="ignore"):
            depth = np.where(raw > 0, quant_a / (raw - quant_b), 0.0)
        return depth.astype(np.float32)
    if image.dtype != np.uint16:
        message = (
            f"{where}: compressed image ({msg.format!r}) is {image.dtype}, expected 16-bit depth"
        )
        raise RecordingError(message)
    return image


def _stamp(msg: Any, bag_time_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None:
        s = header.stamp.sec + header.stamp.nanosec * 1e-9
        if s > 0:
            return float(s)
    return bag_time_ns * 1e-9


# -- the reader -----------------------------------------------------------------------------


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.LATEST)


class RosbagSource(FrameSource):
    """Frames from a ROS 1 bag (``.bag``), a ROS 2 bag folder, or a ``.db3`` / ``.mcap``.

    Args:
        path: the bag.
        topics: topics to read (default: every topic of a frame type).
        sensor: a sensor description for every topic (overrides what the bag says,
            e.g. intrinsics of images without ``camera_info``).
        mounts: frame id (or topic) -> mount, overriding the transforms.
        launch: a launch file with static transforms (default: ``<bag stem>.launch``
            beside the bag, when it exists).
        base_frame: the robot base frame for mounts (default: see the module doc).
        skip_bad: skip and count undecodable or out-of-order messages instead of raising.

    Frame ``meta`` holds ``topic``, ``frame_id``, ``file`` and ``message`` (the index of
    the message in its topic).
    """

    kind = "rosbag"

    def __init__(
        self,
        path: str | Path,
        topics: Sequence[str] | None = None,
        sensor: SensorDescription | None = None,
        mounts: Mapping[str, Mount] | None = None,
        launch: str | Path | None = None,
        base_frame: str | None = None,
        skip_bad: bool = False,
    ) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError

        p = Path(path)
        super().__init__(str(p), skip_bad)
        if not p.exists():
            message = f"bag not found: {str(p)!r}"
            raise FileNotFoundError(message)
        self.bag = p
        self._override = sensor
        self._mounts = dict(mounts or {})
        try:
            self._reader = AnyReader([p], default_typestore=_typestore())
            self._reader.open()
        except (AnyReaderError, OSError, ValueError, struct.error) as exc:
            message = f"{p}: cannot open as a ROS bag ({exc})"
            raise RecordingError(message) from exc
        self._connections_all = list(self._reader.connections)
        available = {c.topic: c.msgtype for c in self._connections_all}
        frame_topics = sorted(t for t, m in available.items() if m in FRAME_TYPES)
        if topics:
            wanted = list(dict.fromkeys(topics))
            for topic in wanted:
                if topic not in available:
                    listing = (
                        ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
                    )
                    message = f"{p}: no topic {topic!r} in this bag; topics: {listing}"
                    raise TopicNotFoundError(message)
                if available[topic] not in FRAME_TYPES:
                    message = (
                        f"{p}: topic {topic!r} is {available[topic]}, not one of "
                        f"{', '.join(FRAME_TYPES)}"
                    )
                    raise RecordingError(message)
        else:
            wanted = frame_topics
            if not wanted:
                listing = ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
                message = f"{p}: no LaserScan, PointCloud2 or depth Image topic; topics: {listing}"
                raise TopicNotFoundError(message)
        self.topics = wanted
        self._connections = [c for c in self._connections_all if c.topic in wanted]
        self._transforms = self._read_transforms(launch)
        self.base_frame = base_frame or choose_base_frame(self._transforms)
        self._camera_info = self._read_camera_info()
        self._sensors: dict[str, SensorDescription] = {}
        self._counts = {c.topic: c.msgcount for c in self._connections}

    # -- set-up ---------------------------------------------------------------------

    def _read_transforms(self, launch: str | Path | None) -> Transforms:
        transforms: Transforms = {}
        for c in self._connections_all:
            if c.msgtype == TF_STATIC and c.topic.endswith("tf_static"):
                for conn, _, raw in self._messages([c], c.topic):
                    transforms.update(
                        _tf_message_transforms(self._reader.deserialize(raw, conn.msgtype))
                    )
        launch_file = Path(launch) if launch is not None else self.bag.with_suffix(".launch")
        if launch is not None and not launch_file.is_file():
            message = f"launch file not found: {str(launch_file)!r}"
            raise FileNotFoundError(message)
        if launch_file.is_file():
            transforms.update(launch_transforms(launch_file))
        return transforms

    def _read_camera_info(self) -> dict[str, Any]:
        """Topic namespace -> first CameraInfo message."""
        out: dict[str, Any] = {}
        for c in self._connections_all:
            if c.msgtype == CAMERA_INFO:
                namespace = c.topic.rsplit("/", 1)[0]
                for conn, _, raw in self._messages([c], c.topic):
                    out.setdefault(namespace, self._reader.deserialize(raw, conn.msgtype))
                    break
        return out

    def _mount(self, topic: str, frame_id: str) -> Mount | None:
        for key in (topic, frame_id, frame_id.lstrip("/")):
            if key in self._mounts:
                return self._mounts[key]
        if self.base_frame is None or not frame_id:
            return None
        m = frame_to_base(self._transforms, frame_id, self.base_frame)
        return None if m is None else _mount_from_matrix(m)

    def _sensor_for(self, topic: str, msgtype: str, msg: Any, where: str) -> SensorDescription:
        if topic in self._sensors:
            return self._sensors[topic]
        frame_id = getattr(getattr(msg, "header", None), "frame_id", "") or ""
        if self._override is not None:
            sensor = self._override
        elif msgtype == SCAN:
            mount = self._mount(topic, frame_id)
            sensor = SensorDescription(
                kind="scan",
                min_range=max(0.0, float(msg.range_min)),
                max_range=float(msg.range_max) if msg.range_max > msg.range_min else math.inf,
                mount=mount,
                ground="known" if mount is not None else "auto",
                scan=ScanGeometry(
                    float(msg.angle_min), float(msg.angle_increment), len(msg.ranges)
                ),
                name=topic,
            )
        elif msgtype == CLOUD:
            mount = self._mount(topic, frame_id)
            intrinsics = None
            sensor = SensorDescription(
                kind="cloud",
                intrinsics=intrinsics,
                min_range=0.0,
                max_range=math.inf,
                mount=mount,
                ground="known" if mount is not None else "auto",
                name=topic,
            )
        else:
            namespace = topic.rsplit("/", 1)[0]
            while namespace and namespace not in self._camera_info:
                namespace = namespace.rsplit("/", 1)[0]
            info = self._camera_info.get(namespace)
            if info is None:
                message = (
                    f"{where}: no sensor_msgs/CameraInfo topic beside {topic!r} for the intrinsics; "
                    "pass a sensor description"
                )
                raise RecordingError(message)
            k = np.asarray(
                getattr(info, "k", None) if hasattr(info, "k") else info.K, dtype=np.float64
            ).reshape(3, 3)
            optical = self._mount(topic, frame_id)
            mount = None
            if optical is not None:
                # image frames are optical frames (REP 103): body = optical rotated back
                r = np.asarray(optical.rotation) @ OPTICAL2BODY.T
                mount = _mount_from_matrix(_transform((optical.x, optical.y, optical.z), r))
            sensor = SensorDescription(
                kind="depth",
                intrinsics=Intrinsics(
                    int(info.width), int(info.height), k[0, 0], k[1, 1], k[0, 2], k[1, 2]
                ),
                depth_scale=1000.0,
                min_range=0.1,
                max_range=10.0,
                mount=mount,
                ground="known" if mount is not None else "auto",
                name=topic,
            )
        if sensor.mount is None and sensor is not self._override:
            log.info(
                "%s: no mount for topic %s (frame %r); ground = 'auto'", self.bag, topic, frame_id
            )
        self._sensors[topic] = sensor
        return sensor

    # -- FrameSource ----------------------------------------------------------------

    @property
    def sensor(self) -> SensorDescription | None:
        if not self._sensors:
            # read one message of the first topic to build its description
            for _ in self._first_frames():
                break
        return next(iter(self._sensors.values()), None)

    @property
    def sensors(self) -> dict[str, SensorDescription]:
        if len(self._sensors) < len(self.topics):
            for _ in self._first_frames():
                pass
        return dict(self._sensors)

    def _first_frames(self) -> Iterator[None]:
        for c in self._connections:
            if c.topic in self._sensors:
                continue
            for conn, _, raw in self._messages([c], c.topic):
                msg = self._reader.deserialize(raw, conn.msgtype)
                self._sensor_for(c.topic, c.msgtype, msg, f"{self.bag} topic {c.topic}")
                break
            yield None

    def __len__(self) -> int:
        return int(sum(self._counts.values()))

    def close(self) -> None:
        was_open = not self._closed
        super().close()  # running iterations first: they read from the bag
        if was_open:
            self._reader.close()

    def _messages(self, connections: Sequence[Any], what: str) -> Iterator[tuple[Any, int, bytes]]:
        """``(connection, bag time, raw bytes)`` of ``connections`` in bag order, as the
        rosbags reader gives them; a damaged bag (rosbags' ``ReaderError``, or a record
        that cannot be unpacked) raises :class:`BagReadError` naming the bag, how many
        messages of ``what`` were read and why."""
        messages = self._reader.messages(connections=connections)
        n = 0
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except Exception as exc:  # rosbags raises ReaderError, struct.error, ...
                message = (
                    f"{self.bag}: damaged after {n} messages of {what}, the rest cannot be "
                    f"read ({type(exc).__name__}: {exc})"
                )
                raise BagReadError(message) from exc
            n += 1
            yield item

    def _frames(self) -> Iterator[Frame]:
        counters = dict.fromkeys(self.topics, 0)
        try:
            yield from self._frames_of(counters)
        except BagReadError as exc:
            # nothing after the damage can be read: with skip_bad, one skip for the rest
            done = sum(counters.values())
            total = len(self)
            where = f"{self.bag} message {done} (of {total} on {', '.join(self.topics)})"
            reason = str(exc).removeprefix(f"{self.bag}: ")
            self._bad(where, f"{reason}; the remaining {total - done} messages are skipped", exc)

    def _frames_of(self, counters: dict[str, int]) -> Iterator[Frame]:
        last: dict[str, float] = {}
        index = 0
        for conn, bag_time, raw in self._messages(self._connections, ", ".join(self.topics)):
            topic = conn.topic
            n = counters[topic]
            counters[topic] += 1
            where = f"{self.bag} topic {topic} message {n}"
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # rosbags raises several types for bad bytes
                self._bad(where, f"cannot be deserialised as {conn.msgtype} ({exc})", exc)
                continue
            stamp = _stamp(msg, bag_time)
            if topic in last and stamp < last[topic]:
                self._bad(
                    where,
                    f"timestamp {stamp:.6f} is before the previous message's {last[topic]:.6f}",
                )
                continue
            try:
                frame = self._frame(conn.msgtype, topic, msg, stamp, index, where, n)
            except RecordingError as exc:
                self._bad(where, str(exc).removeprefix(f"{where}: "), exc)
                continue
            last[topic] = stamp
            index += 1
            yield frame

    def _frame(
        self, msgtype: str, topic: str, msg: Any, stamp: float, index: int, where: str, n: int
    ) -> Frame:
        sensor = self._sensor_for(topic, msgtype, msg, where)
        frame_id = getattr(msg.header, "frame_id", "")
        meta = {
            "topic": topic,
            "frame_id": frame_id,
            "file": str(self.bag),
            "message": n,
            "source": self.kind,
        }
        if msgtype == SCAN:
            ranges = np.asarray(msg.ranges, dtype=np.float32)
            if sensor.scan is not None and len(ranges) != sensor.scan.n_beams:
                message = f"{where}: {len(ranges)} ranges, the topic's first scan had {sensor.scan.n_beams}"
                raise RecordingError(message)
            return ScanFrame(
                timestamp=stamp,
                ranges=ranges,
                angle_min=float(msg.angle_min),
                angle_increment=float(msg.angle_increment),
                range_min=float(msg.range_min),
                range_max=float(msg.range_max),
                sensor=sensor,
                index=index,
                meta=meta,
            )
        if msgtype == CLOUD:
            meta["frame"] = "body"
            return CloudFrame(
                timestamp=stamp,
                points=cloud_points(msg, where),
                sensor=sensor,
                index=index,
                meta=meta,
            )
        depth = image_depth(msg, where) if msgtype == IMAGE else compressed_depth(msg, where)
        intr = sensor.intrinsics
        if intr is not None and depth.shape != (intr.height, intr.width):
            message = f"{where}: image is {depth.shape[1]}x{depth.shape[0]}, the camera is {intr.width}x{intr.height}"
            raise RecordingError(message)
        return DepthFrame(timestamp=stamp, depth=depth, sensor=sensor, index=index, meta=meta)


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> message type of a bag (to tell RealSense recordings from others)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    try:
        with AnyReader([Path(path)], default_typestore=_typestore()) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except (AnyReaderError, OSError, ValueError, struct.error) as exc:
        message = f"{path}: cannot open as a ROS bag ({exc})"
        raise RecordingError(message) from exc


__all__ = [
    "FRAME_TYPES",
    "BagReadError",
    "RosbagSource",
    "bag_topics",
    "choose_base_frame",
    "cloud_points",
    "compressed_depth",
    "frame_to_base",
    "image_depth",
    "launch_transforms",
]
