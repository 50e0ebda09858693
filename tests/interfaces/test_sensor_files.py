"""Sensor description files: written by tomli-w and read back unchanged, every
[intrinsics] key known, every number within a physical range."""

from __future__ import annotations

import math
import tomllib

import pytest

from interfaces.errors import ValidationError
from interfaces.sensor import (
    Intrinsics,
    Mount,
    ScanGeometry,
    SensorDescription,
    SensorFileError,
)

D435 = SensorDescription(
    kind="depth",
    intrinsics=Intrinsics(848, 480, 421.3, 421.3, 423.1, 238.7),
    depth_scale=1000.0,
    min_range=0.28,
    max_range=6.5,
    mount=Mount.from_rpy(0.12, -0.01, 0.48, 0.0, math.radians(12.0), 0.03),
    ground="known",
    name='RealSense "D435" \\ 848x480',
)


def test_a_sensor_file_written_by_tomli_w_reads_back_as_the_same_description(tmp_path):
    path = tmp_path / "sensor.toml"
    D435.save(path)
    assert SensorDescription.load(path) == D435
    # the text is plain TOML that any reader parses to the same structure
    assert tomllib.loads(path.read_text()) == D435.to_dict()
    assert not list(tmp_path.glob("*.tmp"))


def test_a_scanner_description_round_trips_too(tmp_path):
    scanner = SensorDescription(
        kind="scan",
        min_range=0.02,
        max_range=5.6,
        mount=Mount(0.05, 0.0, 0.2),
        scan=ScanGeometry(-2.0943951, 0.0061359, 683),
        name="hokuyo",
    )
    scanner.save(tmp_path / "scan.toml")
    assert SensorDescription.load(tmp_path / "scan.toml") == scanner


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("fz = 500.0\n", "[intrinsics]: unknown field(s) ['fz']"),
        ("k1 = 0.1\nskew = 0.0\n", "[intrinsics]: unknown field(s) ['k1', 'skew']"),
    ],
)
def test_unknown_intrinsics_keys_are_refused_like_every_other_table(tmp_path, extra, expected):
    path = tmp_path / "sensor.toml"
    text = D435.to_toml().replace("[intrinsics]\n", "[intrinsics]\n" + extra)
    path.write_text(text)
    with pytest.raises(SensorFileError) as info:
        SensorDescription.load(path)
    assert str(path) in str(info.value) and expected in str(info.value)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("fx", "1e-300", "Intrinsics.fx must be a finite number >= 1 and <= 1000000, got 1e-300"),
        ("fy", "1e300", "Intrinsics.fy must be a finite number >= 1 and <= 1000000, got 1e+300"),
        (
            "fx",
            "10.0",
            "Intrinsics.fx = 10.0 gives a field of view of 177.3 degrees over 848 pixels",
        ),
        ("cx", "1e12", "Intrinsics.cx must be a finite number >= -1000000 and <= 1000000"),
        (
            "width",
            "100000",
            "Intrinsics.width must be a whole number >= 1 and <= 16384, got 100000",
        ),
        ("height", "0", "Intrinsics.height must be a whole number >= 1 and <= 16384, got 0"),
    ],
)
def test_intrinsics_beyond_a_physical_camera_name_the_file_and_field(
    tmp_path, field, value, expected
):
    path = tmp_path / "sensor.toml"
    lines = [
        f"{field} = {value}" if line.startswith(f"{field} = ") else line
        for line in D435.to_toml().splitlines()
    ]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SensorFileError) as info:
        SensorDescription.load(path)
    message = str(info.value)
    assert message.startswith(f"{path} [intrinsics]: ") and expected in message


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        (
            {"depth_scale": 1e-300},
            "depth_scale (raw units per metre) must be a finite number >= 0.001 and <= 1000000",
        ),
        ({"depth_scale": 1e9}, "<= 1000000, got 1000000000.0"),
        (
            {"max_range": 1e9},
            "max_range (m) must be a finite number > 0 and <= 1000 (or inf: off), got 1000000000.0",
        ),
        ({"max_range": -math.inf}, "max_range (m) must be a finite number > 0"),
        ({"min_range": -1.0}, "min_range (m) must be a finite number >= 0"),
    ],
)
def test_range_limits_and_depth_scale_are_bounded(kwargs, expected):
    with pytest.raises(ValidationError) as info:
        SensorDescription(kind="cloud", ground="auto", **kwargs)
    assert expected in str(info.value)


def test_a_sensor_without_a_range_limit_says_inf():
    assert SensorDescription(kind="cloud", ground="auto", max_range=math.inf).max_range == math.inf


def test_a_mount_is_within_100_m_of_the_robot_and_its_angles_are_finite():
    with pytest.raises(
        ValidationError, match=r"Mount.z \(metres\) must be a finite number >= -100"
    ):
        Mount(0.0, 0.0, 1e300)
    with pytest.raises(ValidationError, match=r"Mount.pitch \(radians\) must be a finite number"):
        Mount.from_rpy(0.0, 0.0, 0.5, 0.0, math.nan, 0.0)
    with pytest.raises(ValidationError, match=r"ScanGeometry.n_beams must be a whole number >= 1"):
        ScanGeometry(0.0, 0.01, 0)
    with pytest.raises(ValidationError, match=r"ScanGeometry.angle_increment must be non-zero"):
        ScanGeometry(0.0, 0.0, 10)
