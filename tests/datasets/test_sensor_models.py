"""Sensor noise models and the shipped presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datasets.errors import SensorPresetError
from datasets.sensor_models import (
    DepthNoise,
    ScanNoise,
    SensorPreset,
    load_preset,
    preset_from_dict,
    preset_names,
)
from interfaces.errors import ValidationError
from interfaces.sensor import Intrinsics, SensorDescription

SENSOR = SensorDescription(
    kind="depth",
    intrinsics=Intrinsics(200, 200, 200, 200, 99.5, 99.5),
    min_range=0.1,
    max_range=20.0,
    ground="auto",
)
KINECT_AXIAL = DepthNoise(sigma0=0.0012, sigma2=0.0019, z_ref=0.4)


@pytest.mark.parametrize("z", [1.0, 2.0, 4.0])
def test_axial_noise_grows_with_the_square_of_the_distance(z):
    rng = np.random.default_rng(7)
    noisy = KINECT_AXIAL.apply(np.full((200, 200), z), SENSOR, rng)
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2  # Nguyen 2012: 1.9 / 6.1 / 25.8 mm
    # 40000 samples: the sample std is within 2 % of sigma with overwhelming probability
    assert np.std(noisy - z) == pytest.approx(sigma, rel=0.02)
    assert abs(np.mean(noisy - z)) < 4 * sigma / 200


def test_presets_reproduce_the_published_noise_at_two_metres():
    assert load_preset("kinect").noise.sigma(np.array(2.0)) == pytest.approx(0.0061, abs=1e-4)
    assert load_preset("realsense-d435").noise.sigma(np.array(2.0)) == pytest.approx(
        0.0164, abs=1e-3
    )
    assert load_preset("realsense-d455").noise.sigma(np.array(2.0)) == pytest.approx(
        0.0088, abs=1e-3
    )


def test_disparity_quantisation_puts_depths_on_the_disparity_grid():
    noise = DepthNoise(disparity_fb=35.130, disparity_step=0.125)
    z = np.linspace(0.6, 4.0, 200 * 200).reshape(200, 200)
    out = noise.apply(z, SENSOR, np.random.default_rng(0)).astype(np.float64)
    steps = 35.130 / out / 0.125
    np.testing.assert_allclose(steps, np.rint(steps), atol=2e-3)
    # the step at 2 m is z^2 * step / (f B): about 14 mm, as in the Kinect literature
    levels = np.unique(out[(out > 1.9) & (out < 2.1)])
    assert np.median(np.diff(levels)) == pytest.approx(2.0**2 * 0.125 / 35.130, rel=0.05)


def test_dropout_makes_holes_at_the_requested_rate():
    out = DepthNoise(dropout=0.1).apply(np.full((200, 200), 2.0), SENSOR, np.random.default_rng(1))
    rate = float((out == 0).mean())
    assert abs(rate - 0.1) < 5 * math.sqrt(0.1 * 0.9 / out.size)


def test_edge_dropout_removes_pixels_only_at_depth_discontinuities():
    z = np.full((200, 200), 3.0)
    z[:, 100:] = 1.0  # a step at column 100
    out = DepthNoise(edge_dropout=1.0, edge_threshold=0.05).apply(
        z, SENSOR, np.random.default_rng(2)
    )
    holes = np.nonzero(out == 0)
    assert set(holes[1].tolist()) == {99, 100}
    assert len(holes[0]) == 400


def test_grazing_surfaces_lose_pixels_and_square_ones_keep_them():
    noise = DepthNoise(grazing_start=math.radians(60))
    z = np.full((200, 200), 2.0)
    cos = np.ones((200, 200))
    cos[:100] = math.cos(math.radians(89.9))
    out = noise.apply(z, SENSOR, np.random.default_rng(3), incidence_cos=cos)
    assert (out[100:] > 0).all()
    assert (out[:100] == 0).mean() > 0.99


def test_range_limits_turn_near_and_far_returns_into_no_data():
    sensor = SensorDescription(
        kind="depth", intrinsics=SENSOR.intrinsics, min_range=0.5, max_range=3.0, ground="auto"
    )
    z = np.array([[0.2, 0.5, 1.0, 3.0, 3.5, 0.0, np.nan, np.inf]])
    out = DepthNoise().apply(z, sensor, np.random.default_rng(0))
    np.testing.assert_array_equal(out, [[0.0, 0.5, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0]])


def test_the_same_seed_gives_the_same_frame_and_another_seed_does_not():
    preset = load_preset("kinect")
    z = np.full((48, 64), 2.0)
    sensor = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(64, 48, 50, 50, 31.5, 23.5),
        min_range=0.5,
        max_range=5.0,
        ground="auto",
    )
    a = preset.noise.apply(z, sensor, np.random.default_rng(5))
    b = preset.noise.apply(z, sensor, np.random.default_rng(5))
    c = preset.noise.apply(z, sensor, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_speckles_add_blobs_of_bogus_near_depth():
    out = DepthNoise(speckles=5.0).apply(np.full((200, 200), 4.0), SENSOR, np.random.default_rng(4))
    bogus = out[out != 4.0]
    assert len(bogus) > 0 and bogus.max() <= 1.5


@settings(max_examples=40, deadline=None)
@given(
    sigma0=st.floats(0, 0.05),
    sigma2=st.floats(0, 0.05),
    fb=st.sampled_from([0.0, 19.52, 35.13]),
    dropout=st.floats(0, 1),
    edge=st.floats(0, 1),
    seed=st.integers(0, 2**32 - 1),
)
def test_noise_never_makes_negative_depth_nor_fills_holes(sigma0, sigma2, fb, dropout, edge, seed):
    noise = DepthNoise(
        sigma0=sigma0, sigma2=sigma2, disparity_fb=fb, dropout=dropout, edge_dropout=edge
    )
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.0, 6.0, (20, 30))
    z[rng.random((20, 30)) < 0.2] = 0.0
    out = noise.apply(z, SENSOR, rng)
    assert out.dtype == np.float32 and out.shape == z.shape
    assert (out >= 0).all() and np.isfinite(out).all()
    assert (out[z == 0] == 0).all()
    valid = out > 0
    assert ((out[valid] >= SENSOR.min_range) & (out[valid] <= SENSOR.max_range)).all()


def test_scan_noise_marks_missing_and_out_of_range_beams_inf():
    sensor = SensorDescription(kind="scan", min_range=0.05, max_range=5.0, ground="auto")
    r = np.array([1.0, 2.0, np.inf, 0.01, 7.0])
    out = ScanNoise().apply(r, sensor, np.random.default_rng(0))
    np.testing.assert_array_equal(out, [1.0, 2.0, np.inf, np.inf, np.inf])
    noisy = ScanNoise(sigma0=0.01, sigma_rel=0.01).apply(
        np.full(20000, 3.0), sensor, np.random.default_rng(0)
    )
    assert np.std(noisy) == pytest.approx(0.03, rel=0.05)


def test_every_shipped_preset_loads_with_a_mount():
    assert {"kinect", "realsense-d435", "realsense-d455", "ideal", "hokuyo-urg04lx"} <= set(
        preset_names()
    )
    for name in preset_names():
        preset = load_preset(name)
        assert preset.sensor.name == name and preset.sensor.mount is not None
    assert load_preset("ideal").noise.is_ideal
    assert load_preset("kinect").sensor.depth_scale == 5000.0


def test_a_plain_sensor_file_loads_as_an_ideal_preset(tmp_path):
    path = tmp_path / "cam.toml"
    load_preset("realsense-d435").sensor.save(path)
    preset = load_preset(path)
    assert preset.noise == DepthNoise() and preset.sensor == load_preset("realsense-d435").sensor


def test_unknown_preset_names_list_the_presets():
    with pytest.raises(SensorPresetError, match="kinect"):
        load_preset("kinnect")
    with pytest.raises(FileNotFoundError, match=r"nope\.toml"):
        load_preset("nope.toml")


def test_a_bad_noise_field_is_named():
    data = load_preset("kinect").sensor.to_dict()
    with pytest.raises(SensorPresetError, match="sigmaa"):
        preset_from_dict({**data, "noise": {"sigmaa": 0.1}}, where="cam.toml")
    with pytest.raises(
        SensorPresetError, match=r"dropout must be a finite number >= 0 and <= 1, got 1.5"
    ):
        preset_from_dict({**data, "noise": {"dropout": 1.5}}, where="cam.toml")
    with pytest.raises(SensorPresetError, match="must be a number"):
        preset_from_dict({**data, "noise": {"dropout": "lots"}}, where="cam.toml")


def test_a_preset_pairs_depth_sensors_with_depth_noise():
    with pytest.raises(ValidationError, match="DepthNoise"):
        SensorPreset(load_preset("kinect").sensor, ScanNoise())
