"""Per-frame latency stamps and their percentiles (wallguard.runtime.stamps)."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from interfaces.errors import ValidationError
from perception.pipeline import STAGES as PIPELINE_STAGES
from wallguard.runtime import stamps as latency


def _times(frame: int = 0, timings: dict[str, float] | None = None) -> latency.FrameTimes:
    timings = (
        timings
        if timings is not None
        else {
            "ground": 0.001,
            "deproject": 0.002,
            "voxel": 0.0005,
            "cluster": 0.001,
            "track": 0.0002,
        }
    )
    return latency.FrameTimes.from_timings(
        frame=frame,
        timestamp=frame / 30,
        arrival=10.0,
        perception_start=10.001,
        timings=timings,
        perception_end=10.006,
        force=10.0065,
        command=10.007,
    )


def test_stages_follow_the_perception_pipeline_order():
    assert latency.STAGES == tuple(PIPELINE_STAGES)


def test_stage_stamps_accumulate_perception_timings_from_its_start():
    t = _times()
    d = t.durations_ms()
    assert d["ground"] == pytest.approx(1.0)
    assert d["deproject"] == pytest.approx(2.0)
    assert d["track"] == pytest.approx(0.2)
    assert d["perception"] == pytest.approx(5.0)
    assert d["force"] == pytest.approx(0.5)
    assert d["command"] == pytest.approx(0.5)
    # arrival -> force includes the 1 ms the frame waited before perception started
    assert d["perception_to_force"] == pytest.approx(6.5)
    assert d["arrival_to_command"] == pytest.approx(7.0)


def test_stage_stamps_never_pass_the_end_of_perception():
    t = _times(timings={"ground": 1.0})  # a bogus timing longer than perception itself
    assert all(s <= t.perception_end for s in t.stages)


def test_missing_stages_count_as_zero_duration():
    t = _times(timings={})
    assert all(v == 0.0 for k, v in t.durations_ms().items() if k in latency.STAGES)


def test_decreasing_stamps_are_rejected_naming_the_frame():
    with pytest.raises(ValidationError, match="frame 7"):
        latency.FrameTimes(7, 0.0, 1.0, 0.5, (0.5,) * 5, 0.6, 0.7, 0.8)


def test_negative_stage_timing_is_rejected_naming_the_stage():
    with pytest.raises(ValidationError, match="voxel"):
        _times(timings={"voxel": -0.001})


def test_csv_row_matches_the_header_and_is_relative_to_the_origin():
    t = _times(frame=3)
    row = latency.csv_row(t, origin=10.0)
    assert len(row) == len(latency.CSV_COLUMNS)
    text = ",".join(latency.CSV_COLUMNS) + "\n" + ",".join(row) + "\n"
    parsed = next(csv.DictReader(io.StringIO(text)))
    assert float(parsed["arrival"]) == pytest.approx(0.0)
    assert float(parsed["after_command"]) == pytest.approx(0.007)
    assert float(parsed["perception_to_force_ms"]) == pytest.approx(6.5)


def test_percentiles_of_known_values():
    p = latency.percentiles(np.arange(1, 101, dtype=float))
    assert p["p50"] == pytest.approx(50.5)
    assert p["p99"] == pytest.approx(99.01)
    assert p["max"] == 100.0
    assert p["n"] == 100


def test_percentiles_of_nothing_are_nan_not_an_error():
    p = latency.percentiles([])
    assert p["n"] == 0 and np.isnan(p["p50"])


@given(st.lists(st.floats(min_value=0, max_value=1e4, allow_nan=False), min_size=1, max_size=200))
def test_percentiles_are_ordered(values):
    p = latency.percentiles(values)
    assert p["p50"] <= p["p95"] + 1e-9 <= p["p99"] + 2e-9 <= p["max"] + 3e-9


def test_summary_has_every_duration():
    s = latency.summarise([_times(k) for k in range(10)])
    assert set(s) == set(latency.DURATIONS)
    assert s["perception_to_force"]["p50"] == pytest.approx(6.5)
