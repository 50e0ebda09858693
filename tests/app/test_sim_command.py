"""``wallguard sim``: the files it writes, and clear errors."""

from __future__ import annotations

import csv
import json

import numpy as np

from wallguard.cli import main
from wallguard.sim import TRAJECTORY_COLUMNS, read_trajectory

SCENE = """
duration = 4.0
dt = 0.05
params = "paper-exp1"
[robot]
speed = 0.4
goal = [3.0, 0.0]
[[obstacles]]
kind = "circle"
center = [1.5, 0.15]
radius = 0.15
"""

SUMMARY_KEYS = {
    "reached_goal",
    "collided",
    "min_clearance_m",
    "time_s",
    "time_to_goal_s",
    "stopped",
    "stop_time_s",
    "path_length_m",
    "max_speed_mps",
    "max_accel_mps2",
    "max_jerk_mps3",
}


def test_sim_writes_trajectory_summary_and_resolved_params(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out = tmp_path / "out"
    assert main(["sim", str(scene), "--out", str(out), "--be", "3.0", "--plots"]) == 0
    with (out / "trajectory.csv").open() as handle:
        header = next(csv.reader(handle))
    assert (
        tuple(header)
        == TRAJECTORY_COLUMNS
        == (
            "t",
            "x",
            "y",
            "theta",
            "vx",
            "vy",
            "speed",
            "fx",
            "fy",
            "clearance",
            "cmd_vx",
            "cmd_vy",
            "emergency",
        )
    )
    trajectory = read_trajectory(out / "trajectory.csv")
    assert trajectory[0, 0] == 0.0 and abs(trajectory[1, 0] - 0.05) < 1e-9
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert abs(summary["min_clearance_m"] - trajectory[:, 9].min()) < 1e-6
    params = json.loads((out / "params.json").read_text())
    assert params["robot"]["damping"] == [3.0, 3.0] and params["layers"][0]["radius"] == 0.6
    assert (out / "path.png").exists() and (out / "timeseries.png").exists()
    # the obstacle sits just off the path: the robot was pushed to the other side
    assert trajectory[:, 2].min() < -0.02


def test_sim_reports_a_bad_scene_file_and_writes_nothing(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[robot]\nmode = "goal"\n')
    out = tmp_path / "out"
    assert main(["sim", str(scene), "--out", str(out)]) == 2
    assert "mode 'goal' needs field 'goal'" in capsys.readouterr().err
    assert not out.exists()


def test_sim_reports_a_missing_scene(tmp_path, capsys):
    assert main(["sim", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.toml" in capsys.readouterr().err


def test_sim_with_depth_perception_sets_the_perceived_and_exact_runs_side_by_side(tmp_path):
    """`--perception depth` renders the camera at every frame and feeds perceived obstacles
    to the model; it stops before a pillar like the run on exact obstacles does."""
    scene = tmp_path / "pillar.toml"
    scene.write_text(
        'duration = 12.0\ndt = 0.02\nparams = "paper-exp2"\n'
        '[robot]\nmode = "constant"\nvelocity = [0.2, 0.0]\n'
        '[[obstacles]]\nkind = "circle"\ncenter = [2.0, 0.0]\nradius = 0.2\nheight = 0.6\n'
    )
    out = tmp_path / "out"
    argv = [
        "sim",
        str(scene),
        "--out",
        str(out),
        "--perception",
        "depth",
        "--resolution",
        "160x120",
    ]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["perception"] == "depth"
    side_by_side = summary["comparison"]
    assert set(side_by_side) >= {"min_clearance_m", "time_to_goal_s", "final_clearance_m"}
    assert side_by_side["collided"] == {"perceived": False, "oracle": False}
    assert side_by_side["stopped"]["oracle"]
    perceived = side_by_side["final_clearance_m"]["perceived"]
    oracle = side_by_side["final_clearance_m"]["oracle"]
    assert abs(perceived - oracle) < 0.1  # within two 5 cm voxels
    # the perceived run holds its place too; depth noise on the nearest point, through the
    # stiff wall (K = 1000 N/m), leaves it trembling by a few cm/s rather than still
    trajectory = read_trajectory(out / "trajectory.csv")
    last = trajectory[trajectory[:, 0] >= 10.0]
    assert np.ptp(last[:, 1]) < 0.02 and np.median(last[:, 6]) < 0.03
