"""Drop-off detection: steps, curbs and stairwells become obstacles at their edge, and a
flat noisy floor with dropout holes gives none."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from datasets.geometry import dropoff_nearest_point
from datasets.scene import scene_from_dict
from datasets.sensor_models import load_preset, preset_names
from interfaces.scene import Scene
from perception.dropoffs import DropoffParams
from perception.errors import ParameterError
from perception.params import PerceptionParams
from perception.pipeline import DROPOFF_ID_OFFSET, Pipeline
from wallguard.runtime.frame_sources import SceneCamera

DEPTH_PRESETS = [
    name for name in preset_names() if load_preset(name).sensor.kind == "depth"
]  # ideal, kinect, realsense-d435, realsense-d455


def _scene(dropoffs: list[dict], obstacles: list[dict] | None = None) -> Scene:
    return scene_from_dict(
        {"robot": {"goal": [6.0, 0.0]}, "dropoffs": dropoffs, "obstacles": obstacles or []}
    )


def _step(edge: float, depth: float, width: float = 4.0) -> dict:
    """A drop-off whose near edge is at x = ``edge``, straight ahead."""
    return {"kind": "box", "center": [edge + 1.5, 0.0], "size": [3.0, width], "depth": depth}


def _early(distance: float) -> float:
    """How far before the edge a reported edge may lie, metres: a few sample spacings,
    which grow with the square of the distance (15 cm at 1 m, 45 cm at 2 m)."""
    return 0.05 + 0.1 * distance**2


def _camera(scene: Scene, preset: str = "realsense-d435", width: int = 320, seed: int = 0):
    return SceneCamera(scene, preset, width=width, height=width * 3 // 4, seed=seed)


@pytest.mark.parametrize(
    ("edge", "depth", "width"),
    [(0.8, 0.2, 320), (1.5, 0.2, 320), (1.2, 0.1, 320), (1.0, 3.0, 320), (2.0, 0.2, 640)],
)
def test_a_dropoff_is_detected_at_its_edge_on_the_first_frame(
    edge: float, depth: float, width: int
) -> None:
    camera = _camera(_scene([_step(edge, depth)]), width=width, seed=1)
    result = Pipeline(camera.sensor).process(camera.frame((0.0, 0.0, 0.0), 0.0, 0))
    assert result.dropoff_detections, "no drop-off seen"
    nearest = result.dropoff_detections[0]
    # on the robot's side of the edge, never beyond it, and close to it
    assert edge - _early(edge) <= nearest.nearest[0] <= edge + 0.005
    assert nearest.height == 0.0
    # it brakes at once: a hazard on the first frame
    assert any(abs(h.nearest[0] - nearest.nearest[0]) < 1e-9 for h in result.hazards)


def test_a_turned_opening_is_found_at_its_nearest_edge_point() -> None:
    opening = {"kind": "box", "center": [1.8, 0.3], "size": [0.8, 0.6], "yaw": 0.6, "depth": 0.5}
    scene = _scene([opening])
    camera = _camera(scene, width=640, seed=2)
    result = Pipeline(camera.sensor).process(camera.frame((0.0, 0.0, 0.0), 0.0, 0))
    exact = dropoff_nearest_point(scene.dropoffs[0], (0.0, 0.0))
    (found,) = result.dropoff_detections
    distance = float(np.hypot(*exact))
    assert distance - _early(distance) <= np.hypot(*found.nearest) <= distance + 0.005
    assert np.hypot(*(np.array(found.nearest) - exact)) < 0.2


def test_a_dropoff_becomes_a_confirmed_obstacle_flagged_as_a_dropoff() -> None:
    camera = _camera(_scene([_step(1.2, 0.2)]), seed=3)
    pipeline = Pipeline(camera.sensor)
    confirm = pipeline.params.tracking.confirm_frames
    results = [pipeline.process(camera.frame((0.0, 0.0, 0.0), k / 30, k)) for k in range(confirm)]
    assert not results[0].dropoffs and results[0].hazards
    last = results[-1]
    assert len(last.dropoffs) == 1
    (edge,) = [o for o in last.obstacles if o.id in last.dropoffs]
    assert edge.id >= DROPOFF_ID_OFFSET
    assert edge.velocity == (0.0, 0.0)
    assert 1.2 - _early(1.2) <= edge.nearest[0] <= 1.2 + 0.005
    assert not [h for h in last.hazards if abs(h.nearest[0] - edge.nearest[0]) < 1e-9]


def test_driving_at_0_8_mps_towards_a_step_its_edge_is_reported_every_frame_never_beyond() -> None:
    """Driving at 0.8 m/s towards a 0.2 m step at 30 Hz with odometry: from 1.6 m on, every
    frame reports the edge (a confirmed drop-off or a hazard), never beyond the exact
    edge, and within a few sample spacings of it from 1.2 m on, until the footprint
    is a stop margin short of it."""
    edge = 2.5
    camera = _camera(_scene([_step(edge, 0.2)]), seed=4)
    pipeline = Pipeline(camera.sensor)
    speed, rate = 0.8, 30.0
    x = 0.0
    k = 0
    previous = 0.0
    while x < edge - 0.35:  # the footprint (r = 0.17) stops short of the edge
        frame = camera.frame((x, 0.0, 0.0), k / rate, k)
        result = pipeline.process(frame, base_motion=(x - previous, 0.0, 0.0))
        previous = x
        ahead = edge - x
        reported = [o.nearest[0] for o in result.obstacles if o.id in result.dropoffs]
        reported += [h.nearest[0] for h in result.hazards if h.height == 0.0]
        if ahead <= 1.6:
            assert reported, f"nothing reported with the edge {ahead:.2f} m ahead (frame {k})"
            nearest = min(reported)
            assert nearest <= ahead + 0.005, (k, ahead, nearest)  # never beyond the edge
            if ahead <= 1.2:  # and close to it where the braking happens
                assert ahead - _early(ahead) <= nearest, (k, ahead, nearest)
        x += speed / rate
        k += 1


def test_an_obstacle_in_front_of_a_step_hides_it_but_makes_no_dropoff_of_its_own() -> None:
    box = {"kind": "box", "center": [1.0, 0.0], "size": [0.3, 0.6], "height": 0.5}
    camera = _camera(_scene([], [box]), preset="kinect", seed=5)
    pipeline = Pipeline(camera.sensor)
    for k in range(60):
        result = pipeline.process(camera.frame((0.0, 0.0, 0.0), k / 30, k))
        assert not result.dropoff_detections, f"frame {k}"


@pytest.mark.parametrize("preset", DEPTH_PRESETS)
def test_no_dropoff_on_a_flat_noisy_floor_with_dropout_holes(preset: str) -> None:
    """200 noisy frames of each depth preset, from a few poses, with 3 % extra random
    holes and speckles on top of the preset's own: not one drop-off detection."""
    camera = _camera(_scene([]), preset=preset, seed=6)
    base = camera.noise if camera.noise is not None else load_preset("ideal").noise
    camera.noise = dataclasses.replace(
        base, dropout=min(1.0, base.dropout + 0.03), speckles=base.speckles + 2.0
    )  # type: ignore[type-var]
    pipeline = Pipeline(camera.sensor)
    false_frames = 0
    frames = 200
    for k in range(frames):
        pose = (0.1 * (k // 50), 0.05 * (k // 50), 0.1 * (k // 50 - 2))
        result = pipeline.process(camera.frame(pose, k / 30, k))
        false_frames += bool(result.dropoff_detections) or bool(result.dropoffs)
    assert false_frames == 0, f"{false_frames} of {frames} frames saw a drop-off"


def test_dropoff_detection_can_be_switched_off() -> None:
    params = PerceptionParams(dropoffs=DropoffParams(enabled=False))
    camera = _camera(_scene([_step(1.0, 0.2)]))
    result = Pipeline(camera.sensor, params).process(camera.frame((0.0, 0.0, 0.0), 0.0, 0))
    assert result.dropoff_detections == () and result.hazards == ()


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("min_drop", 0.0, "> 0"),
        ("max_range", -1.0, "> 0"),
        ("max_incidence", math.pi / 2, "< 1.5708"),
        ("block", 0, ">= 1"),
        ("min_fraction", 1.5, "<= 1"),
        ("stride", 1.5, "integer"),
        ("enabled", 1, "true or false"),
    ],
)
def test_bad_dropoff_parameters_are_refused_naming_the_field(
    field: str, value: object, words: str
) -> None:
    with pytest.raises(ParameterError) as caught:
        DropoffParams(**{field: value})  # type: ignore[arg-type]
    assert f"dropoffs.{field}" in str(caught.value) and words in str(caught.value)


def test_dropoff_parameters_load_from_a_toml_table_and_round_trip() -> None:
    params = PerceptionParams.from_dict({"dropoffs": {"min_drop": 0.08, "block": 3}}, "p.toml")
    assert params.dropoffs.min_drop == 0.08 and params.dropoffs.block == 3
    assert PerceptionParams.from_dict(params.to_dict()) == params
    with pytest.raises(ParameterError, match=r"p.toml \[dropoffs\]: unknown field"):
        PerceptionParams.from_dict({"dropoffs": {"depth": 1.0}}, "p.toml")


def test_with_no_return_on_a_hole_that_returns_nothing_is_a_dropoff() -> None:
    """A hole the camera gets no return from (a black opening): the floor is missing
    where it should be seen steeply. Found with ``no_return``; the lower level is set
    beyond the sensor's range and its walls are cut away by making it wide."""
    hole = {"kind": "box", "center": [1.5, 0.0], "size": [1.0, 6.0], "depth": 50.0}
    camera = _camera(_scene([hole]), preset="ideal", seed=7)
    frame = camera.frame((0.0, 0.0, 0.0), 0.0, 0)
    depth = frame.depth.copy()
    on = Pipeline(camera.sensor, PerceptionParams(dropoffs=DropoffParams(no_return=True)))
    result = on.process(dataclasses.replace(frame, depth=depth))
    assert result.dropoff_detections
    assert 1.0 - _early(1.0) <= result.dropoff_detections[0].nearest[0] <= 1.0 + 0.005
