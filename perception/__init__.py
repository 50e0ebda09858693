"""perception: sensor frames -> obstacle clusters -> tracked obstacles.

A depth image, point cloud or 2-D range scan, with its sensor description, becomes the
obstacles the impedance model needs (:class:`interfaces.Obstacle`, robot base frame):

>>> pipeline = Pipeline(sensor, PerceptionParams())      # doctest: +SKIP
>>> result = pipeline.process(frame)                     # doctest: +SKIP
>>> result.obstacles, result.timings                     # doctest: +SKIP

Modules, in data-flow order: :mod:`~perception.camera` (rays, deprojection),
:mod:`~perception.mount` (transforms, plane geometry), :mod:`~perception.ground` (floor
estimation), :mod:`~perception.grid` (the ground-plane grid and compiled passes),
:mod:`~perception.clusters`, :mod:`~perception.tracking` (with
:mod:`~perception.visibility`, the sensor's field of view for its memory), :mod:`~perception.scan`,
:mod:`~perception.pipeline`; :mod:`~perception.io` reads depth-image and cloud files.
"""

from perception.camera import Rays, deproject, rays_for
from perception.clusters import Clusters
from perception.errors import FrameError, InputFileError, ParameterError, PerceptionError
from perception.grid import GridSpec
from perception.ground import GroundEstimator, GroundStatus, GroundUpdate
from perception.mount import BASE_FLOOR, Plane, level_transform
from perception.params import GroundParams, PerceptionParams, TrackingParams
from perception.pipeline import STAGES, PerceptionResult, Pipeline, detect, warm_up
from perception.tracking import Tracker

__all__ = [
    "BASE_FLOOR",
    "STAGES",
    "Clusters",
    "FrameError",
    "GridSpec",
    "GroundEstimator",
    "GroundParams",
    "GroundStatus",
    "GroundUpdate",
    "InputFileError",
    "ParameterError",
    "PerceptionError",
    "PerceptionParams",
    "PerceptionResult",
    "Pipeline",
    "Plane",
    "Rays",
    "Tracker",
    "TrackingParams",
    "deproject",
    "detect",
    "level_transform",
    "rays_for",
    "warm_up",
]
