"""``wallguard render``: writes a sequence, or nothing at all."""

from __future__ import annotations

import json

import pytest

from datasets.sensor_models import load_preset
from datasets.tum import TumSequence
from wallguard.cli import main


def test_render_writes_a_readable_sequence_along_the_straight_path(tmp_path, capsys):
    out = tmp_path / "corridor"
    assert (
        main(["render", "corridor_doorway", "--out", str(out), "--fps", "2", "--duration", "1"])
        == 0
    )
    assert "wrote 3 depth frames of 'corridor_doorway'" in capsys.readouterr().out
    meta = json.loads((out / "sequence.json").read_text())
    assert meta["trajectory"] == "straight" and meta["sensor"] == "kinect" and meta["frames"] == 3
    frames = list(TumSequence(out))
    assert [f.timestamp for f in frames] == [0.0, 0.5, 1.0]
    xs = [f.meta["truth"].robot.x for f in frames]
    assert xs == pytest.approx([0.0, 0.15, 0.3])  # 0.3 m/s toward the goal
    assert frames[0].sensor == load_preset("kinect").sensor


def test_render_follows_a_trajectory_csv_with_a_scan_sensor(tmp_path):
    csv = tmp_path / "trajectory.csv"
    csv.write_text("t,x,y,theta,vx,vy,omega,f\n0,0.3,0,0,0,0,0,0\n2,0.9,0.2,0.3,0,0,0,0\n")
    out = tmp_path / "scans"
    code = main(
        [
            "render",
            "cluttered_room",
            "--out",
            str(out),
            "--sensor",
            "hokuyo-urg04lx",
            "--trajectory",
            str(csv),
            "--fps",
            "1",
        ]
    )
    assert code == 0
    frames = list(TumSequence(out))
    assert len(frames) == 3 and frames[1].meta["truth"].robot.x == pytest.approx(0.6)
    assert frames[0].ranges.shape == (726,)


def test_render_refuses_an_existing_folder_unless_forced(tmp_path, capsys):
    out = tmp_path / "seq"
    args = [
        "render",
        "office",
        "--out",
        str(out),
        "--stationary",
        "--fps",
        "1",
        "--duration",
        "1",
        "--no-noise",
    ]
    assert main(args) == 0
    before = sorted(p.name for p in (out / "depth").iterdir())
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err
    assert main([*args, "--force", "--seed", "3"]) == 0
    assert sorted(p.name for p in (out / "depth").iterdir()) == before


def test_a_failed_render_leaves_no_sequence_behind(tmp_path, capsys):
    sensor = load_preset("kinect").sensor
    bare = tmp_path / "no_mount.toml"
    text = sensor.to_toml().split("[mount]")[0].replace('ground = "known"', 'ground = "auto"')
    bare.write_text(text)
    assert (
        main(
            [
                "render",
                "office",
                "--out",
                str(tmp_path / "seq"),
                "--sensor",
                str(bare),
                "--duration",
                "0.1",
            ]
        )
        == 2
    )
    assert "no [mount]" in capsys.readouterr().err
    csv = tmp_path / "bad.csv"
    csv.write_text("t,x,y\n0,0,0\n")
    assert main(["render", "office", "--out", str(tmp_path / "seq"), "--trajectory", str(csv)]) == 2
    assert "lacks column(s) ['theta']" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "no_mount.toml"]
