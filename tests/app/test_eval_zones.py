"""The Nav2 Collision Monitor baseline: stop, slowdown and approach zones, smoother."""

from __future__ import annotations

import numpy as np

from wallguard.evaluation.zones import CollisionMonitor, ZonesParams


def _points_at(x, y, n=4):
    return np.tile([x, y], (n, 1)).astype(np.float64)


def _settled(monitor, command, points, heading=0.0):
    out = None
    for _ in range(40):  # let the smoother reach the command
        out, stopped = monitor.step((0.0, 0.0), heading, command, points, 0.05)
    return out, stopped


def test_the_stop_zone_stops_only_with_min_points_inside():
    params = ZonesParams()
    inside = params.stop_ahead - 0.05
    out, stopped = _settled(CollisionMonitor(params), (0.5, 0.0), _points_at(inside, 0.0, 4))
    assert stopped and np.allclose(out, 0.0)
    out, stopped = _settled(CollisionMonitor(params), (0.5, 0.0), _points_at(inside, 0.0, 3))
    assert not stopped and out[0] > 0.0


def test_the_slowdown_zone_scales_the_command_by_its_ratio():
    params = ZonesParams(time_before_collision=0.1, simulation_time_step=0.1)
    x = (params.stop_ahead + params.slow_ahead) / 2
    out, _ = _settled(
        CollisionMonitor(params), (0.5, 0.0), _points_at(x, params.slow_half_width - 0.01)
    )
    assert np.allclose(out, [0.5 * params.slowdown_ratio, 0.0])


def test_the_approach_model_keeps_contact_beyond_its_horizon():
    params = ZonesParams()
    ahead = 1.2  # beyond both zones; at 0.5 m/s the footprint touches in (1.2 - r) / 0.5 s
    out, stopped = _settled(CollisionMonitor(params), (0.5, 0.0), _points_at(ahead, 0.0))
    assert not stopped
    time_to_contact = (ahead - params.radius) / out[0]
    assert time_to_contact >= params.time_before_collision - params.simulation_time_step


def test_the_smoother_limits_the_acceleration():
    params = ZonesParams()
    monitor = CollisionMonitor(params)
    out, _ = monitor.step((0.0, 0.0), 0.0, (1.0, 0.0), np.zeros((0, 2)), 0.05)
    assert np.isclose(out[0], params.max_accel * 0.05)


def test_the_zones_keep_their_margins_beyond_a_larger_footprint():
    small, large = ZonesParams.for_footprint(0.2), ZonesParams.for_footprint(0.33)
    assert np.isclose(large.stop_ahead - large.radius, small.stop_ahead - small.radius)
    assert np.isclose(large.slow_half_width - 0.33, small.slow_half_width - 0.2)
