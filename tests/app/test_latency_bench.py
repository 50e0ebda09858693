"""``wallguard bench latency`` runs and writes its figures (a smoke test: no timing claims)."""

from __future__ import annotations

import json

from wallguard.cli import main
from wallguard.runtime import stamps as latency


def test_the_latency_benchmark_writes_percentiles_for_ours_and_open3d_and_a_histogram(tmp_path):
    figures, histogram = tmp_path / "latency.json", tmp_path / "hist.png"
    status = main(
        [
            "bench",
            "latency",
            "--frames",
            "4",
            "--warmup",
            "1",
            "--resolutions",
            "96x72",
            "128x96",
            "--json",
            str(figures),
            "--png",
            str(histogram),
        ]
    )
    assert status == 0
    assert histogram.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(figures.read_text())
    assert set(data["resolutions"]) == {"96x72", "128x96"}
    entry = data["resolutions"]["96x72"]
    ours = entry["ours"]["latency_ms"]
    assert set(ours) == set(latency.DURATIONS)
    for name in ("perception_to_force", *latency.STAGES):
        p = ours[name]
        assert p["n"] == 4
        assert 0 <= p["p50"] <= p["p95"] <= p["p99"] <= p["max"]
    reference = entry["open3d_reference"]["latency_ms"]["perception_to_force"]
    assert reference["n"] == 4 and reference["p50"] > 0
    assert entry["speedup_p50"] > 0
    # the room's obstacles are found by both, and the two are compared frame by frame
    assert entry["ours"]["obstacles_per_frame"] >= 1
    assert entry["open3d_reference"]["obstacles_per_frame"] >= 1
    assert entry["comparison"]["frames"] == 4
    assert entry["same_obstacles"] == (entry["comparison"]["same_frames"] == 4)
    assert data["scene"] == "perception benchmark room"


def test_an_obstacle_that_appears_changes_the_command_within_the_confirmation_frames(tmp_path):
    from perception.params import TrackingParams

    figures = tmp_path / "latency.json"
    argv = ["bench", "latency", "--frames", "2", "--warmup", "0", "--no-reference"]
    assert main([*argv, "--resolutions", "160x120", "--json", str(figures)]) == 0
    appears = json.loads(figures.read_text())["resolutions"]["160x120"]["appears_to_command"]
    assert appears["settled"]  # the command was steady before the obstacle came
    assert appears["frames"] is not None, "the command never changed"
    # a new obstacle acts once perception reports it: at the latest when its track is
    # confirmed (earlier when hazards act on first sightings)
    assert 0 <= appears["frames"] <= TrackingParams().confirm_frames - 1
    period = appears["frame_period_ms"]
    assert appears["ms"] >= appears["frames"] * period
    assert appears["ms"] < (appears["frames"] + 1) * period + 1000.0
    before, after = appears["command_before"], appears["command_after"]
    assert after[0] < before[0]  # the obstacle ahead slows the robot down


def test_the_histogram_goes_beside_the_json_file_never_into_the_current_directory(
    tmp_path, monkeypatch
):
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    figures = tmp_path / "figures" / "latency.json"
    argv = ["bench", "latency", "--frames", "2", "--warmup", "0", "--no-reference"]
    assert main([*argv, "--resolutions", "96x72", "--json", str(figures)]) == 0
    assert (figures.parent / "latency_histogram.png").read_bytes()[:4] == b"\x89PNG"
    assert list(work.iterdir()) == []
    out = tmp_path / "elsewhere"
    assert main([*argv, "--resolutions", "96x72", "--out", str(out)]) == 0
    assert (out / "latency_histogram.png").is_file()
    assert list(work.iterdir()) == []


def test_a_bad_resolution_is_refused(capsys):
    assert main(["bench", "latency", "--resolutions", "640by480"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
