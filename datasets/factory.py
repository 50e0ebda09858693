"""``open_source``: one entry point that picks the reader for a path.

=====================================  ==========================================
what ``spec`` is                       reader
=====================================  ==========================================
folder with ``depth.txt``/``scans.txt``  :class:`datasets.tum.TumSequence` (TUM
                                       downloads and rendered sequences)
folder with ``metadata.yaml``          :class:`datasets.rosbag.RosbagSource` (ROS 2)
folder of depth images                 :class:`datasets.images.ImageSource`
``.png .tif .tiff .pgm .npy`` file     :class:`datasets.images.ImageSource`
``.bag`` / ``.db3`` RealSense recording  :class:`datasets.realsense.RealSenseBag`
``.bag`` / ``.db3`` / ``.mcap`` other    :class:`datasets.rosbag.RosbagSource`
scene file (``.toml``/``.json``) or a    :class:`datasets.synthetic.RenderedSource`
shipped scene's name (``office``)      (rendered on the fly, straight path)
=====================================  ==========================================

Every reader is a context manager and an iterator of timestamped
:class:`~interfaces.frames.DepthFrame`, :class:`~interfaces.frames.CloudFrame` or
:class:`~interfaces.frames.ScanFrame`, each carrying its sensor description::

    from datasets.factory import open_source

    with open_source("rgbd_dataset_freiburg1_xyz", skip_bad=True) as frames:
        for frame in frames:
            ...
        print(frames.report())
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from datasets.errors import RecordingError
from datasets.images import IMAGE_SUFFIXES, ImageSource
from datasets.reader import FrameSource
from datasets.sensor_models import DepthNoise, ScanNoise, SensorPreset, load_preset
from interfaces.sensor import Mount, SensorDescription

_BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def _sensor(sensor: SensorDescription | str | Path | None) -> SensorDescription | None:
    if sensor is None or isinstance(sensor, SensorDescription):
        return sensor
    return load_preset(sensor).sensor


def describe(spec: str | Path) -> str:
    """The kind of reader :func:`open_source` would use for ``spec`` (without opening it):
    ``tum``, ``rosbag``, ``realsense``, ``images`` or ``render``."""
    path = Path(spec)
    if path.is_dir():
        if (path / "depth.txt").is_file() or (path / "scans.txt").is_file():
            return "tum"
        if (path / "metadata.yaml").is_file():
            return "rosbag"
        if any(f.suffix.lower() in IMAGE_SUFFIXES for f in path.iterdir() if f.is_file()):
            return "images"
        message = (
            f"{path}: not a sequence (no depth.txt or scans.txt), ROS 2 bag (no metadata.yaml) "
            f"or folder of depth images ({', '.join(IMAGE_SUFFIXES)})"
        )
        raise RecordingError(message)
    suffix = path.suffix.lower()
    if path.is_file():
        if suffix in IMAGE_SUFFIXES:
            return "images"
        if suffix in _BAG_SUFFIXES:
            from datasets.realsense import is_realsense_recording
            from datasets.rosbag import bag_topics

            if suffix != ".mcap" and is_realsense_recording(bag_topics(path)):
                return "realsense"
            return "rosbag"
        if suffix in (".toml", ".json"):
            return "render"
        message = (
            f"{path}: unknown kind of recording; expected a sequence folder, a bag "
            f"({', '.join(_BAG_SUFFIXES)}), a depth image ({', '.join(IMAGE_SUFFIXES)}) or a scene file"
        )
        raise RecordingError(message)
    from datasets.scene import resolve_scene_path

    resolve_scene_path(spec)  # raises FileNotFoundError naming the path
    return "render"


def open_source(
    spec: str | Path,
    sensor: SensorDescription | str | Path | None = None,
    topics: Sequence[str] | None = None,
    skip_bad: bool = False,
    topic: str | None = None,
    mount: Mount | None = None,
    launch: str | Path | None = None,
    base_frame: str | None = None,
    depth_scale: float | None = None,
    seed: int = 0,
) -> FrameSource:
    """Open a recording, sequence, image or scene as an iterator of frames.

    Args:
        spec: what to read (see the module doc).
        sensor: a sensor description, a sensor TOML file or a preset name; overrides
            what the recording says (for scenes: the rendering preset, default
            ``kinect``).
        topics: bag topics to read (default: all frame topics).
        skip_bad: skip and count bad frames instead of raising.
        topic: one bag topic (the same as ``topics=[topic]``).
        mount: where a RealSense camera sat on the robot.
        launch: a ROS launch file with static transforms (bags).
        base_frame: the robot base frame of a bag's transforms.
        depth_scale: raw units per metre of depth images.
        seed: noise seed for rendered scenes.
    """
    if topic is not None:
        topics = [*(topics or ()), topic]
    kind = describe(spec)
    if kind == "tum":
        from datasets.tum import TumSequence

        return TumSequence(spec, sensor=_sensor(sensor), skip_bad=skip_bad)
    if kind == "images":
        return ImageSource(spec, sensor=_sensor(sensor), depth_scale=depth_scale, skip_bad=skip_bad)
    if kind == "realsense":
        from datasets.realsense import RealSenseBag

        if topics:
            message = (
                f"{spec}: a RealSense recording is read through librealsense; topics do not apply"
            )
            raise RecordingError(message)
        return RealSenseBag(spec, mount=mount, skip_bad=skip_bad)
    if kind == "rosbag":
        from datasets.rosbag import RosbagSource

        return RosbagSource(
            spec,
            topics=topics,
            sensor=_sensor(sensor),
            launch=launch,
            base_frame=base_frame,
            skip_bad=skip_bad,
        )
    from datasets.scene import load_scene
    from datasets.synthetic import RenderedSource

    if isinstance(sensor, SensorDescription):
        # a bare sensor description renders without noise
        preset = SensorPreset(sensor, ScanNoise() if sensor.kind == "scan" else DepthNoise())
    else:
        preset = load_preset(sensor if sensor is not None else "kinect")
    return RenderedSource(load_scene(spec), preset, seed=seed)


__all__ = ["describe", "open_source"]
