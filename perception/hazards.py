"""Immediate hazards: this frame's detections that may brake before they are confirmed.

A new obstacle becomes a track only after ``tracking.confirm_frames`` detections
(:mod:`perception.tracking`), two frame periods after it was first seen at 30 Hz: time
a braking rule should not lose when something appears close in front. The other side
(navigation2 #4364 and its users): a single noisy reading must not brake. So every
frame, the detections that are not confirmed tracks yet pass a noise gate, and those
that pass are *hazards* (:attr:`perception.pipeline.PerceptionResult.hazards`): nearest
points in the base frame that the safety layer may brake on from the first frame, while
confirmation still gates tracks, velocities and the impedance forces.

The gate (:class:`HazardParams`), on a cluster of the obstacle pipeline:

* enough points: ``min_points`` (a speckle is a 3 x 3 patch, 9 pixels);
* enough extent: its largest side (x, y or height) at least ``min_extent`` (a patch of
  a few pixels at one depth spans millimetres);
* consistent depth: at least ``min_cell_density`` points per ground-plane cell on
  average (scattered noise rising out of a far noisy floor fills many cells thinly;
  a surface fills few cells densely);
* near enough to matter: its nearest point within ``max_range`` of the robot centre.

A detection counts as "not confirmed yet" when no confirmed obstacle of the frame
reports its nearest point (a confirmed track reports its detection's measured
geometry). Drop-off detections (:mod:`perception.dropoffs`) pass their own, stricter,
gate and are hazards too until their drop-off track is confirmed.

Trade-off: what the gate misses on the first frame are thin or small obstacles (fewer
than ``min_points`` pixels or smaller than ``min_extent``: a 2 cm pole beyond about 4 m
at 640 x 480, anything under ``min_height + min_extent`` tall); they act after
confirmation, like every obstacle did before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from interfaces.obstacle import Obstacle
from interfaces.validation import check_integer, check_number
from perception.clusters import (
    G_EX,
    G_EY,
    G_EZ,
    G_NX,
    G_NY,
    G_POINTS,
    obstacle_from_geometry,
)
from perception.errors import ParameterError


@dataclass(frozen=True, slots=True)
class HazardParams:
    """The noise gate of immediate hazards (see the module docstring); metres.

    Attributes:
        enabled: report hazards at all.
        min_points: points a detection needs.
        min_extent: its largest side (x, y or height) must be at least this.
        min_cell_density: mean points per ground-plane cell it needs.
        max_range: hazards farther than this from the robot centre are left out.
    """

    enabled: bool = True
    min_points: int = 40
    min_extent: float = 0.05
    min_cell_density: float = 3.0
    max_range: float = 5.0

    def __post_init__(self) -> None:
        w = "PerceptionParams.hazards"
        if not isinstance(self.enabled, bool):
            message = f"{w}.enabled must be true or false, got {self.enabled!r}"
            raise ParameterError(message)
        num: dict[str, Any] = {"error": ParameterError}
        check_integer(f"{w}.min_points", self.min_points, low=1, allow_float=False, **num)
        check_number(f"{w}.min_extent", self.min_extent, low=0.0, high=10.0, **num)
        check_number(f"{w}.min_cell_density", self.min_cell_density, low=0.0, **num)
        check_number(f"{w}.max_range", self.max_range, low=0.0, low_open=True, **num)


def gate(
    geometry: npt.NDArray[np.float64],
    cells: npt.NDArray[Any],
    params: HazardParams,
) -> npt.NDArray[np.bool_]:
    """(k,) bool: which detections pass the noise gate.

    Args:
        geometry: (k, 10) float64 obstacle geometry of the detections (base frame, m).
        cells: (k,) number of ground-plane cells of each detection.
        params: the gate.
    """
    g = np.asarray(geometry, dtype=np.float64)
    n = g[:, G_POINTS]
    largest = np.maximum(np.maximum(g[:, G_EX], g[:, G_EY]), g[:, G_EZ])
    density = n / np.maximum(np.asarray(cells, dtype=np.float64), 1.0)
    near = np.hypot(g[:, G_NX], g[:, G_NY]) <= params.max_range
    return (
        (n >= params.min_points)
        & (largest >= params.min_extent)
        & (density >= params.min_cell_density)
        & near
    )


def unconfirmed(
    geometry: npt.NDArray[np.float64], confirmed: tuple[Obstacle, ...]
) -> npt.NDArray[np.bool_]:
    """(k,) bool: detections whose nearest point no confirmed obstacle reports."""
    k = geometry.shape[0]
    if k == 0 or not confirmed:
        return np.ones(k, dtype=bool)
    reported = {o.nearest for o in confirmed}  # exact floats: the same geometry row
    nearest = geometry[:, [G_NX, G_NY]].tolist()
    return np.array([(x, y) not in reported for x, y in nearest], dtype=bool)


def hazards_of(
    geometry: npt.NDArray[np.float64],
    cells: npt.NDArray[Any],
    confirmed: tuple[Obstacle, ...],
    params: HazardParams,
    dropoff_geometry: npt.NDArray[np.float64] | None = None,
    dropoffs_confirmed: tuple[Obstacle, ...] = (),
) -> tuple[Obstacle, ...]:
    """This frame's hazards, nearest first.

    Args:
        geometry: (k, 10) the obstacle pipeline's detections; ``cells`` (k,) their cells.
        confirmed: the frame's confirmed obstacles (tracks).
        params: the gate.
        dropoff_geometry: (j, 10) this frame's drop-off detections (already gated), and
        dropoffs_confirmed: the confirmed drop-off obstacles.

    Returns:
        obstacles (base frame; ``id`` the detection's index, drop-offs after the
        obstacles), velocity 0.
    """
    if not params.enabled:
        return ()
    out: list[Obstacle] = []
    if geometry.shape[0]:
        fresh = unconfirmed(geometry, confirmed)
        if fresh.any():  # in steady state every detection is a confirmed track
            chosen = fresh & gate(geometry, cells, params)
            out.extend(obstacle_from_geometry(int(i), geometry[i]) for i in np.flatnonzero(chosen))
    if dropoff_geometry is not None and dropoff_geometry.shape[0]:
        near = np.hypot(dropoff_geometry[:, G_NX], dropoff_geometry[:, G_NY]) <= params.max_range
        chosen = near & unconfirmed(dropoff_geometry, dropoffs_confirmed)
        offset = geometry.shape[0]
        out.extend(
            obstacle_from_geometry(offset + int(i), dropoff_geometry[i])
            for i in np.flatnonzero(chosen)
        )
    out.sort(key=lambda o: float(np.hypot(*o.nearest)))
    return tuple(out)


__all__ = ["HazardParams", "gate", "hazards_of", "unconfirmed"]
