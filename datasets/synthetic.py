"""Synthetic sequences: a scene rendered along a trajectory, with noise and ground truth.

:func:`sense_depth` is what a depth camera delivers at one robot pose (the exact render
and the preset's noise model applied; :func:`raw_depth` quantises it to the camera's
integer units): :func:`render_frames` and the application's live synthetic camera both
go through it. :func:`render_frames` yields, per robot state, the exact render, the sensor-like frame
(the preset's noise model applied with one seeded generator, so a seed reproduces a
sequence exactly) and the frame's ground truth. :func:`write_sequence` stores them in
the TUM layout (:mod:`datasets.tum`); :class:`RenderedSource` reads them as frames
without touching the disk.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from datasets.errors import RenderError
from datasets.reader import FrameSource
from datasets.render import DepthRender, ScanRender, SceneRenderer
from datasets.sensor_models import DepthNoise, ScanNoise, SensorPreset, noise_to_dict
from datasets.truth import FrameTruth, GroundTruth
from datasets.tum import SequenceWriter, depth_to_raw
from interfaces.frames import DepthFrame, Frame, ScanFrame
from interfaces.scene import Scene
from interfaces.sensor import SensorDescription
from interfaces.state import RobotState


@dataclass(frozen=True, slots=True, eq=False)
class RenderedFrame:
    """One rendered frame.

    Attributes:
        state: the robot state (world frame) the frame was rendered at.
        frame: the sensor-like frame (depth in float32 metres, 0 = no data; or ranges
            in metres, inf = no return), carrying the sensor description.
        exact: the exact render (depth or scan, with labels).
        truth: the ground truth at ``state``.
    """

    state: RobotState
    frame: DepthFrame | ScanFrame
    exact: DepthRender | ScanRender
    truth: FrameTruth


def sense_depth(
    renderer: SceneRenderer,
    sensor: SensorDescription,
    noise: DepthNoise,
    state: RobotState,
    rng: np.random.Generator,
) -> tuple[DepthRender, npt.NDArray[np.float32]]:
    """What a depth camera on the robot at ``state`` delivers: the exact render and the
    sensor-like image.

    The noise model is applied with ``rng`` (``DepthNoise()`` applies only the range
    limits); incidence cosines are rendered only when the model's grazing-angle holes
    need them. Returns the exact :class:`DepthRender` (labels, optical2world) and the
    (H, W) float32 depth in metres, 0 = no data; :func:`raw_depth` turns it into the
    camera's integer units.
    """
    need_cos = noise.grazing_start < math.pi / 2
    exact = renderer.depth(sensor, state, incidence=need_cos)
    depth = noise.apply(exact.depth, sensor, rng, exact.incidence_cos if need_cos else None)
    return exact, depth


def raw_depth(depth: npt.NDArray[np.float32], sensor: SensorDescription) -> npt.NDArray[np.uint16]:
    """(H, W) metres -> uint16 raw units of ``sensor`` (``depth_scale`` per metre, rounded;
    no data and depths beyond the 16-bit range are 0), as a camera or a PNG holds them."""
    return depth_to_raw(depth, sensor.depth_scale)


def check_seed(seed: object) -> int:
    """``seed`` as an int for ``np.random.default_rng``, or :class:`RenderError`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        message = f"the noise seed must be an integer >= 0, got {seed!r}"
        raise RenderError(message)
    return int(seed)


def render_frames(
    scene: Scene,
    preset: SensorPreset,
    trajectory: Sequence[RobotState],
    seed: int = 0,
    renderer: SceneRenderer | None = None,
) -> Iterator[RenderedFrame]:
    """Render ``scene`` as ``preset``'s sensor sees it from each state of ``trajectory``."""
    if not trajectory:
        message = "the trajectory has no states to render"
        raise RenderError(message)
    sensor = preset.sensor
    if sensor.mount is None:
        message = f"sensor {sensor.name!r} has no [mount]: cannot place it on the robot"
        raise RenderError(message)
    renderer = renderer or SceneRenderer(scene)
    truth = GroundTruth(scene)
    rng = np.random.default_rng(check_seed(seed))
    noise = preset.noise
    for index, state in enumerate(trajectory):
        meta: dict[str, Any] = {"source": "render", "scene": scene.name}
        if sensor.kind == "depth":
            assert isinstance(noise, DepthNoise)
            exact_depth, depth = sense_depth(renderer, sensor, noise, state, rng)
            meta["optical2world"] = exact_depth.optical2world
            frame_truth = truth.frame(state, index, exact_depth.labels)
            meta["truth"] = frame_truth
            frame: DepthFrame | ScanFrame = DepthFrame(
                timestamp=state.t, depth=depth, sensor=sensor, index=index, meta=meta
            )
            yield RenderedFrame(state, frame, exact_depth, frame_truth)
        elif sensor.kind == "scan":
            assert isinstance(noise, ScanNoise) and sensor.scan is not None
            exact_scan = renderer.scan(sensor, state)
            ranges = noise.apply(exact_scan.ranges, sensor, rng)
            meta["body2world"] = exact_scan.body2world
            frame_truth = truth.frame(state, index, exact_scan.labels)
            meta["truth"] = frame_truth
            frame = ScanFrame(
                timestamp=state.t,
                ranges=ranges,
                angle_min=sensor.scan.angle_min,
                angle_increment=sensor.scan.angle_increment,
                range_min=sensor.min_range,
                range_max=sensor.max_range,
                sensor=sensor,
                index=index,
                meta=meta,
            )
            yield RenderedFrame(state, frame, exact_scan, frame_truth)
        else:
            message = f"cannot render a {sensor.kind!r} sensor; use a 'depth' or 'scan' sensor"
            raise RenderError(message)


def write_sequence(
    out: str | Path,
    scene: Scene,
    preset: SensorPreset,
    trajectory: Sequence[RobotState],
    seed: int = 0,
    overwrite: bool = False,
    metadata: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> Path:
    """Render and write a sequence folder atomically (see :class:`datasets.tum.SequenceWriter`).

    ``progress`` is called with the number of frames written so far.
    """
    from datasets.scene import scene_to_dict

    meta: dict[str, Any] = {
        "generator": "wallguard render",
        "scene": scene.source or scene.name,
        "scene_data": scene_to_dict(scene),
        "sensor": preset.sensor.name,
        "noise": noise_to_dict(preset.noise),
        "seed": seed,
        "labels": {"none": 0, "floor": 1, "obstacle_k": "2 + k"},
    }
    meta.update(metadata or {})
    with SequenceWriter(out, preset.sensor, overwrite=overwrite, metadata=meta) as writer:
        for n, rendered in enumerate(render_frames(scene, preset, trajectory, seed), start=1):
            frame = rendered.frame
            if isinstance(frame, DepthFrame):
                assert isinstance(rendered.exact, DepthRender)
                writer.add_depth(
                    frame.timestamp,
                    frame.depth,
                    optical2world=rendered.exact.optical2world,
                    labels=rendered.exact.labels,
                    truth=rendered.truth,
                )
            else:
                assert isinstance(rendered.exact, ScanRender)
                writer.add_scan(
                    frame.timestamp,
                    frame.ranges,
                    body2world=rendered.exact.body2world,
                    truth=rendered.truth,
                )
            if progress is not None:
                progress(n)
    return Path(out)


class RenderedSource(FrameSource):
    """Frames rendered on the fly from a scene along a trajectory (nothing on disk).

    Args:
        scene: the scene.
        preset: the sensor and its noise model.
        trajectory: robot states to render at (default: the scene's straight path at
            30 frames/s, :func:`datasets.trajectory.straight_trajectory`).
        seed: seeds the noise.
    """

    kind = "render"

    def __init__(
        self,
        scene: Scene,
        preset: SensorPreset,
        trajectory: Sequence[RobotState] | None = None,
        seed: int = 0,
    ) -> None:
        from datasets.trajectory import straight_trajectory

        super().__init__(scene.source or scene.name)
        self.scene = scene
        self.preset = preset
        self.trajectory = (
            tuple(trajectory) if trajectory is not None else straight_trajectory(scene)
        )
        self.seed = seed

    @property
    def sensor(self) -> SensorDescription:
        return self.preset.sensor

    def __len__(self) -> int:
        return len(self.trajectory)

    def _frames(self) -> Iterator[Frame]:
        for rendered in render_frames(self.scene, self.preset, self.trajectory, self.seed):
            yield rendered.frame


__all__ = [
    "RenderedFrame",
    "RenderedSource",
    "check_seed",
    "raw_depth",
    "render_frames",
    "sense_depth",
    "write_sequence",
]
