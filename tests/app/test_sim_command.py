"""``wallguard sim``: the files it writes, and clear errors."""

from __future__ import annotations

import csv
import json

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
        == ("t", "x", "y", "theta", "vx", "vy", "speed", "fx", "fy", "clearance")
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
