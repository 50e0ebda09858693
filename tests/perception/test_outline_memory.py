"""The outline memory in preallocated arrays (perception.outline.OutlineMemory) keeps, moves,
forgets and returns exactly what the straightforward table of rows does: the reference
below is the first implementation (np.isin, concatenation, the view's own ``sees``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from perception_synthetic import camera_sensor

from interfaces.sensor import Intrinsics
from perception.mount import optical2base_from
from perception.outline import OutlineMemory
from perception.visibility import CameraView, RangeView


class ReferenceMemory:
    """Rows (owner, x, y, z low, z high, time seen), as first written."""

    def __init__(self, memory_s: float, capacity: int) -> None:
        self.memory_s, self.capacity = memory_s, capacity
        self.rows = np.zeros((0, 6))

    def move(self, motion):
        dx, dy, dth = motion
        c, s = math.cos(dth), math.sin(dth)
        px = self.rows[:, 1] - dx
        py = self.rows[:, 2] - dy
        self.rows[:, 1] = px * c + py * s
        self.rows[:, 2] = -px * s + py * c

    def forget(self, view, t, alive):
        r = self.rows
        keep = (t - r[:, 5] <= self.memory_s) & np.isin(r[:, 0].astype(np.int64), alive)
        if view is None:
            keep[:] = False
        elif keep.any():
            rows = np.flatnonzero(keep)
            keep[rows] = ~np.asarray(view.sees(r[rows][:, [1, 2, 3]], r[rows][:, [1, 2, 4]]))
        self.rows = r[keep]

    def add(self, owner, points, z_low, z_high, t):
        new = np.empty((len(points), 6))
        new[:, 0], new[:, 1:3], new[:, 3], new[:, 4], new[:, 5] = owner, points, z_low, z_high, t
        self.rows = np.concatenate([self.rows, new])[-self.capacity :]

    def of(self, owners):
        ids = self.rows[:, 0].astype(np.int64)
        mine = np.isin(ids, owners)
        return self.rows[mine, 1:3], ids[mine]


def camera_view() -> CameraView:
    """The D435 at 160x120, 0.3 m up, pitched down 0.3 rad, 0.2-6 m."""
    intrinsics = Intrinsics(width=160, height=120, fx=97.6, fy=97.6, cx=82.7, cy=60.4)
    sensor = camera_sensor(intrinsics, x=0.12, z=0.30, pitch_deg=math.degrees(0.3))
    optical2base = optical2base_from(sensor.mount.body2base())
    return CameraView.of(intrinsics, optical2base, 0.2, 6.0)


@pytest.mark.parametrize("view_kind", ["camera", "range", "none"])
def test_the_compiled_memory_matches_the_reference_row_for_row(view_kind):
    rng = np.random.default_rng(7)
    views = {
        "camera": camera_view(),
        "range": RangeView((0.1, 0.0, 0.3), 0.2, 2.5),
        "none": None,
    }
    view = views[view_kind]
    mine, ref = OutlineMemory(0.5, capacity=900), ReferenceMemory(0.5, 900)
    t = 0.0
    for step in range(40):
        t += 0.1
        motion = (rng.uniform(-0.1, 0.2), rng.uniform(-0.05, 0.05), rng.uniform(-0.2, 0.2))
        mine.move(motion)
        ref.move(motion)
        alive = rng.choice(np.arange(1, 12), size=8, replace=False)
        # the last step forgets with the view; the others keep everything in view or not
        v = view if (view is not None or step == 39) else RangeView((0, 0, 0), 0.0, 1e-3)
        mine.forget(v, t, alive)
        ref.forget(v, t, alive)
        k = int(rng.integers(0, 400))
        owner = rng.integers(1, 12, k)
        points = rng.uniform(-4.0, 4.0, (k, 2))
        # tall segments too: some cross the view with their ends and middle outside it
        z_low, z_high = rng.uniform(-1.5, 0.5, k), rng.uniform(0.5, 4.0, k)
        if step % 2:
            mine.add(owner, points, z_low, z_high, t)
        else:  # add_owned leaves out the hazards' points (owner -1)
            owner[rng.random(k) < 0.2] = -1
            mine.add_owned(owner, points, z_low, z_high, t)
            keep = owner >= 0
            owner, points, z_low, z_high = owner[keep], points[keep], z_low[keep], z_high[keep]
        ref.add(owner, points, z_low, z_high, t)
        assert len(mine) == len(ref.rows)
        assert np.array_equal(mine.points, ref.rows[:, 1:3])
        assert np.array_equal(mine.owners, ref.rows[:, 0].astype(np.int64))
        shown = rng.choice(np.arange(1, 12), size=5, replace=False)
        got_xy, got_owner = mine.of(shown)
        want_xy, want_owner = ref.of(shown)
        assert np.array_equal(got_xy, want_xy) and np.array_equal(got_owner, want_owner)
    assert view_kind == "none" or len(ref.rows) > 0  # something was kept and compared


def test_the_memory_keeps_the_newest_points_past_its_capacity():
    memory = OutlineMemory(10.0, capacity=5)
    memory.add(np.arange(3), np.arange(6.0).reshape(3, 2), 0.0, 1.0, 0.0)
    memory.add(np.arange(3, 10), np.arange(6.0, 20.0).reshape(7, 2), 0.0, 1.0, 0.0)
    assert np.array_equal(memory.owners, np.arange(5, 10))
    assert np.array_equal(memory.points[:, 0], np.arange(10.0, 20.0, 2.0))
    with pytest.raises(ValueError, match="capacity"):
        OutlineMemory(1.0, capacity=0)
