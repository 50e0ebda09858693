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
    # the room's obstacles are found by both
    assert entry["ours"]["obstacles_per_frame"] >= 1
    assert entry["open3d_reference"]["obstacles_per_frame"] >= 1


def test_a_bad_resolution_is_refused(capsys):
    assert main(["bench", "latency", "--resolutions", "640by480"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
