"""The perception pipeline's stage names, in order: a light module (no numpy) that the
pipeline (``perception.pipeline``, its ``timings`` keys) and the loop's latency stamps
(``wallguard.runtime.stamps``, the ``latency.csv`` columns) both read."""

from __future__ import annotations

#: Perception stages in pipeline order: floor fit, depth -> points, voxel grid,
#: clustering, tracking.
STAGES: tuple[str, ...] = ("ground", "deproject", "voxel", "cluster", "track")

__all__ = ["STAGES"]
