"""The rerun recording of a closed-loop run, read back with rerun's chunk API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avoidance import resolve_params
from datasets.scene import load_scene
from robot.diffdrive import DiffDriveParams
from wallguard import rerun_log
from wallguard.runtime.frame_sources import SyntheticSource, TickFrames
from wallguard.runtime.loop import Loop, LoopParams, VirtualClock, run_live
from wallguard.runtime.operators import scene_operator
from wallguard.runtime.perceivers import OraclePerceiver
from wallguard.runtime.robot_backends import SimRobot


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Ten seconds of the paper's experiment 2 (straight at 0.2 m/s into a row of
    obstacles), exact obstacles, logged to an .rrd."""
    scene = load_scene("paper_exp2")
    params = resolve_params(scene.params)
    r = scene.robot
    robot = SimRobot((r.x, r.y, r.theta), DiffDriveParams(wheel_base=r.wheel_base))
    clock = VirtualClock()

    def pose(t: float) -> tuple[float, float, float]:
        robot.advance(t)
        return robot.true_pose()

    path = tmp_path_factory.mktemp("rerun") / "run.rrd"
    rec = rerun_log.to_file(path, recording_id="test-exp2")
    logger = rerun_log.RerunLogger(rec, params, robot_radius=r.radius, scene=scene)
    source = SyntheticSource(TickFrames(), clock, pose, rate=20)
    loop = Loop(
        OraclePerceiver(scene, robot.true_pose),
        params,
        scene_operator(scene),
        robot,
        settings=LoopParams(speed_limit=0.5),
        sinks=[logger],
    )
    ticks = []
    run_live(loop, source, clock, duration=10.0, on_tick=ticks.append)
    logger.close()
    return path, ticks, params


def _column(tables, entity, column):
    table = tables[entity]
    return [v for v in table.column(column).to_pylist() if v is not None]


def test_the_recording_has_the_documented_entities(recorded):
    path, _, _ = recorded
    tables = rerun_log.read_back(path)
    for entity in (
        "/world",
        "/world/robot",
        "/world/robot/walls",
        "/world/robot/body",
        "/world/robot/obstacles",
        "/world/robot/obstacles/nearest",
        "/world/force",
        "/world/velocity",
        "/world/trajectory",
        "/world/scene/obstacles/cylinders",
        "/plots/velocity/speed",
        "/plots/velocity/x",
        "/plots/velocity/y",
        "/plots/force/x",
        "/plots/force/y",
        "/plots/latency/perception_to_force_ms",
    ):
        assert entity in tables, entity


def test_the_recording_carries_a_blueprint(recorded):
    from rerun.chunk import RrdReader

    path, _, _ = recorded
    assert len(RrdReader(str(path)).blueprints()) == 1


def test_force_series_equal_the_loops_forces_frame_by_frame(recorded):
    path, ticks, _ = recorded
    tables = rerun_log.read_back(path)
    frames = _column(tables, "/plots/force/x", "frame")
    fx = [v[0] for v in _column(tables, "/plots/force/x", "Scalars:scalars")]
    assert frames == [t.index for t in ticks]
    assert fx == pytest.approx([float(t.force[0]) for t in ticks], rel=1e-6, abs=1e-9)
    assert max(abs(v) for v in fx) > 0.01  # the obstacles did push


def test_speed_series_is_the_corrected_speed(recorded):
    path, ticks, _ = recorded
    tables = rerun_log.read_back(path)
    speed = [v[0] for v in _column(tables, "/plots/velocity/speed", "Scalars:scalars")]
    assert speed == pytest.approx([t.speed for t in ticks], rel=1e-6, abs=1e-9)


def test_virtual_walls_are_circles_of_the_layer_radii(recorded):
    path, _, params = recorded
    tables = rerun_log.read_back(path)
    strips = _column(tables, "/world/robot/walls", "LineStrips3D:strips")[0]
    radii = sorted(float(np.hypot(*np.asarray(s)[:, :2].T).mean()) for s in strips)
    assert radii == pytest.approx(sorted(layer.radius for layer in params.layers), rel=1e-3)


def test_obstacle_boxes_carry_the_track_ids_as_labels(recorded):
    path, ticks, _ = recorded
    tables = rerun_log.read_back(path)
    labels = _column(tables, "/world/robot/obstacles", "Boxes3D:labels")
    ids = _column(tables, "/world/robot/obstacles", "Boxes3D:class_ids")
    assert labels[-1] == [f"id {o.id}" for o in ticks[-1].obstacles]
    assert ids[-1] == [o.id for o in ticks[-1].obstacles]


def test_force_arrow_starts_at_the_robot_and_scales_the_force(recorded):
    path, ticks, _ = recorded
    tables = rerun_log.read_back(path)
    vectors = _column(tables, "/world/force", "Arrows3D:vectors")
    origins = _column(tables, "/world/force", "Arrows3D:origins")
    last = ticks[-1]
    scale = rerun_log.RerunSettings().force_scale
    assert vectors[-1][0][:2] == pytest.approx(
        [last.force[0] * scale, last.force[1] * scale], rel=1e-5, abs=1e-7
    )
    assert origins[-1][0][:2] == pytest.approx(list(last.pose[:2]), rel=1e-5, abs=1e-6)


def test_trajectory_ends_where_the_robot_is(recorded):
    path, ticks, _ = recorded
    tables = rerun_log.read_back(path)
    strip = np.asarray(_column(tables, "/world/trajectory", "LineStrips3D:strips")[-1][0])
    assert math.hypot(*(strip[-1, :2] - np.array(ticks[-1].pose[:2]))) < 0.02
    assert strip[0, :2] == pytest.approx([0.0, 0.0], abs=0.02)


def test_wallguard_live_records_depth_points_and_plots_and_writes_its_files(tmp_path):
    from wallguard import outputs as out_files
    from wallguard.cli import main

    perception = tmp_path / "perception.toml"
    perception.write_text("threads = 1\n", encoding="utf-8")  # predictable on a shared machine
    rrd, out = tmp_path / "live.rrd", tmp_path / "out"
    status = main(
        [
            "live",
            "--sensor",
            "synthetic:paper_exp2",
            "--robot",
            "sim",
            "--fast",
            "--width",
            "80",
            "--height",
            "60",
            "--duration",
            "3",
            "--rerun",
            str(rrd),
            "--out",
            str(out),
            "--perception-params",
            str(perception),
        ]
    )
    assert status == 0
    tables = rerun_log.read_back(rrd)
    for entity in (
        "/world/robot/camera",
        "/world/robot/camera/depth",
        "/world/robot/points",
        "/plots/force/x",
    ):
        assert entity in tables, entity
    depth = tables["/world/robot/camera/depth"]
    assert (
        len([f for f in depth.column("frame").to_pylist() if f is not None]) == 46
    )  # 3 s at 15 fps
    commands = out_files.read_csv(out / "commands.csv")
    assert len(commands["frame"]) == 46
    assert (out / "summary.json").exists()


def test_process_logs_images_and_clouds_of_every_nth_frame_only_with_rerun_every(tmp_path):
    from wallguard.cli import main

    sequence = tmp_path / "seq"
    assert (
        main(
            [
                "render",
                "paper_exp2",
                "--out",
                str(sequence),
                "--stationary",
                "--duration",
                "1",
                "--fps",
                "10",
                "--sensor",
                "realsense-d435",
            ]
        )
        == 0
    )
    rrd = tmp_path / "run.rrd"
    assert (
        main(
            [
                "process",
                str(sequence),
                "--out",
                str(tmp_path / "out"),
                "--rerun",
                str(rrd),
                "--rerun-every",
                "3",
            ]
        )
        == 0
    )
    tables = rerun_log.read_back(rrd)
    depth_frames = [
        f for f in tables["/world/robot/camera/depth"].column("frame").to_pylist() if f is not None
    ]
    point_frames = [
        f for f in tables["/world/robot/points"].column("frame").to_pylist() if f is not None
    ]
    n_frames = len(
        [
            line
            for line in (sequence / "depth.txt").read_text().splitlines()
            if line and not line.startswith("#")
        ]
    )
    assert depth_frames == point_frames == list(range(0, n_frames, 3))
    # the force plot still has every frame
    assert len(_column(tables, "/plots/force/x", "frame")) == n_frames
    with pytest.raises(SystemExit) as refused:
        main(["process", str(sequence), "--out", str(tmp_path / "o2"), "--rerun-every", "0"])
    assert refused.value.code == 2
