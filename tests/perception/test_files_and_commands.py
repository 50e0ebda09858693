"""Frame and sensor files, ``wallguard perceive`` and ``wallguard bench perception``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
from perception_synthetic import Box, Cylinder, camera_sensor, render, to_uint16

from interfaces.sensor import OPTICAL2BODY, SensorFileError
from perception.errors import InputFileError
from perception.io import load_frame, load_sensor, read_cloud, read_depth_image
from wallguard.cli import main

SHAPES = [Box((1.8, 0.4), (0.3, 0.3), 0.5), Cylinder((2.6, -0.5), 0.2, 0.8)]


@pytest.fixture
def scene_files(tmp_path: Path) -> dict[str, Path]:
    """A rendered frame as PNG (mm), TIFF (float m), NPY, PCD and PLY, and its sensor file."""
    sensor = camera_sensor()
    depth = render(SHAPES, sensor).depth
    files = {"sensor": tmp_path / "sensor.toml", "png": tmp_path / "frame.png"}
    sensor.save(files["sensor"])
    cv2.imwrite(str(files["png"]), to_uint16(depth))
    files["tiff"] = tmp_path / "frame.tiff"
    cv2.imwrite(str(files["tiff"]), depth.astype(np.float32))
    files["npy"] = tmp_path / "frame.npy"
    np.save(files["npy"], depth)
    intr = sensor.intrinsics
    assert intr is not None
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    z = depth.astype(np.float64)
    optical = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=-1)
    body = optical[z > 0] @ OPTICAL2BODY.T
    files["optical_pcd"] = tmp_path / "optical.pcd"
    o3d.io.write_point_cloud(
        str(files["optical_pcd"]),
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(optical[z > 0])),
    )
    cloud_sensor = tmp_path / "cloud.toml"
    cloud_sensor.write_text(files["sensor"].read_text().replace('kind = "depth"', 'kind = "cloud"'))
    files["cloud_sensor"] = cloud_sensor
    for suffix in ("pcd", "ply"):
        files[suffix] = tmp_path / f"frame.{suffix}"
        o3d.io.write_point_cloud(
            str(files[suffix]), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(body))
        )
    return files


def test_depth_images_read_as_stored(scene_files: dict[str, Path]) -> None:
    png = read_depth_image(scene_files["png"])
    tiff = read_depth_image(scene_files["tiff"])
    npy = read_depth_image(scene_files["npy"])
    assert png.dtype == np.uint16 and tiff.dtype == np.float32 and npy.dtype == np.float32
    assert png.shape == tiff.shape == npy.shape == (480, 640)
    np.testing.assert_allclose(png / 1000.0, tiff, atol=6e-4)


def test_clouds_read_as_n_by_3_metres(scene_files: dict[str, Path]) -> None:
    a, b = read_cloud(scene_files["pcd"]), read_cloud(scene_files["ply"])
    assert a.shape == b.shape and a.shape[1] == 3
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_bad_frame_files_are_refused_naming_the_file(tmp_path: Path) -> None:
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(
        InputFileError, match=r"colour.png: a depth image has one channel, .* \(4, 4, 3\)"
    ):
        read_depth_image(colour)
    eight = tmp_path / "eight.png"
    cv2.imwrite(str(eight), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputFileError, match=r"eight.png: depth must be uint16 .* got uint8"):
        read_depth_image(eight)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG not really")
    with pytest.raises(
        InputFileError, match=r"broken\.png: OpenCV cannot decode it as a PNG image"
    ):
        read_depth_image(broken)
    bad_npy = tmp_path / "bad.npy"
    bad_npy.write_bytes(b"nope")
    with pytest.raises(InputFileError, match=r"bad.npy: not a readable .npy array"):
        read_depth_image(bad_npy)
    bad_pcd = tmp_path / "bad.pcd"
    bad_pcd.write_text("garbage\n")
    with pytest.raises(InputFileError, match=r"bad.pcd: no points read"):
        read_cloud(bad_pcd)
    with pytest.raises(FileNotFoundError, match=r"missing\.png"):
        read_depth_image(tmp_path / "missing.png")
    jpg = tmp_path / "x.jpg"
    jpg.write_bytes(b"")
    with pytest.raises(InputFileError, match=r"unsupported input type '.jpg'"):
        load_frame(jpg, camera_sensor())


def test_a_file_of_the_wrong_kind_for_the_sensor_is_refused(scene_files: dict[str, Path]) -> None:
    with pytest.raises(
        InputFileError,
        match=r"frame\.pcd is a point cloud but the sensor description has kind 'depth'",
    ):
        load_frame(scene_files["pcd"], load_sensor(scene_files["sensor"]))
    with pytest.raises(
        InputFileError, match="is a depth image but the sensor description has kind 'cloud'"
    ):
        load_frame(scene_files["png"], load_sensor(scene_files["cloud_sensor"]))


SENSOR = """kind = "depth"
depth_scale = 1000.0
{extra}
[intrinsics]
width = 640
height = 480
fx = {fx}
fy = 525.0
cx = 319.5
cy = 239.5

[mount]
{mount}
"""


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            SENSOR.format(extra="", fx="525.0", mount="z = 0.5").replace('kind = "depth"\n', ""),
            r"missing field 'kind'",
        ),
        (
            SENSOR.format(extra="", fx='"525"', mount="z = 0.5"),
            r"\[intrinsics\]: field 'fx' must be a number, got '525'",
        ),
        (
            SENSOR.format(extra="", fx="525.0", mount="z = 0.5").replace("width = 640\n", ""),
            r"\[intrinsics\]: missing field 'width'",
        ),
        (
            SENSOR.format(extra="ground = 'sideways'", fx="525.0", mount="z = 0.5"),
            r"ground must be 'known' or 'auto'",
        ),
        (
            SENSOR.format(
                extra="",
                fx="525.0",
                mount="rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]",
            ),
            r"not a rotation matrix",
        ),
        (
            SENSOR.format(extra="", fx="525.0", mount="rotation = [[1.0, 0.0], [0.0, 1.0]]"),
            r"'rotation' must be 3x3",
        ),
        (
            SENSOR.format(extra="", fx="525.0", mount="height = 0.5"),
            r"\[mount\]: unknown field\(s\) \['height'\]",
        ),
        (
            SENSOR.format(extra="", fx="525.0\nfz = 1.0", mount="z = 0.5"),
            r"\[intrinsics\]: unknown field\(s\) \['fz'\]",
        ),
        (
            SENSOR.format(extra="", fx="1e-300", mount="z = 0.5"),
            r"\[intrinsics\]: Intrinsics.fx must be a finite number >= 1 and <= 1000000, got 1e-300",
        ),
        (
            SENSOR.format(extra="", fx="20.0", mount="z = 0.5"),
            r"\[intrinsics\]: Intrinsics.fx = 20.0 gives a field of view of 172.8 degrees",
        ),
        (
            SENSOR.format(extra="", fx="525.0", mount="z = 1e300"),
            r"Mount.z \(metres\) must be a finite number >= -100 and <= 100, got 1e\+300",
        ),
        (
            SENSOR.format(extra="max_range = 1e9", fx="525.0", mount="z = 0.5"),
            r"SensorDescription.max_range \(m\) must be a finite number > 0 and <= 1000 \(or inf: off\)",
        ),
        ("kind = \n", "not valid TOML"),
    ],
)
def test_sensor_file_errors_name_the_file_and_the_field(
    tmp_path: Path, text: str, match: str
) -> None:
    path = tmp_path / "sensor.toml"
    path.write_text(text)
    with pytest.raises(SensorFileError, match=match) as info:
        load_sensor(path)
    assert "sensor.toml" in str(info.value)


def test_a_sensor_file_with_a_noise_table_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "kinect.toml"
    path.write_text(
        SENSOR.format(extra="", fx="525.0", mount="z = 0.5") + "\n[noise]\nsigma0 = 0.0012\n"
    )
    assert load_sensor(path).intrinsics.fx == 525.0  # type: ignore[union-attr]


# -- wallguard perceive -----------------------------------------------------------------


@pytest.mark.parametrize("kind", ["png", "tiff", "npy", "pcd", "ply"])
def test_perceive_writes_the_obstacles_of_a_frame_as_json(
    scene_files: dict[str, Path], tmp_path: Path, kind: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "obstacles.json"
    sensor = scene_files["cloud_sensor" if kind in ("pcd", "ply") else "sensor"]
    assert (
        main(["perceive", str(scene_files[kind]), "--sensor", str(sensor), "--json", str(out)]) == 0
    )
    doc = json.loads(out.read_text())
    assert set(doc) >= {"obstacles", "ground_plane", "timings_ms"}
    assert doc["ground_plane"] == [0.0, 0.0, 1.0, 0.0]
    assert set(doc["timings_ms"]) == {"ground", "deproject", "voxel", "cluster", "track", "total"}
    assert len(doc["obstacles"]) == 2
    for o, shape in zip(sorted(doc["obstacles"], key=lambda o: math.hypot(*o["nearest"])), SHAPES):
        assert set(o) == {"id", "nearest", "centroid", "extent", "height", "n_points"}
        assert np.linalg.norm(np.array(o["nearest"]) - shape.nearest()) < 0.05
        assert o["height"] == pytest.approx(shape.height, abs=0.02)
    assert f"wrote {out}" in capsys.readouterr().out


def test_perceive_reads_optical_frame_clouds_and_parameter_files(
    scene_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "perceive",
        str(scene_files["optical_pcd"]),
        "--sensor",
        str(scene_files["cloud_sensor"]),
    ]
    assert main([*args, "--cloud-frame", "optical"]) == 0
    assert len(json.loads(capsys.readouterr().out)["obstacles"]) == 2
    params = tmp_path / "perception.toml"
    params.write_text("min_height = 0.55\n")  # above the 0.5 m box, below the 0.8 m cylinder
    assert main([*args, "--cloud-frame", "optical", "--params", str(params)]) == 0
    (tall,) = json.loads(capsys.readouterr().out)["obstacles"]
    assert tall["height"] == pytest.approx(0.8, abs=0.02)
    # read as a body-frame cloud, the optical points are nowhere near a floor and obstacles
    assert main(args) == 0
    assert len(json.loads(capsys.readouterr().out)["obstacles"]) != 2


def test_perceive_prints_the_json_without_an_output_file(
    scene_files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["perceive", str(scene_files["png"]), "--sensor", str(scene_files["sensor"])]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["obstacles"]) == 2


def test_perceive_errors_exit_2_and_leave_an_earlier_output_alone(
    scene_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "obstacles.json"
    out.write_text('{"earlier": true}\n')
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "depth"\n[intrinsics]\nwidth = 640\n')
    rc = main(["perceive", str(scene_files["png"]), "--sensor", str(bad), "--json", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("wallguard perceive: error: ")
        and "bad.toml [intrinsics]: missing field 'height'" in err
    )
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((240, 320), np.uint16))
    assert (
        main(["perceive", str(small), "--sensor", str(scene_files["sensor"]), "--json", str(out)])
        == 2
    )
    err = capsys.readouterr().err
    assert f"{small}: the image is 320x240 pixels (WxH) but {scene_files['sensor']}" in err
    assert "[intrinsics] says 640x480" in err
    assert out.read_text() == '{"earlier": true}\n'
    assert list(tmp_path.glob(".obstacles.json.tmp*")) == []


def test_perceive_reads_a_16_bit_pgm_as_the_png_it_was_written_from(
    scene_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    depth = cv2.imread(str(scene_files["png"]), cv2.IMREAD_UNCHANGED)
    pgm = tmp_path / "frame.pgm"
    assert cv2.imwrite(str(pgm), depth)
    assert pgm.read_bytes().startswith(b"P5")
    sensor = str(scene_files["sensor"])
    assert main(["perceive", str(pgm), "--sensor", sensor]) == 0
    from_pgm = json.loads(capsys.readouterr().out)
    assert main(["perceive", str(scene_files["png"]), "--sensor", sensor]) == 0
    from_png = json.loads(capsys.readouterr().out)
    assert from_pgm["obstacles"] == from_png["obstacles"] and len(from_pgm["obstacles"]) == 2


def test_perceive_refuses_a_corrupted_packbits_tiff_naming_the_file(
    scene_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import tifffile

    depth = cv2.imread(str(scene_files["png"]), cv2.IMREAD_UNCHANGED)
    tiff = tmp_path / "frame.tiff"
    assert cv2.imwrite(str(tiff), depth, [cv2.IMWRITE_TIFF_COMPRESSION, 32773])  # PackBits
    with tifffile.TiffFile(tiff) as tif:
        offset = tif.pages.first.dataoffsets[0]
    data = bytearray(tiff.read_bytes())
    data[offset] ^= 0x7F  # the first run header of the first strip
    tiff.write_bytes(bytes(data))
    assert main(["perceive", str(tiff), "--sensor", str(scene_files["sensor"])]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("wallguard perceive: error: ") and f"{tiff}: TIFF strip 0 is corrupt" in err
    )


# -- wallguard bench perception ---------------------------------------------------------


def test_the_benchmark_reports_both_pipelines_and_whether_they_agree(tmp_path: Path) -> None:
    """The structure and the agreement, on a few frames (figures come from the command)."""
    out = tmp_path / "bench.json"
    args = [
        "bench",
        "perception",
        "--frames",
        "3",
        "--reference-frames",
        "2",
        "--resolutions",
        "320x240",
        "--json",
        str(out),
    ]
    assert main(args) == 0
    doc = json.loads(out.read_text())
    for key in ("ours", "open3d_reference"):
        assert doc[key]["p50_ms"] > 0 and doc[key]["p99_ms"] >= doc[key]["p50_ms"]
    assert doc["speedup_p50"] == pytest.approx(
        doc["open3d_reference"]["p50_ms"] / doc["ours"]["p50_ms"]
    )
    assert doc["same_obstacles"] is True
    assert set(doc["resolutions"]) == {"320x240"}
    assert main(["bench", "perception", "--resolutions", "100x100"]) == 2
