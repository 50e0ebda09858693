"""ROS 1 / ROS 2 bags: the real Hokuyo bag, bags written here from rendered frames, launch files."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from datasets.errors import RecordingError, TopicNotFoundError
from datasets.factory import describe
from datasets.render import SceneRenderer
from datasets.rosbag import (
    RosbagSource,
    choose_base_frame,
    compressed_depth,
    frame_to_base,
    launch_transforms,
)
from interfaces.sensor import Intrinsics, Mount, ScanGeometry, SensorDescription
from interfaces.state import RobotState

ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)


def test_the_real_hokuyo_bag_reads_as_two_scanners_mounted_per_its_launch_file(real_data):
    bag = real_data / "hokuyo_scans_demo.bag"
    digest = hashlib.sha256(bag.read_bytes()).hexdigest()
    with RosbagSource(bag) as frames:
        counts: dict[str, int] = {}
        stamps: dict[str, list[float]] = {}
        for frame in frames:
            counts[frame.meta["topic"]] = counts.get(frame.meta["topic"], 0) + 1
            stamps.setdefault(frame.meta["topic"], []).append(frame.timestamp)
            assert frame.ranges.shape == (726,)
        sensors = frames.sensors
    assert hashlib.sha256(bag.read_bytes()).hexdigest() == digest
    assert counts == {"/front_scan": 331, "/rear_scan": 330}
    for values in stamps.values():
        assert np.all(np.diff(values) >= 0)
        assert np.median(np.diff(values)) == pytest.approx(0.1, abs=0.01)  # 10 Hz
    front, rear = sensors["/front_scan"], sensors["/rear_scan"]
    assert front.scan == ScanGeometry(-2.356194496154785, 0.006135923322290182, 726)
    assert front.min_range == pytest.approx(0.02) and front.max_range == pytest.approx(5.6)
    assert (front.mount.x, front.mount.y, front.mount.z) == pytest.approx(
        (0.23565, -0.0005, 0.06795)
    )
    assert front.mount.rpy == pytest.approx((0.0, 0.0, 0.0))
    assert (rear.mount.x, rear.mount.y, rear.mount.z) == pytest.approx((-0.23832, 0.00542, 0.09888))
    assert abs(rear.mount.rpy[2]) == pytest.approx(math.pi, abs=1e-5)
    assert front.ground == "known"


def test_one_topic_of_the_hokuyo_bag_can_be_chosen(real_data):
    with RosbagSource(real_data / "hokuyo_scans_demo.bag", topics=["/rear_scan"]) as frames:
        assert len(frames) == 330
        assert {f.meta["topic"] for f in frames} == {"/rear_scan"}


def test_a_missing_topic_is_an_error_listing_the_topics(real_data):
    with pytest.raises(
        TopicNotFoundError, match=r"no topic '/scan'.*/front_scan \(sensor_msgs/msg/LaserScan\)"
    ):
        RosbagSource(real_data / "hokuyo_scans_demo.bag", topics=["/scan"])


def test_the_launch_file_gives_a_tree_with_the_robot_as_base(real_data):
    transforms = launch_transforms(real_data / "hokuyo_scans_demo.launch")
    assert set(transforms) == {"robot", "front_scanner", "rear_scanner"}
    assert choose_base_frame(transforms) == "robot"
    rear2base = frame_to_base(transforms, "rear_scanner", "robot")
    np.testing.assert_allclose(
        rear2base @ [1.0, 0.0, 0.0, 1.0], [-1.23832, 0.00542, 0.09888, 1.0], atol=1e-5
    )
    np.testing.assert_allclose(
        frame_to_base(transforms, "rear_scanner", "front_scanner")[:3, 3],
        [-0.47397, 0.00592, 0.03093],
        atol=1e-6,
    )
    assert frame_to_base(transforms, "rear_scanner", "elsewhere") is None


@pytest.mark.parametrize(
    "args",
    [
        'pkg="tf2_ros" type="static_transform_publisher" args="0.1 0.2 0.3 0.5 0 0 base_link cam"',
        'pkg="tf" type="static_transform_publisher" args="0.1 0.2 0.3 0.5 0 0 base_link cam 100"',
        'pkg="tf2_ros" type="static_transform_publisher" args="0.1 0.2 0.3 0 0 0.24740396 0.96891242 base_link cam"',
        'pkg="tf2_ros" exec="static_transform_publisher" args="--x 0.1 --y 0.2 --z 0.3 --yaw 0.5 --frame-id base_link --child-frame-id cam"',
    ],
)
def test_launch_files_of_every_static_transform_form_agree(tmp_path, args):
    launch = tmp_path / "a.launch"
    launch.write_text(f'<launch><node name="t" {args}/></launch>')
    parent, cam2base = launch_transforms(launch)["cam"]
    assert parent == "base_link"
    np.testing.assert_allclose(cam2base[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(math.atan2(cam2base[1, 0], cam2base[0, 0]), 0.5, atol=1e-7)


def test_a_bad_launch_file_is_named(tmp_path):
    launch = tmp_path / "a.launch"
    launch.write_text(
        '<launch><node name="t" type="static_transform_publisher" args="1 2 base cam"/></launch>'
    )
    with pytest.raises(
        RecordingError, match=r"a.launch node 't': static transform arguments '1 2 base cam'"
    ):
        launch_transforms(launch)
    launch.write_text("<launch><node")
    with pytest.raises(RecordingError, match="not valid launch XML"):
        launch_transforms(launch)


# -- bags written from rendered frames ----------------------------------------------------

CAMERA = SensorDescription(
    kind="depth",
    intrinsics=Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5),
    mount=Mount.from_rpy(0.12, 0.0, 0.3, 0.0, 0.3, 0.0),
)
SCANNER = SensorDescription(
    kind="scan",
    scan=ScanGeometry(-2.0, 0.01, 400),
    min_range=0.05,
    max_range=8.0,
    mount=Mount.from_rpy(0.2, 0.0, 0.1, 0.0, 0.0, 0.0),
)


def _msgs(store, ros1: bool):
    t = store.types
    Time = t["builtin_interfaces/msg/Time"]

    def header(stamp: float, frame: str):
        sec = int(stamp)
        fields = {"stamp": Time(sec=sec, nanosec=round((stamp - sec) * 1e9)), "frame_id": frame}
        if ros1:
            fields["seq"] = 0
        return t["std_msgs/msg/Header"](**fields)

    return t, header


def render_for_bag(small_scene, n=3):
    renderer = SceneRenderer(small_scene)
    states = [RobotState(t=10.0 + i * 0.1, x=0.1 * i, y=0.0, theta=0.0) for i in range(n)]
    depth = [renderer.depth(CAMERA, s) for s in states]
    scans = [renderer.scan(SCANNER, s) for s in states]
    return states, depth, scans


def write_bag(path: Path, small_scene, ros1: bool, stamps_backwards: bool = False):
    """A bag with LaserScan, PointCloud2, Image + CameraInfo, CompressedImage and /tf_static."""
    store = ROS1 if ros1 else ROS2
    t, header = _msgs(store, ros1)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    states, depths, scans = render_for_bag(small_scene)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        writer = Writer(path, version=9)
    intr = CAMERA.intrinsics
    with writer:
        conns = {
            name: writer.add_connection(topic, msgtype, typestore=store)
            for name, topic, msgtype in [
                ("scan", "/scan", "sensor_msgs/msg/LaserScan"),
                ("cloud", "/camera/points", "sensor_msgs/msg/PointCloud2"),
                ("image", "/camera/depth/image_raw", "sensor_msgs/msg/Image"),
                ("info", "/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo"),
                (
                    "packed",
                    "/camera/depth/image_raw/compressedDepth",
                    "sensor_msgs/msg/CompressedImage",
                ),
            ]
        }
        opt2base = CAMERA.mount.optical2base()
        from scipy.spatial.transform import Rotation

        q = Rotation.from_matrix(opt2base[:3, :3]).as_quat()
        tfs = []
        for child, m, quat in [
            ("camera_optical", opt2base[:3, 3], q),
            ("laser", (0.2, 0.0, 0.1), (0.0, 0.0, 0.0, 1.0)),
        ]:
            tfs.append(
                t["geometry_msgs/msg/TransformStamped"](
                    header=header(0.0, "base_link"),
                    child_frame_id=child,
                    transform=t["geometry_msgs/msg/Transform"](
                        translation=t["geometry_msgs/msg/Vector3"](x=m[0], y=m[1], z=m[2]),
                        rotation=t["geometry_msgs/msg/Quaternion"](
                            x=quat[0], y=quat[1], z=quat[2], w=quat[3]
                        ),
                    ),
                )
            )
        if ros1:
            # ROS 1: the mounts come from a launch file beside the bag (same stem)
            nodes = [
                f'<node name="tf{k}" pkg="tf2_ros" type="static_transform_publisher" '
                f'args="{m[0]} {m[1]} {m[2]} {quat[0]} {quat[1]} {quat[2]} {quat[3]} base_link {child}"/>'
                for k, (child, m, quat) in enumerate(
                    [
                        ("camera_optical", opt2base[:3, 3], q),
                        ("laser", (0.2, 0.0, 0.1), (0.0, 0.0, 0.0, 1.0)),
                    ]
                )
            ]
            path.with_suffix(".launch").write_text("<launch>" + "".join(nodes) + "</launch>")
        else:
            tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
            writer.write(
                tf,
                1,
                serialize(t["tf2_msgs/msg/TFMessage"](transforms=tfs), "tf2_msgs/msg/TFMessage"),
            )
        matrices = {
            "d": np.zeros(5),
            "k": np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1.0]),
            "r": np.eye(3).ravel(),
            "p": np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1.0, 0]),
        }
        if ros1:  # ROS 1 spells them D, K, R, P
            matrices = {k.upper(): v for k, v in matrices.items()}
        info = t["sensor_msgs/msg/CameraInfo"](
            header=header(states[0].t, "camera_optical"),
            height=intr.height,
            width=intr.width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=t["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            ),
            **matrices,
        )
        writer.write(conns["info"], 2, serialize(info, "sensor_msgs/msg/CameraInfo"))
        for i, (state, depth, scan) in enumerate(zip(states, depths, scans)):
            stamp = state.t if not (stamps_backwards and i == 2) else states[0].t - 1.0
            ns = int(state.t * 1e9)
            ranges = scan.ranges
            msg = t["sensor_msgs/msg/LaserScan"](
                header=header(stamp, "laser"),
                angle_min=SCANNER.scan.angle_min,
                angle_max=SCANNER.scan.angle_min + SCANNER.scan.angle_increment * 399,
                angle_increment=SCANNER.scan.angle_increment,
                time_increment=0.0,
                scan_time=0.1,
                range_min=0.05,
                range_max=8.0,
                ranges=ranges,
                intensities=np.zeros(0, np.float32),
            )
            writer.write(conns["scan"], ns, serialize(msg, "sensor_msgs/msg/LaserScan"))
            mm = np.rint(depth.depth * 1000).astype("<u2")
            image = t["sensor_msgs/msg/Image"](
                header=header(stamp, "camera_optical"),
                height=intr.height,
                width=intr.width,
                encoding="16UC1",
                is_bigendian=0,
                step=intr.width * 2 + 8,  # rows padded by 8 bytes
                data=np.concatenate(
                    [mm.view(np.uint8), np.zeros((intr.height, 8), np.uint8)], axis=1
                ).ravel(),
            )
            writer.write(conns["image"], ns, serialize(image, "sensor_msgs/msg/Image"))
            _ok, png = cv2.imencode(".png", mm.astype(np.uint16))
            packed = t["sensor_msgs/msg/CompressedImage"](
                header=header(stamp, "camera_optical"),
                format="16UC1; compressedDepth png",
                data=np.concatenate([np.zeros(12, np.uint8), png.ravel()]),
            )
            writer.write(conns["packed"], ns, serialize(packed, "sensor_msgs/msg/CompressedImage"))
            v, u = np.mgrid[0 : intr.height, 0 : intr.width]
            z = depth.depth.astype(np.float32)
            pts = np.stack(
                [(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=-1
            ).astype("<f4")
            padded = np.zeros((intr.height, intr.width, 4), "<f4")  # x y z + padding: point_step 16
            padded[..., :3] = pts
            fields = [
                t["sensor_msgs/msg/PointField"](name=n, offset=4 * k, datatype=7, count=1)
                for k, n in enumerate("xyz")
            ]
            cloud = t["sensor_msgs/msg/PointCloud2"](
                header=header(stamp, "camera_optical"),
                height=intr.height,
                width=intr.width,
                fields=fields,
                is_bigendian=False,
                point_step=16,
                row_step=16 * intr.width,
                data=padded.view(np.uint8).ravel(),
                is_dense=False,
            )
            writer.write(conns["cloud"], ns, serialize(cloud, "sensor_msgs/msg/PointCloud2"))
    return states, depths, scans


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_scans_clouds_and_images_written_to_a_bag_read_back(tmp_path, small_scene, ros1):
    path = tmp_path / ("rendered.bag" if ros1 else "rendered")
    states, depths, scans = write_bag(path, small_scene, ros1)
    assert describe(path) == "rosbag"  # open_source picks this reader for .bag and ROS 2 folders
    with RosbagSource(path) as frames:
        got = list(frames)
        sensors = frames.sensors
    by_topic: dict[str, list] = {}
    for frame in got:
        by_topic.setdefault(frame.meta["topic"], []).append(frame)
    assert {k: len(v) for k, v in by_topic.items()} == dict.fromkeys(
        [
            "/scan",
            "/camera/points",
            "/camera/depth/image_raw",
            "/camera/depth/image_raw/compressedDepth",
        ],
        3,
    )
    for frame, scan, state in zip(by_topic["/scan"], scans, states):
        np.testing.assert_array_equal(frame.ranges, scan.ranges)
        assert frame.timestamp == pytest.approx(state.t, abs=1e-6)
    for topic in ("/camera/depth/image_raw", "/camera/depth/image_raw/compressedDepth"):
        for frame, depth in zip(by_topic[topic], depths):
            np.testing.assert_array_equal(
                frame.depth, np.rint(depth.depth * 1000).astype(np.uint16)
            )
        sensor = sensors[topic]
        assert sensor.intrinsics == CAMERA.intrinsics and sensor.depth_scale == 1000.0
        # the image frame is the optical frame: the mount is the camera body's
        np.testing.assert_allclose(
            np.asarray(sensor.mount.rotation), np.asarray(CAMERA.mount.rotation), atol=1e-7
        )
        np.testing.assert_allclose([sensor.mount.x, sensor.mount.z], [0.12, 0.3], atol=1e-9)
    cloud = by_topic["/camera/points"][0]
    assert cloud.points.shape == (60, 80, 3) and cloud.meta["frame"] == "body"
    np.testing.assert_allclose(cloud.points[..., 2], depths[0].depth, atol=1e-6)
    # the cloud's mount maps its points to the base frame: the floor lands at z = 0
    mount = sensors["/camera/points"].mount
    points_base = cloud.points.reshape(-1, 3) @ np.asarray(mount.rotation).T + (
        mount.x,
        mount.y,
        mount.z,
    )
    floor = cloud.points.reshape(-1, 3)[:, 2] > 0
    assert np.percentile(np.abs(points_base[floor, 2]), 50) < 1e-4
    assert sensors["/scan"].mount.x == pytest.approx(0.2)


def test_a_timestamp_going_backwards_is_an_error_or_a_counted_skip(tmp_path, small_scene):
    path = tmp_path / "back"
    write_bag(path, small_scene, ros1=False, stamps_backwards=True)
    with pytest.raises(
        RecordingError, match=r"topic /scan message 2: timestamp 9.000000 is before"
    ):
        list(RosbagSource(path, topics=["/scan"]))
    source = RosbagSource(path, skip_bad=True)
    assert len(list(source)) == 8 and len(source.skipped) == 4


def test_images_without_camera_info_need_a_sensor(tmp_path, small_scene):
    path = tmp_path / "b.bag"
    write_bag(path, small_scene, ros1=True)
    # a sensor description supplies what the bag lacks (and overrides it)
    with RosbagSource(path, topics=["/camera/depth/image_raw"], sensor=CAMERA) as frames:
        assert all(f.sensor == CAMERA for f in frames)


def test_a_topic_of_an_unreadable_type_is_refused(tmp_path, small_scene):
    path = tmp_path / "c.bag"
    write_bag(path, small_scene, ros1=True)
    with pytest.raises(RecordingError, match="is sensor_msgs/msg/CameraInfo, not one of"):
        RosbagSource(path, topics=["/camera/depth/camera_info"])
    with pytest.raises(RecordingError, match="cannot open as a ROS bag"):
        (tmp_path / "junk.bag").write_bytes(b"not a bag")
        RosbagSource(tmp_path / "junk.bag")


def test_compressed_float_depth_decodes_through_its_quantisation_header():
    # compressedDepth 32FC1: PNG of round(a / z + b) with the (a, b) floats in the header
    a, b = 1000.0, -10.0
    z = np.array([[1.0, 2.0], [4.0, 0.0]], np.float32)
    raw = np.where(z > 0, np.rint(a / np.where(z > 0, z, 1) + b), 0).astype(np.uint16)
    header = np.concatenate(
        [np.zeros(4, np.uint8), np.frombuffer(np.array([a, b], "<f4").tobytes(), np.uint8)]
    )
    png = cv2.imencode(".png", raw)[1].ravel()

    class Msg:
        format = "32FC1; compressedDepth png"
        data = np.concatenate([header, png])

    np.testing.assert_allclose(compressed_depth(Msg(), "x"), z, rtol=1e-6)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    args=st.lists(
        st.sampled_from(
            [
                "0",
                "1.5",
                "-2",
                "nan",
                "base",
                "cam",
                "--x",
                "--frame-id",
                "--child-frame-id",
                "--qw",
                "0.0",
            ]
        ),
        max_size=11,
    )
)
def test_arbitrary_static_transform_arguments_raise_only_recording_errors(tmp_path, args):
    launch = tmp_path / "fuzz.launch"
    launch.write_text(
        f'<launch><node name="f" type="static_transform_publisher" args="{" ".join(args)}"/></launch>'
    )
    try:
        transforms = launch_transforms(launch)
    except RecordingError:
        return
    for parent, child2parent in transforms.values():
        assert isinstance(parent, str) and child2parent.shape == (4, 4)
        assert np.all(np.isfinite(child2parent))


def write_scan_bag(path: Path, n: int = 24) -> list[int]:
    """A ROS 1 bag of ``n`` LaserScans in several small chunks; returns the byte offsets
    of its chunk records."""
    from rosbags.rosbag1 import Writer

    t = ROS1.types
    writer = Writer(path)
    writer.chunk_threshold = 3000  # a few scans per chunk
    with writer:
        conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ROS1)
        for i in range(n):
            stamp = 10.0 + 0.1 * i
            sec = int(stamp)
            header = t["std_msgs/msg/Header"](
                seq=i,
                stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9)),
                frame_id="laser",
            )
            msg = t["sensor_msgs/msg/LaserScan"](
                header=header,
                angle_min=-1.0,
                angle_max=1.0,
                angle_increment=0.01,
                time_increment=0.0,
                scan_time=0.1,
                range_min=0.05,
                range_max=8.0,
                ranges=np.full(201, 2.0, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            data = ROS1.serialize_ros1(msg, "sensor_msgs/msg/LaserScan")
            writer.write(conn, round(stamp * 1e9), data)
    raw = path.read_bytes()
    chunks, at = [], raw.find(b"op=\x05")
    while at >= 0:
        chunks.append(at)
        at = raw.find(b"op=\x05", at + 1)
    return chunks


def damage_bag(path: Path, chunks: list[int]) -> None:
    """Overwrite a message record header in the bag's fourth chunk (rosbags: 'ReaderError:
    Header field could not be parsed')."""
    raw = bytearray(path.read_bytes())
    raw[chunks[3] + 60 : chunks[3] + 68] = b"\xff" * 8
    path.write_bytes(bytes(raw))


def test_a_damaged_bag_is_an_error_naming_it_or_with_skip_bad_its_rest_is_one_skip(tmp_path):
    path = tmp_path / "damaged.bag"
    chunks = write_scan_bag(path)
    assert len(chunks) >= 5
    assert len(list(RosbagSource(path))) == 24  # intact, every scan reads
    damage_bag(path, chunks)
    with pytest.raises(RecordingError, match=r"damaged\.bag message \d+ .*damaged after \d+"):
        list(RosbagSource(path))
    source = RosbagSource(path, skip_bad=True)
    frames = list(source)
    assert 0 < len(frames) < 24
    (skip,) = source.skipped
    assert f"message {len(frames)} (of 24 on /scan)" in skip.where
    assert f"the remaining {24 - len(frames)} messages are skipped" in skip.reason


def test_process_of_a_damaged_bag_exits_2_naming_it_or_with_skip_bad_processes_what_reads(
    tmp_path, capsys
):
    import json

    from wallguard.cli import main

    path = tmp_path / "damaged.bag"
    damage_bag(path, write_scan_bag(path))
    argv = ["process", str(path), "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "damaged.bag" in err and "damaged after" in err and "Traceback" not in err
    assert main([*argv, "--skip-bad", "--overwrite"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["skipped_frames"] == 1
    assert 0 < summary["frames"] < 24
    assert "messages are skipped" in summary["skipped"][0]
