"""The real recordings in tests/data/real process end to end (``wallguard process``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from wallguard import outputs as out_files
from wallguard.cli import main

REAL = Path(__file__).resolve().parents[1] / "data" / "real"  # tests/data/real


def _real(name: str) -> str:
    path = REAL / name
    # the recordings are in the project (tests/data/real): a missing file is a failure
    assert path.is_file(), f"missing real recording {path} (tests/data/real)"
    return str(path)


KINECT = [
    "kinect_20121214T142255.814212_depth.tiff",
    "kinect_20121214T142256.068683_depth.tiff",
    "kinect_20121214T142256.332395_depth.tiff",
]


def _process(tmp_path: Path, sources: list[str], *extra: str) -> dict:
    out = tmp_path / "out"
    one_thread = tmp_path / "perception.toml"  # predictable on a shared machine
    one_thread.write_text("threads = 1\n", encoding="utf-8")
    assert (
        main(
            ["process", *sources, "--out", str(out), "--perception-params", str(one_thread), *extra]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    records = out_files.read_obstacles(out / "obstacles.jsonl")
    commands = out_files.read_csv(out / "commands.csv")
    assert len(records) == len(commands["frame"]) == summary["frames"] > 0
    return {"summary": summary, "records": records, "commands": commands}


def test_a_tum_depth_png_processes(tmp_path):
    run = _process(tmp_path, [_real("tum_open3d_depth.png")])
    assert run["summary"]["reader"] == "images"
    # one frame: perception clusters it, but no track is confirmed from a single frame
    assert run["records"][0]["detections"]


def test_the_three_kinect_frames_process_as_a_sequence_and_the_nearest_obstacle_stays_put(tmp_path):
    run = _process(tmp_path, [_real(name) for name in KINECT])
    records = run["records"]
    assert len(records) == 3
    nearest = [min(math.hypot(*d["nearest"]) for d in r["detections"]) for r in records]
    # the camera did not move: the nearest obstacle stays within 5 cm over 0.5 s
    assert max(nearest) - min(nearest) < 0.05
    assert 0.4 < nearest[0] < 1.8  # the data's depths are 0.67 - 1.71 m
    assert records[-1]["obstacles"]  # tracks confirmed on the third frame


def test_the_realsense_bag_processes(tmp_path):
    run = _process(tmp_path, [_real("d435_one_frame.bag")])
    assert run["summary"]["reader"] == "realsense"


def test_the_two_scanner_hokuyo_bag_processes_with_both_scanners(tmp_path):
    run = _process(tmp_path, [_real("hokuyo_scans_demo.bag")], "--limit", "120")
    summary = run["summary"]
    assert summary["reader"] == "rosbag"
    assert "/front_scan" in summary["sensor"] and "/rear_scan" in summary["sensor"]
    assert summary["frames"] == 120
    assert summary["frames_with_obstacles"] > 100
    # obstacles of both scanners at once: in front of and behind the robot
    last = run["records"][-1]["obstacles"]
    assert any(o["nearest"][0] > 0 for o in last) and any(o["nearest"][0] < 0 for o in last)
