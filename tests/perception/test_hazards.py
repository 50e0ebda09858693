"""Immediate hazards: a real obstacle brakes on the first frame it is seen; a speckle, a
few-pixel flicker or a noisy empty corridor never does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from datasets.scene import scene_from_dict
from datasets.sensor_models import load_preset, preset_names
from interfaces.frames import DepthFrame
from interfaces.scene import Scene
from perception.errors import ParameterError
from perception.hazards import HazardParams
from perception.params import PerceptionParams
from perception.pipeline import Pipeline
from wallguard.runtime.frame_sources import SceneCamera

DEPTH_PRESETS = [name for name in preset_names() if load_preset(name).sensor.kind == "depth"]

WALLS = [
    {"kind": "box", "center": [4.0, 1.2], "size": [10.0, 0.1], "height": 1.0},
    {"kind": "box", "center": [4.0, -1.2], "size": [10.0, 0.1], "height": 1.0},
]


def _corridor(extra: list[dict] | None = None) -> Scene:
    return scene_from_dict({"robot": {"goal": [8.0, 0.0]}, "obstacles": WALLS + (extra or [])})


def _camera(scene: Scene, preset: str, seed: int, speckles: float = 0.0) -> SceneCamera:
    camera = SceneCamera(scene, preset, width=320, height=240, seed=seed)
    base = camera.noise if camera.noise is not None else load_preset("ideal").noise
    camera.noise = dataclasses.replace(base, speckles=base.speckles + speckles)  # type: ignore[type-var]
    return camera


@pytest.mark.parametrize("preset", DEPTH_PRESETS)
@pytest.mark.parametrize("distance", [0.5, 1.0, 2.0, 3.0])
def test_an_obstacle_popping_into_view_is_a_hazard_on_its_first_frame(
    preset: str, distance: float
) -> None:
    pillar = {"kind": "circle", "center": [distance + 0.15, 0.2], "radius": 0.15, "height": 0.5}
    empty = _camera(_corridor(), preset, seed=1)
    full = _camera(_corridor([pillar]), preset, seed=2)
    pipeline = Pipeline(empty.sensor)
    for k in range(5):  # the corridor's walls are confirmed tracks by now
        pipeline.process(empty.frame((0.0, 0.0, 0.0), k / 30, k))
    result = pipeline.process(full.frame((0.0, 0.0, 0.0), 5 / 30, 5))
    centre = np.array([distance + 0.15, 0.2])
    exact = centre * (1.0 - 0.15 / np.hypot(*centre))  # the pillar's point nearest the robot
    # (0.15 m: at 0.5 m the camera sees only the pillar's upper part, its nearest point
    # a little off the footprint's)
    near = [h for h in result.hazards if np.hypot(*(np.array(h.nearest) - exact)) < 0.15]
    assert near, f"no hazard near {exact}: {result.hazards}"
    # not a confirmed obstacle yet: confirmation still gates tracks and the model's forces
    assert not [o for o in result.obstacles if np.hypot(*(np.array(o.nearest) - exact)) < 0.1]


def test_a_confirmed_obstacle_is_no_longer_a_hazard() -> None:
    pillar = {"kind": "circle", "center": [1.5, 0.0], "radius": 0.15, "height": 0.5}
    camera = _camera(_corridor([pillar]), "realsense-d435", seed=3)
    pipeline = Pipeline(camera.sensor)
    confirm = pipeline.params.tracking.confirm_frames
    results = [pipeline.process(camera.frame((0.0, 0.0, 0.0), k / 30, k)) for k in range(confirm)]
    assert any(abs(h.nearest[0] - 1.35) < 0.05 for h in results[0].hazards)
    assert any(abs(o.nearest[0] - 1.35) < 0.05 for o in results[-1].obstacles)
    assert not any(abs(h.nearest[0] - 1.35) < 0.05 for h in results[-1].hazards)


def test_a_speckle_is_detected_but_is_no_hazard() -> None:
    camera = _camera(_corridor(), "ideal", seed=4)
    frame = camera.frame((0.0, 0.0, 0.0), 0.0, 0)
    depth = frame.depth.copy()
    depth[150:153, 160:163] = 800  # a 3 x 3 patch of bogus depth, 0.8 m
    depth[100:102, 60:62] = 600  # a 2 x 2 flicker
    sensor = frame.sensor
    pipeline = Pipeline(sensor, PerceptionParams(min_cluster_points=4))
    result = pipeline.process(DepthFrame(0.0, depth, sensor))
    close = [d for d in result.detections if np.hypot(*d.nearest) < 1.0]
    assert close, "the patches should be detections (clusters) for this test to mean anything"
    assert not [h for h in result.hazards if np.hypot(*h.nearest) < 1.0]


@pytest.mark.parametrize("preset", DEPTH_PRESETS)
def test_no_false_hazard_in_a_noisy_empty_corridor(preset: str) -> None:
    """200 frames of each depth preset's noise plus 3 speckles a frame: no hazard within
    1.5 m (a stopping distance)."""
    camera = _camera(_corridor(), preset, seed=5, speckles=3.0)
    pipeline = Pipeline(camera.sensor)
    false_frames = 0
    for k in range(200):
        pose = (0.2 * (k // 50), 0.0, 0.0)
        result = pipeline.process(camera.frame(pose, k / 30, k))
        false_frames += any(np.hypot(*h.nearest) < 1.5 for h in result.hazards)
    assert false_frames == 0


def test_hazards_can_be_switched_off() -> None:
    pillar = {"kind": "circle", "center": [1.0, 0.0], "radius": 0.15, "height": 0.5}
    camera = _camera(_corridor([pillar]), "realsense-d435", seed=6)
    params = PerceptionParams(hazards=HazardParams(enabled=False))
    result = Pipeline(camera.sensor, params).process(camera.frame((0.0, 0.0, 0.0), 0.0, 0))
    assert result.hazards == () and result.detections


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("min_points", 0, ">= 1"),
        ("min_points", 2.5, "integer"),
        ("min_extent", -0.1, ">= 0"),
        ("max_range", 0.0, "> 0"),
        ("min_cell_density", float("nan"), "finite"),
        ("enabled", "yes", "true or false"),
    ],
)
def test_bad_hazard_parameters_are_refused_naming_the_field(
    field: str, value: object, words: str
) -> None:
    with pytest.raises(ParameterError) as caught:
        HazardParams(**{field: value})  # type: ignore[arg-type]
    assert f"hazards.{field}" in str(caught.value) and words in str(caught.value)


def test_hazard_parameters_load_from_a_toml_table() -> None:
    params = PerceptionParams.from_dict({"hazards": {"min_points": 60, "max_range": 2.0}})
    assert params.hazards == HazardParams(min_points=60, max_range=2.0)
    assert PerceptionParams.from_dict(params.to_dict()) == params
