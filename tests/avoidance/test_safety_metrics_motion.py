"""The run's safety figures from the executed motion (motion_summary), not the decisions."""

from __future__ import annotations

import numpy as np
import pytest

from avoidance.safety.metrics import motion_summary

DT = 0.1


def run(positions_x, command=(0.0, 0.0), output=None, emergency=None):
    x = np.asarray(positions_x, dtype=np.float64)
    n = len(x)
    t = np.arange(n) * DT
    xy = np.stack([x, np.zeros(n)], axis=1)
    op = np.tile(np.asarray(command, dtype=np.float64), (n, 1))
    out = op.copy() if output is None else np.tile(np.asarray(output, dtype=np.float64), (n, 1))
    flags = np.zeros(n, dtype=bool) if emergency is None else np.asarray(emergency, dtype=bool)
    return motion_summary(t, xy, op, out, flags)


def test_a_zero_command_whose_robot_still_moves_counts_its_motion():
    # issue 14 §3: the guard output 0, the point mass moved 12 mm; the decisions said 0
    creep = run([0.0, 0.004, 0.008, 0.012], output=(0.0, 0.0))
    assert creep["unintended_motion_m"] == pytest.approx(0.012)


def test_a_slowing_stop_after_release_is_not_unintended():
    stop = run([0.0, 0.06, 0.10, 0.12, 0.12])  # 0.6, 0.4, 0.2, 0 m/s with no command
    # the first period has no earlier speed to slow from: it counts, the rest do not
    assert stop["unintended_motion_m"] == pytest.approx(0.06)


def test_motion_against_the_command_counts_its_opposite_part():
    back = run([0.0, -0.01, -0.03], command=(0.5, 0.0))
    assert back["unintended_motion_m"] == pytest.approx(0.03)
    ahead = run([0.0, 0.05, 0.10], command=(0.5, 0.0))
    assert ahead["unintended_motion_m"] == 0.0


def test_comfort_peaks_come_from_the_positions_and_skip_emergency_periods():
    # constant acceleration 1 m/s^2 from rest: u = 0.05, 0.15, 0.25, 0.35 m/s
    x = 0.5 * (np.arange(5) * DT) ** 2
    calm = run(x, command=(1.0, 0.0))
    assert calm["comfort_max_accel_mps2"] == pytest.approx(1.0)
    assert calm["comfort_max_jerk_mps3"] == pytest.approx(0.0, abs=1e-9)
    # the same motion with the decisions saying "stand still": the figures are the motion's
    assert run(x, command=(1.0, 0.0), output=(0.0, 0.0))["comfort_max_accel_mps2"] == (
        pytest.approx(1.0)
    )
    # a hard stop in periods flagged as an emergency is no comfort peak, but its time counts
    stop = run([0.0, 0.1, 0.2, 0.22, 0.22], command=(1.0, 0.0), emergency=[0, 0, 1, 1, 0])
    assert stop["comfort_max_accel_mps2"] == pytest.approx(0.0, abs=1e-9)
    assert stop["emergency_events"] == 1
    assert stop["emergency_time_s"] == pytest.approx(2 * DT)


def test_mismatched_unordered_or_non_finite_series_are_refused():
    t = np.arange(3) * DT
    xy = np.zeros((3, 2))
    with pytest.raises(ValueError, match="same length"):
        motion_summary(t[:2], xy, xy, xy, np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="strictly increasing"):
        motion_summary(t[::-1], xy, xy, xy, np.zeros(3, dtype=bool))
    bad = xy.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        motion_summary(t, bad, xy, xy, np.zeros(3, dtype=bool))
