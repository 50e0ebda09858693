"""The run's safety figures (comfort peaks outside emergencies, unintended motion, ...)."""

from __future__ import annotations

import numpy as np
import pytest

from avoidance import safety_summary

DT = 0.1


def series(speeds, command=None, emergency=None):
    speeds = np.asarray(speeds, dtype=np.float64)
    n = len(speeds)
    t = np.arange(n) * DT
    out = np.stack([speeds, np.zeros(n)], axis=1)
    op = out.copy() if command is None else np.tile(np.asarray(command, dtype=np.float64), (n, 1))
    flags = np.zeros(n, dtype=bool) if emergency is None else np.asarray(emergency, dtype=bool)
    return t, op, out, flags


def test_a_constant_ramp_has_its_acceleration_and_no_jerk_inside_it():
    t, op, out, flags = series([0.0, 0.1, 0.2, 0.3, 0.4])
    figures = safety_summary(t, op, out, flags)
    assert figures["comfort_max_accel_mps2"] == pytest.approx(1.0)
    assert figures["comfort_max_jerk_mps3"] == pytest.approx(0.0, abs=1e-9)
    assert figures["intervention"] == 0.0
    assert figures["emergency_events"] == 0 and figures["emergency_time_s"] == 0.0


def test_peaks_inside_an_emergency_are_not_comfort_peaks_but_count_in_its_time():
    # steady 1 m/s, then a hard stop flagged as an emergency over two periods
    t, op, out, flags = series(
        [1.0, 1.0, 0.6, 0.2, 0.2], command=(1.0, 0.0), emergency=[0, 0, 1, 1, 0]
    )
    figures = safety_summary(t, op, out, flags)
    assert figures["comfort_max_accel_mps2"] == pytest.approx(0.0)
    assert figures["comfort_max_jerk_mps3"] == pytest.approx(0.0)
    assert figures["rms_jerk_mps3"] > 10.0
    assert figures["emergency_events"] == 1
    assert figures["emergency_time_s"] == pytest.approx(2 * DT)


def test_being_pushed_with_no_command_is_unintended_but_stopping_after_release_is_not():
    pushed = series([0.0, -0.2, -0.2, -0.2], command=(0.0, 0.0))
    assert safety_summary(*pushed)["unintended_motion_m"] == pytest.approx(3 * 0.2 * DT)
    released = series([0.6, 0.4, 0.2, 0.0], command=(0.0, 0.0))
    assert safety_summary(*released)["unintended_motion_m"] == 0.0


def test_motion_against_the_command_counts_its_opposite_part():
    t, op, out, flags = series([0.3, -0.1, -0.1], command=(0.3, 0.0))
    assert safety_summary(t, op, out, flags)["unintended_motion_m"] == pytest.approx(0.02)


def test_intervention_is_the_mean_relative_deviation_from_the_command():
    t, op, out, flags = series([0.5, 0.25], command=(0.5, 0.0))
    assert safety_summary(t, op, out, flags)["intervention"] == pytest.approx(0.25)
    # a zero command uses the small-speed floor
    t, op, out, flags = series([0.0, 0.05], command=(0.0, 0.0))
    assert safety_summary(t, op, out, flags)["intervention"] == pytest.approx(0.5)


def test_mismatched_or_unordered_series_are_refused():
    t, op, out, flags = series([0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="same length"):
        safety_summary(t[:2], op, out, flags)
    with pytest.raises(ValueError, match="strictly increasing"):
        safety_summary(t[::-1], op, out, flags)
