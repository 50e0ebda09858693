"""Single depth images (PNG, TIFF, PGM, NPY) as frames, and their strict decoders."""

from __future__ import annotations

import datetime as dt
import logging

import cv2
import numpy as np
import pytest

from datasets.errors import RecordingError
from datasets.images import ImageSource, guess_sensor, read_depth_image, timestamp_from_name
from interfaces.sensor import Intrinsics, SensorDescription

KINECT_TIFFS = [
    "kinect_20121214T142255.814212_depth.tiff",
    "kinect_20121214T142256.068683_depth.tiff",
    "kinect_20121214T142256.332395_depth.tiff",
]


def test_the_real_kinect_tiffs_read_as_millimetres_with_times_from_their_names(real_data, caplog):
    sensor = SensorDescription(
        kind="depth", intrinsics=Intrinsics(640, 480, 525.0, 525.0, 320.0, 240.0), ground="auto"
    )
    with ImageSource([real_data / n for n in KINECT_TIFFS], sensor=sensor) as frames:
        got = list(frames)
    assert len(got) == 3 and all(f.depth.dtype == np.uint16 for f in got)
    metres = got[0].depth[got[0].depth > 0] / got[0].sensor.depth_scale
    assert 0.6 < metres.min() and metres.max() < 1.8  # 0.67-1.71 m
    gaps = np.diff([f.timestamp for f in got])
    np.testing.assert_allclose(gaps, [0.254471, 0.263712], atol=1e-6)
    start = dt.datetime(2012, 12, 14, 14, 22, 55, 814212, tzinfo=dt.UTC).timestamp()
    assert got[0].timestamp == pytest.approx(start, abs=1e-6)


def test_an_image_without_a_sensor_description_gets_a_logged_guess(real_data, caplog):
    with (
        caplog.at_level(logging.WARNING, logger="datasets"),
        ImageSource(real_data / "tum_open3d_depth.png") as frames,
    ):
        (frame,) = list(frames)
    assert frame.meta["sensor_guessed"] is True
    assert frame.sensor == guess_sensor(640, 480, ".png")
    assert frame.sensor.depth_scale == 5000.0  # PNG: the TUM convention
    assert "no sensor description" in caplog.text


def test_a_sensor_toml_beside_the_image_is_used(tmp_path):
    sensor = SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(8, 6, 5.0, 5.0, 3.5, 2.5),
        depth_scale=1000.0,
        ground="auto",
    )
    sensor.save(tmp_path / "sensor.toml")
    cv2.imwrite(str(tmp_path / "a.png"), np.full((6, 8), 1234, np.uint16))
    (frame,) = list(ImageSource(tmp_path / "a.png"))
    assert frame.sensor == sensor and frame.meta["sensor_guessed"] is False
    (frame,) = list(ImageSource(tmp_path / "a.png", depth_scale=5000.0))
    assert frame.sensor.depth_scale == 5000.0


def test_npy_images_hold_raw_units_or_metres(tmp_path):
    np.save(tmp_path / "raw.npy", np.full((6, 8), 1500, np.uint16))
    np.save(tmp_path / "metres.npy", np.full((6, 8), 1.5, np.float64))
    assert read_depth_image(tmp_path / "raw.npy").dtype == np.uint16
    metres = read_depth_image(tmp_path / "metres.npy")
    assert metres.dtype == np.float32 and metres[0, 0] == pytest.approx(1.5)
    frames = list(ImageSource(tmp_path, fps=10.0))
    assert [f.meta["file"].rsplit("/", 1)[1] for f in frames] == ["metres.npy", "raw.npy"]
    assert [f.timestamp for f in frames] == [0.0, 0.1]


def test_float_tiffs_hold_metres(tmp_path):
    cv2.imwrite(str(tmp_path / "d.tiff"), np.full((6, 8), 2.25, np.float32))
    np.testing.assert_array_equal(
        read_depth_image(tmp_path / "d.tiff"), np.full((6, 8), 2.25, np.float32)
    )


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (np.zeros((6, 8), np.uint8), "16-bit unsigned .* or floating point"),
        (np.zeros((6, 8, 3), np.uint16), "one channel"),
    ],
)
def test_unusable_images_are_named(tmp_path, content, match):
    np.save(tmp_path / "bad.npy", content)
    with pytest.raises(RecordingError, match=f"bad.npy: .*{match}"):
        read_depth_image(tmp_path / "bad.npy")


def test_truncated_or_corrupt_files_are_errors_or_counted_skips(tmp_path):
    cv2.imwrite(str(tmp_path / "a.tiff"), np.full((6, 8), 900, np.uint16))
    (tmp_path / "b.tiff").write_bytes((tmp_path / "a.tiff").read_bytes()[:40])
    (tmp_path / "c.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(RecordingError, match=r"b.tiff: .*(truncated|not a readable TIFF)"):
        list(ImageSource(tmp_path))
    source = ImageSource(tmp_path, skip_bad=True)
    assert len(list(source)) == 1 and len(source.skipped) == 2
    with pytest.raises(FileNotFoundError, match=r"nothing\.png"):
        ImageSource(tmp_path / "nothing.png")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no depth images"):
        ImageSource(tmp_path / "empty")


def _packbits_tiff(path, image):
    """A PackBits-compressed TIFF of ``image`` (OpenCV's libtiff) and its first strip offset."""
    import tifffile

    assert cv2.imwrite(str(path), image, [cv2.IMWRITE_TIFF_COMPRESSION, 32773])
    with tifffile.TiffFile(path) as tif:
        page = tif.pages.first
        assert page.compression == 32773
        return int(page.dataoffsets[0]), int(page.databytecounts[0])


def _depth_like(shape=(48, 64)):
    """Millimetres with smooth areas (repeat runs) and noisy ones (literal runs)."""
    rng = np.random.default_rng(5)
    depth = np.full(shape, 1025, np.uint16)
    depth[:, shape[1] // 2 :] = rng.integers(900, 3000, (shape[0], shape[1] - shape[1] // 2))
    return depth


def test_a_packbits_tiff_reads_exactly_what_was_written(tmp_path):
    depth = _depth_like()
    _packbits_tiff(tmp_path / "d.tiff", depth)
    np.testing.assert_array_equal(read_depth_image(tmp_path / "d.tiff"), depth)


def test_the_real_kinect_tiffs_decode_as_libtiff_decodes_them(real_data):
    for name in KINECT_TIFFS:
        ours = read_depth_image(real_data / name)
        np.testing.assert_array_equal(ours, cv2.imread(str(real_data / name), cv2.IMREAD_UNCHANGED))


@pytest.mark.parametrize("damage", ["run_header", "strip_bytes"])
def test_corrupted_packbits_tiff_is_refused_naming_the_file(tmp_path, damage):
    path = tmp_path / "d.tiff"
    depth = _depth_like()
    offset, count = _packbits_tiff(path, depth)
    data = bytearray(path.read_bytes())
    if damage == "run_header":
        data[offset] ^= 0x7F
    else:  # every 7th byte of the first strip, headers and samples alike
        for k in range(0, count, 7):
            data[offset + k] ^= 0x5A
    path.write_bytes(bytes(data))
    # OpenCV (libtiff) only warns and returns an image that differs from what was written
    accepted = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert accepted is not None and not np.array_equal(accepted, depth)
    with pytest.raises(
        RecordingError, match=r"d\.tiff: TIFF strip 0 is corrupt: its PACKBITS data"
    ):
        read_depth_image(path)
    with pytest.raises(RecordingError, match=r"d\.tiff"):
        list(ImageSource(path))
    source = ImageSource(path, skip_bad=True)
    assert list(source) == [] and len(source.skipped) == 1


def test_a_tiff_cut_inside_its_strips_is_refused(tmp_path):
    path = tmp_path / "d.tiff"
    offset, count = _packbits_tiff(path, _depth_like())
    data = path.read_bytes()
    # keep the header and directory (libtiff writes the directory after the strips,
    # so cutting means blanking the strip's tail instead)
    cut = data[: offset + count // 2] + bytes(count - count // 2) + data[offset + count :]
    path.write_bytes(cut)
    with pytest.raises(RecordingError, match=r"d\.tiff: TIFF strip 0 is corrupt"):
        read_depth_image(path)


def test_16_bit_pgm_depth_round_trips(tmp_path):
    depth = _depth_like()
    depth[0, 0] = 65535
    assert cv2.imwrite(str(tmp_path / "d.pgm"), depth)
    back = read_depth_image(tmp_path / "d.pgm")
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, depth)
    # a folder of PGMs is a sequence of frames
    cv2.imwrite(str(tmp_path / "e.pgm"), depth + 1)
    frames = list(ImageSource(tmp_path, sensor=guess_sensor(64, 48, ".pgm")))
    assert [f.depth[1, 1] for f in frames] == [1025, 1026]


def test_text_pgm_with_comments_reads_too(tmp_path):
    (tmp_path / "d.pgm").write_text("P2\n# depth, mm\n3 2\n4095\n0 1 2\n1000 2000 4095\n")
    np.testing.assert_array_equal(
        read_depth_image(tmp_path / "d.pgm"), np.array([[0, 1, 2], [1000, 2000, 4095]], np.uint16)
    )


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"P5\n4 3\n65535\n" + bytes(23), r"PGM data is cut short: 23 bytes .* expected 24"),
        (b"P5\n4 3\n65535\n" + bytes(25), r"PGM data is too long"),
        (b"P6\n4 3\n255\n" + bytes(36), r"not a PGM file"),
        (b"P5\n4\n", r"PGM header has no height"),
        (b"P5\n4 3\n70000\n" + bytes(24), r"maxval must be 1..65535"),
        (b"P2\n2 1\n100\n5 101\n", r"sample 101 exceeds maxval 100"),
        (b"P5\n2 1\n255\n\x01\x02", r"16-bit unsigned .* or floating point"),
    ],
)
def test_malformed_pgm_files_are_refused_naming_the_file(tmp_path, content, match):
    (tmp_path / "bad.pgm").write_bytes(content)
    with pytest.raises(RecordingError, match=f"bad.pgm: .*{match}"):
        read_depth_image(tmp_path / "bad.pgm")


def test_timestamps_come_from_tum_and_iso_names():
    assert timestamp_from_name("1305031102.175304.png") == 1305031102.175304
    assert timestamp_from_name("frame_0001.png") is None
    iso = timestamp_from_name("kinect_20121214T142255.5_depth.tiff")
    assert iso == pytest.approx(
        dt.datetime(2012, 12, 14, 14, 22, 55, 500000, tzinfo=dt.UTC).timestamp()
    )
