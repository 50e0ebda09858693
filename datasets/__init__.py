"""Scenes and recordings: where WallGuard's frames come from.

* :func:`open_source` (``datasets.factory``) is the one entry point for reading: a TUM
  sequence folder, a depth image or folder of them, a RealSense ``.bag``/``.db3``, a
  ROS 1 or ROS 2 bag, or a scene rendered on the fly; it returns a context manager that
  iterates timestamped frames (``interfaces.frames``), each with its sensor description.
* Scenes: the file format (``datasets.scene``), exact geometry and clearance
  (``datasets.geometry``), meshes (``datasets.meshes``), the shipped scenes
  (``datasets/scenes``).
* Synthetic sequences: ray casting (``datasets.render``), sensor noise presets
  (``datasets.sensor_models``, ``datasets/sensors``), ground truth (``datasets.truth``),
  trajectories (``datasets.trajectory``), rendering to disk (``datasets.synthetic``,
  ``wallguard render``).
* Readers, one module per source: ``tum``, ``images``, ``realsense``, ``rosbag``.

Heavy dependencies (Open3D, OpenCV, python-fcl, rosbags, pyrealsense2) load only when
a function needs them.
"""

from datasets.errors import (
    DatasetError,
    RecordingError,
    RenderError,
    SceneFileError,
    SensorPresetError,
    TopicNotFoundError,
)
from datasets.factory import describe, open_source
from datasets.reader import FrameSource, Skip
from datasets.render import LABEL_FLOOR, LABEL_NONE, LABEL_OBSTACLE0, SceneRenderer
from datasets.scene import load_scene, scene_from_dict, scene_to_dict, shipped_scene
from datasets.sensor_models import DepthNoise, ScanNoise, SensorPreset, load_preset, preset_names
from datasets.synthetic import RenderedSource, render_frames, write_sequence
from datasets.truth import FrameTruth, GroundTruth, ObstacleTruth
from datasets.tum import SequenceWriter, TumSequence

__all__ = [
    "LABEL_FLOOR",
    "LABEL_NONE",
    "LABEL_OBSTACLE0",
    "DatasetError",
    "DepthNoise",
    "FrameSource",
    "FrameTruth",
    "GroundTruth",
    "ObstacleTruth",
    "RecordingError",
    "RenderError",
    "RenderedSource",
    "ScanNoise",
    "SceneFileError",
    "SceneRenderer",
    "SensorPreset",
    "SensorPresetError",
    "SequenceWriter",
    "Skip",
    "TopicNotFoundError",
    "TumSequence",
    "describe",
    "load_preset",
    "load_scene",
    "open_source",
    "preset_names",
    "render_frames",
    "scene_from_dict",
    "scene_to_dict",
    "shipped_scene",
    "write_sequence",
]
