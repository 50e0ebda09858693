"""The loop's synthetic camera and ``wallguard render`` make depth frames by the same
step (``datasets.synthetic.sense_depth``): same pose, same seed, the same images."""

from __future__ import annotations

import numpy as np
import pytest

from datasets.scene import load_scene
from datasets.sensor_models import SensorPreset, load_preset
from datasets.synthetic import raw_depth, render_frames
from interfaces.state import RobotState
from wallguard.runtime.frame_sources import SceneCamera, scaled_sensor


@pytest.mark.parametrize("noise", [True, False])
def test_the_synthetic_camera_sees_what_render_writes_for_the_same_seed(noise: bool) -> None:
    scene = load_scene("corridor_doorway")
    preset = load_preset("realsense-d435")
    if not noise:
        preset = preset.ideal()
    small = SensorPreset(scaled_sensor(preset.sensor, 80, 60), preset.noise)
    r = scene.robot
    states = [RobotState(t=0.2 * k, x=r.x + 0.3 * k, y=r.y, theta=r.theta) for k in range(3)]
    rendered = [f.frame.depth for f in render_frames(scene, small, states, seed=7)]
    metres = SceneCamera(
        scene, "realsense-d435", width=80, height=60, noise=noise, seed=7, raw=False
    )
    raw = SceneCamera(scene, "realsense-d435", width=80, height=60, noise=noise, seed=7, raw=True)
    for k, (state, depth) in enumerate(zip(states, rendered, strict=True)):
        pose = (state.x, state.y, state.theta)
        np.testing.assert_array_equal(metres.frame(pose, state.t, k).depth, depth)
        frame = raw.frame(pose, state.t, k)
        assert frame.depth.dtype == np.uint16
        np.testing.assert_array_equal(frame.depth, raw_depth(depth, small.sensor))
        assert (depth > 0).mean() > 0.5  # the corridor fills most of the view
