"""Recording the loop with rerun (0.41): what the robot saw, what the model did.

Entity tree (the frame tree is in the paths; ``world`` is the odometry frame, z up)::

    world                         ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/scene/obstacles         the scene's exact obstacles (static, synthetic runs)
    world/trajectory              the robot's path so far (LineStrips3D)
    world/force                   F_o at the robot, ``force_scale`` m per N (Arrows3D)
    world/velocity                nominal X'_e and corrected X'_v at the robot (Arrows3D)
    world/robot                   base2world (Transform3D)
    world/robot/body              the footprint (Cylinders3D)
    world/robot/walls             the virtual walls q_i (circles, static)
    world/robot/points            the points perception kept, robot base frame (Points3D)
    world/robot/obstacles         tracked obstacles as boxes with their ids (Boxes3D)
    world/robot/obstacles/nearest each obstacle's X_o (Points3D)
    world/robot/camera            optical2base (static Transform3D) + Pinhole
    world/robot/camera/depth      the depth image (DepthImage)
    plots/velocity/{speed,x,y}    the corrected velocity (the paper's Fig. 4, top)
    plots/force/{x,y}             the virtual force (Fig. 4, bottom)
    plots/latency/perception_to_force_ms

Timelines: ``frame`` (the frame index) and ``time`` (seconds since the first frame, the
recording's own clock). The blueprint (:func:`blueprint`) lays out a 3-D view, the
camera view and the time series.
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from avoidance import ImpedanceParams
from interfaces.frames import DepthFrame
from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, PointObstacle, Scene
from interfaces.sensor import SensorDescription
from wallguard.runtime.loop import Tick

APPLICATION_ID = "wallguard"

#: Colours (RGB) of the logged items.
COLOURS = {
    "force": (230, 60, 50),
    "nominal": (120, 120, 120),
    "velocity": (40, 160, 60),
    "trajectory": (40, 90, 200),
    "walls": (250, 170, 30),
    "body": (80, 80, 80),
    "points": (150, 150, 170),
    "scene": (170, 120, 80),
}


def blueprint() -> Any:
    """The layout: the 3-D world and the camera on the left, Fig. 4's plots on the right."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="world", origin="world"),
                rrb.Spatial2DView(name="depth camera", origin="world/robot/camera"),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="velocity (m/s)", origin="plots/velocity"),
                rrb.TimeSeriesView(name="virtual force (N)", origin="plots/force"),
                rrb.TimeSeriesView(name="latency (ms)", origin="plots/latency"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _circle(radius: float, n: int = 96) -> npt.NDArray[np.float32]:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full_like(a, 0.01)], axis=1).astype(
        np.float32
    )


def _quat_z(theta: float) -> list[float]:
    """(x, y, z, w) quaternion of a rotation by ``theta`` about z."""
    return [0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0)]


@dataclass(frozen=True, slots=True)
class RerunSettings:
    """Options of the rerun recording.

    Attributes:
        force_scale: metres of arrow per newton.
        velocity_scale: metres of arrow per m/s.
        max_points: the logged point cloud is subsampled to at most this many points.
        trajectory_step: metres the robot must move before a new trajectory vertex.
        depth_every: log the depth image and the point cloud every n-th frame (1: all);
            obstacles, walls, forces and time series are logged every frame.
    """

    force_scale: float = 0.1
    velocity_scale: float = 1.0
    max_points: int = 20000
    trajectory_step: float = 0.01
    depth_every: int = 1

    def __post_init__(self) -> None:
        if (
            isinstance(self.depth_every, bool)
            or not isinstance(self.depth_every, int)
            or self.depth_every < 1
        ):
            message = f"RerunSettings.depth_every must be an integer >= 1, got {self.depth_every!r}"
            raise ValueError(message)


class RerunLogger:
    """A loop sink that writes every tick to a rerun recording.

    Args:
        recording: an open ``rr.RecordingStream`` with its sinks set (see :func:`to_file`
            and :func:`serve`).
        params: the model's parameters (the virtual walls).
        robot_radius: metres (the footprint drawn).
        scene: the scene's exact obstacles are drawn when given.
    """

    def __init__(
        self,
        recording: Any,
        params: ImpedanceParams,
        *,
        robot_radius: float = 0.17,
        scene: Scene | None = None,
        settings: RerunSettings | None = None,
    ) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = recording
        self.params = params
        self.settings = settings if settings is not None else RerunSettings()
        self._trajectory: list[list[float]] = []
        self._camera_for: SensorDescription | None = None
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        radii = [layer.radius for layer in params.layers]
        rec.log(
            "world/robot/walls",
            rr.LineStrips3D(
                [_circle(q) for q in radii],
                colors=[COLOURS["walls"]] * len(radii),
                radii=0.004,
                labels=[f"q{i + 1} = {q:g} m" for i, q in enumerate(radii)],
            ),
            static=True,
        )
        rec.log(
            "world/robot/body",
            rr.Cylinders3D(
                lengths=[0.1],
                radii=[robot_radius],
                centers=[[0.0, 0.0, 0.05]],
                colors=[COLOURS["body"]],
            ),
            static=True,
        )
        for name, colour in (("speed", (40, 160, 60)), ("x", (200, 60, 60)), ("y", (60, 60, 200))):
            rec.log(
                f"plots/velocity/{name}",
                rr.SeriesLines(names=[f"v_{name}" if name != "speed" else "|v|"], colors=[colour]),
                static=True,
            )
        for name, colour in (("x", (200, 60, 60)), ("y", (60, 60, 200))):
            rec.log(
                f"plots/force/{name}",
                rr.SeriesLines(names=[f"F_{name}"], colors=[colour]),
                static=True,
            )
        rec.log(
            "plots/latency/perception_to_force_ms",
            rr.SeriesLines(names=["perception to force"], colors=[(120, 60, 160)]),
            static=True,
        )
        if scene is not None:
            self._log_scene(scene)

    # -- static parts -------------------------------------------------------------------

    def _log_scene(self, scene: Scene) -> None:
        rr = self.rr
        boxes_c, boxes_s, boxes_q, labels = [], [], [], []
        cyl_c, cyl_r, cyl_l, cyl_labels = [], [], [], []
        for k, o in enumerate(scene.obstacles):
            name = o.name or f"obstacle {k}"
            if isinstance(o, BoxObstacle):
                boxes_c.append([o.center[0], o.center[1], o.height / 2])
                boxes_s.append([o.size[0], o.size[1], o.height])
                boxes_q.append(rr.Quaternion(xyzw=_quat_z(o.yaw)))
                labels.append(name)
            elif isinstance(o, (CircleObstacle, PointObstacle)):
                centre = o.center if isinstance(o, CircleObstacle) else o.position
                radius = o.radius if isinstance(o, CircleObstacle) else o.render_radius
                cyl_c.append([centre[0], centre[1], o.height / 2])
                cyl_r.append(radius)
                cyl_l.append(o.height)
                cyl_labels.append(name)
            elif isinstance(o, MeshObstacle):
                from datasets.geometry import placed_mesh

                vertices, triangles = placed_mesh(o, 0.0)
                self.rec.log(
                    f"world/scene/meshes/{k}",
                    rr.Mesh3D(
                        vertex_positions=vertices,
                        triangle_indices=triangles,
                        albedo_factor=COLOURS["scene"],
                    ),
                    static=True,
                )
        if boxes_c:
            self.rec.log(
                "world/scene/obstacles/boxes",
                rr.Boxes3D(
                    centers=boxes_c,
                    sizes=boxes_s,
                    quaternions=boxes_q,
                    labels=labels,
                    colors=COLOURS["scene"],
                ),
                static=True,
            )
        if cyl_c:
            self.rec.log(
                "world/scene/obstacles/cylinders",
                rr.Cylinders3D(
                    centers=cyl_c,
                    radii=cyl_r,
                    lengths=cyl_l,
                    labels=cyl_labels,
                    colors=COLOURS["scene"],
                ),
                static=True,
            )

    def _log_camera(self, sensor: SensorDescription) -> None:
        rr = self.rr
        intr = sensor.intrinsics
        if intr is None:
            return
        if sensor.mount is not None:
            optical2base = sensor.mount.optical2base()
            self.rec.log(
                "world/robot/camera",
                rr.Transform3D(translation=optical2base[:3, 3], mat3x3=optical2base[:3, :3]),
                static=True,
            )
        self.rec.log(
            "world/robot/camera",
            rr.Pinhole(
                focal_length=[intr.fx, intr.fy],
                principal_point=[intr.cx, intr.cy],
                width=intr.width,
                height=intr.height,
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            ),
            static=True,
        )
        self._camera_for = sensor

    # -- per tick -----------------------------------------------------------------------

    def write(self, tick: Tick) -> None:
        rr = self.rr
        rec = self.rec
        s = self.settings
        rec.set_time("frame", sequence=int(tick.index))
        rec.set_time("time", duration=float(tick.t))
        x, y, theta = tick.pose
        rec.log(
            "world/robot",
            rr.Transform3D(translation=[x, y, 0.0], quaternion=rr.Quaternion(xyzw=_quat_z(theta))),
        )
        frame = tick.frame
        if isinstance(frame, DepthFrame):
            if self._camera_for is not frame.sensor:
                self._log_camera(frame.sensor)
            if tick.index % s.depth_every == 0:
                depth = frame.depth
                meter = frame.sensor.depth_scale if np.issubdtype(depth.dtype, np.integer) else 1.0
                rec.log("world/robot/camera/depth", rr.DepthImage(depth, meter=meter))
        points = tick.perceived.points_base if tick.index % s.depth_every == 0 else None
        if points is not None:
            pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts) > s.max_points:
                pts = pts[:: math.ceil(len(pts) / s.max_points)]
            rec.log("world/robot/points", rr.Points3D(pts, colors=COLOURS["points"], radii=0.01))
        obstacles = tick.obstacles
        labels = [f"id {o.id}" for o in obstacles]
        rec.log(
            "world/robot/obstacles",
            rr.Boxes3D(
                centers=[list(o.centroid) for o in obstacles],
                sizes=[[max(e, 0.01) for e in o.extent] for o in obstacles],
                labels=labels,
                class_ids=[int(o.id) for o in obstacles],
                show_labels=True,
            ),
        )
        rec.log(
            "world/robot/obstacles/nearest",
            rr.Points3D(
                [[o.nearest[0], o.nearest[1], 0.02] for o in obstacles],
                radii=0.03,
                labels=labels,
                class_ids=[int(o.id) for o in obstacles],
            ),
        )
        here = [x, y, 0.15]
        rec.log(
            "world/force",
            rr.Arrows3D(
                origins=[here],
                vectors=[[tick.force[0] * s.force_scale, tick.force[1] * s.force_scale, 0.0]],
                colors=[COLOURS["force"]],
                labels=[f"F = {math.hypot(*tick.force):.2f} N"],
            ),
        )
        rec.log(
            "world/velocity",
            rr.Arrows3D(
                origins=[here, here],
                vectors=[
                    [tick.nominal[0] * s.velocity_scale, tick.nominal[1] * s.velocity_scale, 0.0],
                    [tick.velocity[0] * s.velocity_scale, tick.velocity[1] * s.velocity_scale, 0.0],
                ],
                colors=[COLOURS["nominal"], COLOURS["velocity"]],
                labels=["nominal", "corrected"],
            ),
        )
        if (
            not self._trajectory
            or math.hypot(x - self._trajectory[-1][0], y - self._trajectory[-1][1])
            >= s.trajectory_step
        ):
            self._trajectory.append([x, y, 0.01])
            if len(self._trajectory) >= 2:
                rec.log(
                    "world/trajectory",
                    rr.LineStrips3D([self._trajectory], colors=[COLOURS["trajectory"]], radii=0.01),
                )
        rec.log("plots/velocity/speed", rr.Scalars(tick.speed))
        rec.log("plots/velocity/x", rr.Scalars(float(tick.velocity[0])))
        rec.log("plots/velocity/y", rr.Scalars(float(tick.velocity[1])))
        rec.log("plots/force/x", rr.Scalars(float(tick.force[0])))
        rec.log("plots/force/y", rr.Scalars(float(tick.force[1])))
        latency = tick.times.durations_ms()["perception_to_force"]
        rec.log("plots/latency/perception_to_force_ms", rr.Scalars(latency))

    def trajectory_state(self) -> list[list[float]]:
        """The trajectory vertices logged so far (for ``--resume``)."""
        return [list(p) for p in self._trajectory]

    def restore_trajectory(self, vertices: list[list[float]]) -> None:
        """Continue the trajectory of an earlier session."""
        self._trajectory = [list(p) for p in vertices]

    def flush(self) -> None:
        """Write what is buffered (the file sink batches for up to 200 ms)."""
        self.rec.flush()

    def close(self) -> None:
        """Flush and close the recording (a file gets its footer)."""
        self.rec.flush()
        self.rec.disconnect()


def recording(recording_id: str | None = None) -> Any:
    """A new ``rr.RecordingStream`` for WallGuard (explicit recording id: a fresh UUID)."""
    import rerun as rr

    return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))


def to_file(path: str | Path, recording_id: str | None = None) -> Any:
    """A recording stream that writes to ``path`` (.rrd) with the blueprint."""
    rec = recording(recording_id)
    rec.save(str(path), default_blueprint=blueprint())
    return rec


def serve(
    recording_id: str | None = None, *, open_browser: bool = False, web_port: int = 9090
) -> tuple[Any, str, str]:
    """A recording stream served over gRPC, with a web viewer on ``web_port``.

    Returns:
        (the stream, its gRPC URL for ``rerun --connect URL``, the web viewer's URL).
    """
    from urllib.parse import quote

    import rerun as rr

    rec = recording(recording_id)
    url = rec.serve_grpc(default_blueprint=blueprint())
    rr.serve_web_viewer(open_browser=open_browser, connect_to=url, web_port=web_port)
    return rec, url, f"http://localhost:{web_port}/?url={quote(url, safe='')}"


def read_back(path: str | Path) -> dict[str, Any]:
    """Read a ``.rrd`` back: ``{entity path: pyarrow.Table}`` of its chunks (tests, checks).

    Uses ``rerun.chunk.RrdReader`` (rerun 0.41); the columns are named like
    ``Arrows3D:vectors`` and the timelines ``frame`` and ``time``.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    tables: dict[str, list[Any]] = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        tables.setdefault(str(chunk.entity_path), []).append(batch)
    out: dict[str, Any] = {}
    for entity, batches in tables.items():
        out[entity] = pa.concat_tables(
            [pa.Table.from_batches([b]) for b in batches], promote_options="permissive"
        )
    return out


__all__ = [
    "APPLICATION_ID",
    "RerunLogger",
    "RerunSettings",
    "blueprint",
    "read_back",
    "recording",
    "serve",
    "to_file",
]
