"""TUM-layout sequences: writing atomically, reading back, downloaded TUM data, bad input."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datasets.errors import DatasetError, RecordingError
from datasets.sensor_models import load_preset
from datasets.synthetic import write_sequence
from datasets.trajectory import straight_trajectory
from datasets.tum import (
    FREIBURG_INTRINSICS,
    OutputExistsError,
    SequenceWriter,
    TumSequence,
    depth_to_raw,
    matrix_to_quaternion,
    pose_matrix,
    read_depth_png,
    read_labels,
    tum_sensor,
)
from interfaces.sensor import Intrinsics, Mount, SensorDescription

SMALL = SensorDescription(
    kind="depth",
    intrinsics=Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5),
    depth_scale=5000.0,
    mount=Mount.from_rpy(0.1, 0.0, 0.3, 0.0, 0.2, 0.0),
    name="small",
)


def snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """sha256 and mtime of every file under ``folder``."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(folder))] = (
                hashlib.sha256(p.read_bytes()).hexdigest(),
                p.stat().st_mtime_ns,
            )
    return out


def write_small(folder: Path, n: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 30000, (24, 32)).astype(np.uint16) for _ in range(n)]
    with SequenceWriter(folder, SMALL) as writer:
        for i, depth in enumerate(frames):
            pose = pose_matrix([i * 0.1, 0.0, 0.3, 0.0, 0.0, np.sin(i / 4), np.cos(i / 4)])
            writer.add_depth(1.5 + i / 30, depth, optical2world=pose)
    return frames


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, request):
    from interfaces.scene import BoxObstacle, CircleObstacle, RobotSpec, Scene

    scene = Scene(
        robot=RobotSpec(goal=(4.0, 0.0), speed=0.5),
        obstacles=(
            BoxObstacle(center=(2.0, 0.5), size=(0.4, 0.6), yaw=0.3, height=0.6, name="box"),
            CircleObstacle(center=(1.6, -0.6), radius=0.2, height=0.5, name="bin"),
        ),
        duration=1.0,
        name="small",
    )
    out = tmp_path_factory.mktemp("rendered") / "seq"
    preset = load_preset("kinect")
    trajectory = straight_trajectory(scene, fps=4.0)
    write_sequence(out, scene, preset, trajectory, seed=3)
    return out, scene, preset, trajectory


def test_a_rendered_sequence_reads_back_with_poses_truth_and_labels(rendered):
    folder, _scene, preset, trajectory = rendered
    assert {p.name for p in folder.iterdir()} == {
        "depth", "depth.txt", "groundtruth.txt", "labels", "obstacles.jsonl", "sensor.toml", "sequence.json",
    }  # fmt: skip
    with TumSequence(folder) as frames:
        assert len(frames) == len(trajectory)
        got = list(frames)
    assert frames.sensor == preset.sensor
    for frame, state in zip(got, trajectory):
        assert frame.timestamp == pytest.approx(state.t, abs=1e-6)
        assert frame.depth.dtype == np.uint16 and frame.depth.shape == (480, 640)
        truth = frame.meta["truth"]
        assert truth.robot.x == pytest.approx(state.x) and [o.name for o in truth.obstacles] == [
            "box",
            "bin",
        ]
        labels = read_labels(frame)
        assert labels is not None and labels.shape == frame.depth.shape
        # the camera pose is the robot pose through the mount
        pose = frame.meta["optical2world"]
        np.testing.assert_allclose(pose[:2, 3], [state.x + 0.12, state.y], atol=1e-6)


def test_the_same_seed_renders_the_same_sequence(rendered, tmp_path):
    folder, scene, preset, trajectory = rendered
    again = tmp_path / "again"
    write_sequence(again, scene, preset, trajectory, seed=3)
    a = {k: v[0] for k, v in snapshot(folder / "depth").items()}
    b = {k: v[0] for k, v in snapshot(again / "depth").items()}
    assert a == b


def test_write_then_read_round_trips_depth_and_poses(tmp_path):
    frames = write_small(tmp_path / "seq")
    with TumSequence(tmp_path / "seq") as seq:
        got = list(seq)
    assert [f.index for f in got] == [0, 1, 2, 3]
    for i, (frame, depth) in enumerate(zip(got, frames)):
        np.testing.assert_array_equal(frame.depth, depth)
        assert frame.timestamp == pytest.approx(1.5 + i / 30, abs=1e-6)
        expected = pose_matrix([i * 0.1, 0.0, 0.3, 0.0, 0.0, np.sin(i / 4), np.cos(i / 4)])
        np.testing.assert_allclose(frame.meta["optical2world"], expected, atol=1e-6)
    assert seq.sensor == SMALL


def test_metres_become_raw_units_and_unrepresentable_depths_become_no_data():
    raw = depth_to_raw(np.array([[0.0, 1.0, 2.00002, np.nan, -1.0, 14.0]]), 5000.0)
    np.testing.assert_array_equal(raw, [[0, 5000, 10000, 0, 0, 0]])


def test_quaternions_round_trip_through_matrices():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        m = pose_matrix([0, 0, 0, *q])
        back = matrix_to_quaternion(m[:3, :3])
        np.testing.assert_allclose(np.abs(np.dot(back, q)), 1.0, atol=1e-9)


def test_a_failed_write_leaves_nothing_behind(tmp_path):
    with (
        pytest.raises(RuntimeError, match="boom"),
        SequenceWriter(tmp_path / "seq", SMALL) as writer,
    ):
        writer.add_depth(0.0, np.zeros((24, 32), np.uint16))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_an_existing_sequence_is_kept_unless_overwrite_is_asked(tmp_path):
    write_small(tmp_path / "seq", n=2)
    before = snapshot(tmp_path / "seq")
    with pytest.raises(OutputExistsError, match="already exists"):
        write_small(tmp_path / "seq", n=3)
    assert snapshot(tmp_path / "seq") == before
    with SequenceWriter(tmp_path / "seq", SMALL, overwrite=True) as writer:
        writer.add_depth(0.0, np.ones((24, 32), np.uint16))
    assert len(TumSequence(tmp_path / "seq")) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["seq"]


def test_the_writer_refuses_time_going_backwards_and_wrong_sizes(tmp_path):
    with (
        pytest.raises(DatasetError, match="must increase"),
        SequenceWriter(tmp_path / "seq", SMALL) as writer,
    ):
        writer.add_depth(1.0, np.zeros((24, 32), np.uint16))
        writer.add_depth(1.0, np.zeros((24, 32), np.uint16))
    with (
        pytest.raises(DatasetError, match="shape"),
        SequenceWriter(tmp_path / "seq", SMALL) as writer,
    ):
        writer.add_depth(1.0, np.zeros((10, 32), np.uint16))
    assert list(tmp_path.iterdir()) == []


# -- downloaded TUM sequences -------------------------------------------------------------


def tum_download(folder: Path, real_data: Path, names: list[str]) -> Path:
    """A TUM-style folder (depth.txt, depth/*.png, groundtruth.txt) holding real frames."""
    (folder / "depth").mkdir(parents=True)
    lines = ["# depth maps", "# file: 'rgbd_dataset_freiburg2_desk.bag'", "# timestamp filename"]
    for i, name in enumerate(names):
        stamp = f"1311868164.{363181 + i * 33333:06d}"
        shutil.copy(real_data / name, folder / "depth" / f"{stamp}.png")
        lines.append(f"{stamp} depth/{stamp}.png")
    (folder / "depth.txt").write_text("\n".join(lines) + "\n")
    gt = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    gt += [
        f"1311868164.{353181 + i * 10000:06d} {i * 0.01:.4f} 0.0 1.0 0.0 0.0 0.0 1.0"
        for i in range(12)
    ]
    (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    return folder


def test_a_downloaded_tum_sequence_reads_unchanged_with_freiburg_intrinsics(tmp_path, real_data):
    names = ["tum_slambook_1_depth.png", "tum_slambook_2_depth.png"]
    folder = tum_download(tmp_path / "rgbd_dataset_freiburg2_desk", real_data, names)
    before = snapshot(folder)
    with TumSequence(folder) as frames:
        got = list(frames)
    assert snapshot(folder) == before  # reading never modifies the input
    assert frames.sensor.intrinsics == FREIBURG_INTRINSICS["fr2"]
    assert frames.sensor.depth_scale == 5000.0 and frames.sensor.ground == "auto"
    for frame, name in zip(got, names):
        np.testing.assert_array_equal(
            frame.depth, cv2.imread(str(real_data / name), cv2.IMREAD_UNCHANGED)
        )
        valid = frame.depth[frame.depth > 0] / 5000.0
        assert 0.9 < valid.min() and valid.max() < 11.0  # real desk frames, about 0.97 m to 10.5 m
    # ground truth is matched within 20 ms: frame 0 at .363181 -> pose at .363181 (i = 1)
    np.testing.assert_allclose(got[0].meta["optical2world"][0, 3], 0.01)


@pytest.mark.parametrize(
    ("name", "key"),
    [
        ("rgbd_dataset_freiburg1_xyz", "fr1"),
        ("rgbd_dataset_freiburg3_long_office_household", "fr3"),
        ("fr2_pioneer", "fr2"),
        ("my_recording", "default"),
    ],
)
def test_tum_intrinsics_are_chosen_by_the_folder_name(tmp_path, name, key):
    assert tum_sensor(tmp_path / name).intrinsics == FREIBURG_INTRINSICS[key]


def test_the_open3d_tum_frame_reads_as_a_single_frame_sequence(tmp_path, real_data):
    folder = tum_download(tmp_path / "office", real_data, ["tum_open3d_depth.png"])
    (frame,) = list(TumSequence(folder))
    assert frame.sensor.intrinsics == FREIBURG_INTRINSICS["default"]
    zeros = float((frame.depth == 0).mean())
    assert 0.15 < zeros < 0.25  # ~19 % holes in this real frame


# -- bad input ------------------------------------------------------------------------------


def test_a_depth_txt_line_naming_a_missing_file_is_reported_with_its_line(tmp_path):
    write_small(tmp_path / "seq")
    index = tmp_path / "seq" / "depth.txt"
    index.write_text(index.read_text() + "9.0 depth/9.000000.png\n")
    with pytest.raises(
        RecordingError, match=r"depth.txt line 8: names 'depth/9.000000.png', which does not exist"
    ):
        TumSequence(tmp_path / "seq")
    seq = TumSequence(tmp_path / "seq", skip_bad=True)
    assert len(list(seq)) == 4 and len(seq.skipped) == 1
    assert "skipped 1 bad frame" in seq.report() and "line 8" in seq.report()


def test_a_truncated_png_is_an_error_naming_the_file_and_line(tmp_path):
    write_small(tmp_path / "seq")
    victim = sorted((tmp_path / "seq" / "depth").glob("*.png"))[2]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=rf"depth.txt line 6: .*{victim.name}: truncated PNG"):
        list(TumSequence(tmp_path / "seq"))
    seq = TumSequence(tmp_path / "seq", skip_bad=True)
    assert [f.index for f in seq] == [0, 1, 3]
    assert len(seq.skipped) == 1 and "truncated" in seq.skipped[0].reason


def test_a_missing_png_found_at_read_time_is_skipped_when_asked(tmp_path):
    write_small(tmp_path / "seq")
    seq = TumSequence(tmp_path / "seq", skip_bad=True)
    sorted((tmp_path / "seq" / "depth").glob("*.png"))[0].unlink()
    assert len(list(seq)) == 3 and "disappeared" in seq.skipped[0].reason


def test_a_non_monotonic_timestamp_is_reported_with_both_lines(tmp_path):
    write_small(tmp_path / "seq")
    index = tmp_path / "seq" / "depth.txt"
    lines = index.read_text().splitlines()
    lines[4], lines[5] = lines[5], lines[4]
    index.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        RecordingError,
        match=r"depth.txt line 6: timestamp 1.533333 is not after 1.566667 on line 5",
    ):
        TumSequence(tmp_path / "seq")
    assert len(TumSequence(tmp_path / "seq", skip_bad=True)) == 3


def test_an_eight_bit_png_is_not_a_depth_image(tmp_path):
    write_small(tmp_path / "seq", n=1)
    png = next((tmp_path / "seq" / "depth").glob("*.png"))
    cv2.imwrite(str(png), np.zeros((24, 32), np.uint8))
    with pytest.raises(RecordingError, match="must be 16-bit single-channel, got uint8"):
        list(TumSequence(tmp_path / "seq"))


def test_an_image_of_the_wrong_size_is_named(tmp_path):
    write_small(tmp_path / "seq", n=1)
    png = next((tmp_path / "seq" / "depth").glob("*.png"))
    cv2.imwrite(str(png), np.zeros((10, 10), np.uint16))
    with pytest.raises(RecordingError, match="is 10x10, the sensor is 32x24"):
        list(TumSequence(tmp_path / "seq"))


def test_malformed_lines_and_files_are_named(tmp_path):
    write_small(tmp_path / "seq", n=2)
    (tmp_path / "seq" / "groundtruth.txt").write_text("1.5 0 0 0 0 0 0\n")
    with pytest.raises(
        RecordingError, match=r"groundtruth.txt line 1: expected 'timestamp tx ty tz qx qy qz qw'"
    ):
        TumSequence(tmp_path / "seq")
    (tmp_path / "seq" / "groundtruth.txt").unlink()
    (tmp_path / "seq" / "depth.txt").write_text("abc depth/x.png\n")
    with pytest.raises(RecordingError, match=r"line 1: timestamp 'abc' is not a number"):
        TumSequence(tmp_path / "seq")
    (tmp_path / "seq" / "sensor.toml").write_text("kind = 'depth'\n")
    with pytest.raises(RecordingError, match="intrinsics is required"):
        TumSequence(tmp_path / "seq")
    with pytest.raises(RecordingError, match=r"neither depth\.txt nor scans\.txt"):
        TumSequence(tmp_path)
    with pytest.raises(FileNotFoundError):
        TumSequence(tmp_path / "nothing")


def test_a_png_reader_rejects_what_is_not_png(tmp_path):
    p = tmp_path / "x.png"
    p.write_bytes(b"GIF89a....")
    with pytest.raises(RecordingError, match="not a PNG file"):
        read_depth_png(p)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(content=st.binary(max_size=300))
def test_arbitrary_bytes_in_depth_txt_raise_only_recording_errors(tmp_path, content):
    folder = tmp_path / "fuzz"
    if not folder.exists():
        write_small(folder, n=1)
    (folder / "depth.txt").write_bytes(content)
    try:
        with TumSequence(folder, skip_bad=False) as frames:
            list(frames)
    except RecordingError:
        pass
    seq = TumSequence(folder, skip_bad=True)
    assert len(list(seq)) <= 1


def test_a_scan_sequence_reads_back_as_scans(tmp_path):
    preset = load_preset("hokuyo-urg04lx")
    n = preset.sensor.scan.n_beams
    ranges = [np.linspace(0.5, 5.0, n).astype(np.float32), np.full(n, np.inf, np.float32)]
    with SequenceWriter(tmp_path / "scans", preset.sensor) as writer:
        for i, r in enumerate(ranges):
            writer.add_scan(float(i) / 10, r)
    frames = list(TumSequence(tmp_path / "scans"))
    assert len(frames) == 2 and frames[0].angle_min == preset.sensor.scan.angle_min
    np.testing.assert_allclose(frames[0].ranges, ranges[0], atol=1e-4)
    assert np.isinf(frames[1].ranges).all()
    assert not os.path.exists(tmp_path / "scans" / "depth")


KILLED_WRITER = """
import sys, time
import numpy as np
from datasets.tum import SequenceWriter
from interfaces.sensor import Intrinsics, SensorDescription
sensor = SensorDescription(kind="depth", intrinsics=Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5),
                           depth_scale=5000.0, ground="auto", name="small")
with SequenceWriter(sys.argv[1], sensor) as writer:
    writer.add_depth(0.0, np.full((24, 32), 1000, dtype=np.uint16))
    print("writing", flush=True)
    time.sleep(60)
"""


def test_a_killed_writer_leaves_a_partial_folder_that_the_next_writer_removes(tmp_path):
    import signal
    import subprocess
    import sys

    out = tmp_path / "seq"
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(out)], stdout=subprocess.PIPE, env=env, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert len(left) == 1 and not out.exists()
    write_small(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]
    assert not (out / ".owner").exists()
    assert len(TumSequence(out)) == 4


def test_partial_folders_of_live_writers_are_kept_and_unowned_old_ones_removed(tmp_path):
    from datasets.tum import OWNER_FILE, STALE_AFTER_S, remove_stale_partials

    out = tmp_path / "seq"
    live = tmp_path / ".seq.live.partial"
    live.mkdir()
    (live / OWNER_FILE).write_text(
        f'{{"pid": {os.getpid()}, "host": "{__import__("socket").gethostname()}", "started": 0}}'
    )
    fresh = tmp_path / ".seq.fresh.partial"  # no owner file, just made: maybe being set up
    fresh.mkdir()
    old = tmp_path / ".seq.old1.partial"  # no owner file, untouched for long
    old.mkdir()
    past = __import__("time").time() - 2 * STALE_AFTER_S
    os.utime(old, (past, past))
    other = tmp_path / ".other.x.partial"  # another sequence's: not ours to judge
    other.mkdir()
    os.utime(other, (past, past))
    assert remove_stale_partials(out) == [old]
    assert live.is_dir() and fresh.is_dir() and other.is_dir()


def test_a_writer_killed_while_replacing_a_sequence_gets_the_old_one_back(tmp_path):
    from datasets.tum import remove_stale_partials

    out = tmp_path / "seq"
    write_small(out)
    before = snapshot(out)
    out.rename(tmp_path / ".seq.abcd.old")  # killed after moving the old one aside
    remove_stale_partials(out)
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]


def test_decoding_threads_yield_the_same_frames_and_the_same_skips(tmp_path):
    folder = tmp_path / "seq"
    write_small(folder, n=12)
    # damage two frames: one truncated, one not a PNG
    names = sorted((folder / "depth").iterdir())
    names[3].write_bytes(names[3].read_bytes()[:100])
    names[8].write_bytes(b"not a png at all")
    results = {}
    for threads in (0, 1, 3):
        with TumSequence(folder, skip_bad=True, decode_threads=threads) as seq:
            frames = list(seq)
            results[threads] = ([f.depth.tobytes() for f in frames], [str(s) for s in seq.skipped])
        with pytest.raises(RecordingError, match="truncated PNG"):
            list(TumSequence(folder, decode_threads=threads))
    assert len(results[0][0]) == 10 and len(results[0][1]) == 2
    assert results[0] == results[1] == results[3]


def test_a_reader_stopped_early_ends_its_decoding_threads(tmp_path):
    import threading

    folder = tmp_path / "seq"
    write_small(folder, n=12)
    seq = TumSequence(folder, decode_threads=2)
    frames = iter(seq)
    next(frames)
    assert any(t.name.startswith("tum-decode") for t in threading.enumerate())
    seq.close()
    assert not any(t.name.startswith("tum-decode") for t in threading.enumerate())


def test_a_tum_sequence_of_16_bit_pgm_depth_images_reads_like_its_pngs(tmp_path, real_data):
    # issue 9: 16-bit PGM depth (as many tools dump it) was refused in sequence folders
    names = ["tum_slambook_1_depth.png", "tum_slambook_2_depth.png"]
    folder = tum_download(tmp_path / "rgbd_dataset_freiburg2_desk", real_data, names)
    index = folder / "depth.txt"
    lines = []
    for line in index.read_text().splitlines():
        if line.startswith("#"):
            lines.append(line)
            continue
        stamp, name = line.split()
        depth = cv2.imread(str(folder / name), cv2.IMREAD_UNCHANGED)
        pgm = name.replace(".png", ".pgm")
        assert cv2.imwrite(str(folder / pgm), depth)
        (folder / name).unlink()
        lines.append(f"{stamp} {pgm}")
    index.write_text("\n".join(lines) + "\n")
    with TumSequence(folder) as frames:
        got = list(frames)
    assert len(got) == 2
    for frame, name in zip(got, names):
        np.testing.assert_array_equal(
            frame.depth, cv2.imread(str(real_data / name), cv2.IMREAD_UNCHANGED)
        )
