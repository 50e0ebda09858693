"""``wallguard bench perception``: depth frame -> obstacles, ours against Open3D's standard calls.

A room (a floor and six obstacles from 1.6 to 3.8 m away: boxes and cylinders, 0.12 to
1.2 m tall) is ray-cast (Open3D ``RaycastingScene``) from a camera 0.5 m up and pitched
15 degrees down, at 320x240, 640x480 and 1280x720, with Kinect-like axial noise growing
with z^2 (a few seeded noisy frames, cycled). Two fair pairings, each frame through both:

* known floor: ours ``perception.Pipeline`` with ``ground = "known"`` (the stated mount)
  against the Open3D reference without a plane fit: ``create_from_depth_image`` (into
  the base frame), ``crop`` to the same height band as ours (``min_height`` to
  ``max_height`` above z = 0), ``voxel_down_sample``, ``cluster_dbscan``, the point
  nearest the robot centre per cluster;
* floor found in the data: ours with ``ground = "auto"`` (sampled floor check, RANSAC
  when it drifted, the levelled base frame) against the same reference with
  ``segment_plane`` (RANSAC) removing the floor instead of the crop.

Ours: frame to tracked obstacles, every stage, the tracker's out-of-view memory on. Both
at full resolution and the same voxel size. Per pipeline: median (p50) and p99
milliseconds per frame; ``speedup_p50`` is the ratio of the medians, and
``same_obstacles`` says whether both found the six obstacles in every frame, each
nearest point on its obstacle and at its exact distance, within two voxels plus three
noise sigmas (the nearest of many noisy points lies a little short of the surface).
Timing lives only here, never in the tests; the machine is shared, so expect spread and
compare the ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from wallguard.files import write_json_atomic

#: (width, height, focal length px): one horizontal field of view (62 degrees).
RESOLUTIONS: tuple[tuple[int, int, float], ...] = (
    (320, 240, 262.5),
    (640, 480, 525.0),
    (1280, 720, 1050.0),
)
CAMERA_X, CAMERA_Z, CAMERA_PITCH = 0.1, 0.5, math.radians(15.0)
MAX_RANGE = 5.0
VOXEL = 0.05


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "perception",
        help="depth frame -> obstacles: ours vs. an Open3D reference (medians, speed-up)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "--frames", type=int, default=300, help="timed frames of ours per resolution (default 300)"
    )
    parser.add_argument(
        "--reference-frames",
        type=int,
        default=60,
        help="timed frames of the Open3D reference per resolution (default 60)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads for our compiled passes (default 1: predictable on a shared machine; 0 = all cores)",
    )
    parser.add_argument(
        "--resolutions",
        default="320x240,640x480,1280x720",
        help="comma-separated WxH among 320x240, 640x480, 1280x720 (default: all three)",
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


# -- the room ------------------------------------------------------------------------------


@dataclass(frozen=True)
class RoomObstacle:
    """A box (``size`` = (sx, sy), ``yaw``) or cylinder (``radius``) standing on the floor."""

    kind: str
    center: tuple[float, float]
    height: float
    size: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    radius: float = 0.0

    def mesh(self) -> Any:
        import open3d as o3d

        if self.kind == "box":
            sx, sy = self.size
            m = o3d.geometry.TriangleMesh.create_box(sx, sy, self.height)
            m.translate((-sx / 2, -sy / 2, 0.0))
            m.rotate(
                o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, self.yaw)), center=(0, 0, 0)
            )
            m.translate((self.center[0], self.center[1], 0.0))
            return m
        m = o3d.geometry.TriangleMesh.create_cylinder(self.radius, self.height, resolution=128)
        m.translate((self.center[0], self.center[1], self.height / 2))
        return m

    def nearest(self) -> npt.NDArray[np.float64]:
        """The footprint's exact point nearest the robot centre (the origin)."""
        return self._closest(np.zeros(2))

    def footprint_distance(self, point: npt.ArrayLike) -> float:
        """Ground-plane distance of ``point`` from the footprint (0 inside), metres."""
        p = np.asarray(point, dtype=np.float64)
        return float(np.linalg.norm(p - self._closest(p)))

    def _closest(self, point: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        c = np.asarray(self.center, dtype=np.float64)
        if self.kind == "cylinder":
            d = point - c
            r = float(np.linalg.norm(d))
            return point.copy() if r <= self.radius else c + self.radius * d / r
        cs, sn = math.cos(self.yaw), math.sin(self.yaw)
        rel = point - c
        local = np.array([cs * rel[0] + sn * rel[1], -sn * rel[0] + cs * rel[1]])
        q = np.clip(local, -np.asarray(self.size) / 2, np.asarray(self.size) / 2)
        return c + np.array([cs * q[0] - sn * q[1], sn * q[0] + cs * q[1]])


def _polar(r: float, deg: float) -> tuple[float, float]:
    a = math.radians(deg)
    return (CAMERA_X + r * math.cos(a), r * math.sin(a))


#: Six obstacles, each fully in view and unoccluded at all three resolutions.
ROOM: tuple[RoomObstacle, ...] = (
    RoomObstacle("cylinder", _polar(3.9, -24.0), 0.7, radius=0.2),
    RoomObstacle("cylinder", _polar(1.8, -12.0), 0.9, radius=0.15),
    RoomObstacle("box", _polar(3.0, -1.0), 1.2, size=(0.3, 0.4), yaw=0.2),
    RoomObstacle("box", _polar(2.4, 6.0), 0.12, size=(0.2, 0.2)),
    RoomObstacle("box", _polar(1.7, 16.0), 0.5, size=(0.3, 0.25), yaw=0.4),
    RoomObstacle("box", _polar(3.7, 25.5), 0.3, size=(0.45, 0.3), yaw=-0.3),
)


def room_sensor(width: int, height: int, focal: float) -> Any:
    from interfaces.sensor import Intrinsics, Mount, SensorDescription

    return SensorDescription(
        kind="depth",
        intrinsics=Intrinsics(width, height, focal, focal, (width - 1) / 2, (height - 1) / 2),
        depth_scale=1000.0,
        min_range=0.3,
        max_range=MAX_RANGE,
        mount=Mount.from_rpy(CAMERA_X, 0.0, CAMERA_Z, 0.0, CAMERA_PITCH, 0.0),
        ground="known",
        name=f"bench-{width}x{height}",
    )


def render_room(
    sensor: Any, n_frames: int, seed: int = 0, room: tuple[RoomObstacle, ...] = ROOM
) -> list[npt.NDArray[np.uint16]]:
    """``n_frames`` noisy uint16 (mm) depth frames of ``room`` (default :data:`ROOM`)
    seen by ``sensor``.

    Open3D's rays put pixel centres at u + 0.5, ours at u: its K gets cx + 0.5, cy + 0.5.
    Noise: sigma_z = 1.2 mm + 1.9 mm (z - 0.4 m)^2 (Kinect v1, Nguyen et al. 2012).
    """
    import open3d as o3d

    intr = sensor.intrinsics
    scene = o3d.t.geometry.RaycastingScene()
    floor = o3d.geometry.TriangleMesh.create_box(30.0, 30.0, 0.01)
    floor.translate((-15.0, -15.0, -0.01))
    for mesh in [floor, *(o.mesh() for o in room)]:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    k = np.array([[intr.fx, 0.0, intr.cx + 0.5], [0.0, intr.fy, intr.cy + 0.5], [0.0, 0.0, 1.0]])
    base2optical = np.linalg.inv(sensor.mount.optical2base())
    rays = scene.create_rays_pinhole(
        o3d.core.Tensor.from_numpy(k),
        o3d.core.Tensor.from_numpy(base2optical),
        intr.width,
        intr.height,
    )
    z = scene.cast_rays(rays)["t_hit"].numpy().astype(np.float64)
    valid = np.isfinite(z) & (z <= MAX_RANGE)
    z = np.where(valid, z, 0.0)
    rng = np.random.default_rng(seed)
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
    frames = []
    for _ in range(n_frames):
        noisy = np.where(valid, z + rng.standard_normal(z.shape) * sigma, 0.0)
        frames.append(np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16))
    return frames


# -- the two pipelines ---------------------------------------------------------------------


class Open3DReference:
    """The standard Open3D pipeline: depth -> cloud (base frame) -> floor removed ->
    voxels -> DBSCAN -> nearest point per cluster.

    Args:
        sensor: the camera (intrinsics, mount, depth scale, range).
        voxel: voxel size, metres.
        floor: ``"ransac"``: the floor is found by ``segment_plane`` on the voxels and
            removed; ``"known"``: the floor is z = 0 of the base frame and the cloud is
            cropped to the height band ``band`` first (no plane fit).
        band: (low, high) metres above z = 0 kept with ``floor = "known"``.
    """

    def __init__(
        self,
        sensor: Any,
        voxel: float = VOXEL,
        floor: str = "ransac",
        band: tuple[float, float] = (0.05, 2.0),
    ) -> None:
        import open3d as o3d

        if floor not in ("ransac", "known"):
            message = f"Open3DReference: floor must be 'ransac' or 'known', got {floor!r}"
            raise ValueError(message)
        self.o3d = o3d
        intr = sensor.intrinsics
        self.intrinsic = o3d.camera.PinholeCameraIntrinsic(
            intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy
        )
        self.extrinsic = np.linalg.inv(sensor.mount.optical2base())  # base -> optical
        self.depth_scale = sensor.depth_scale
        self.max_range = sensor.max_range
        self.voxel = voxel
        self.floor = floor
        big = 1e6
        self.band_box = o3d.geometry.AxisAlignedBoundingBox(
            np.array([-big, -big, band[0]]), np.array([big, big, band[1]])
        )
        o3d.utility.random.seed(0)

    def __call__(
        self, depth: npt.NDArray[np.uint16]
    ) -> tuple[list[npt.NDArray[np.float64]], dict[str, float]]:
        o3d = self.o3d
        t0 = time.perf_counter()
        cloud = o3d.geometry.PointCloud.create_from_depth_image(
            o3d.geometry.Image(depth),
            self.intrinsic,
            self.extrinsic,
            depth_scale=self.depth_scale,
            depth_trunc=self.max_range,
        )
        t1 = time.perf_counter()
        if self.floor == "known":
            cloud = cloud.crop(self.band_box)
        t_band = time.perf_counter()
        down = cloud.voxel_down_sample(self.voxel)
        t2 = time.perf_counter()
        if self.floor == "ransac":
            _, floor = down.segment_plane(distance_threshold=0.02, ransac_n=3, num_iterations=100)
            rest = down.select_by_index(floor, invert=True)
        else:
            rest = down
        t3 = time.perf_counter()
        labels = np.asarray(rest.cluster_dbscan(eps=2.0 * self.voxel, min_points=3))
        t4 = time.perf_counter()
        points = np.asarray(rest.points)
        nearest = []
        for k in range(int(labels.max()) + 1 if labels.size else 0):
            member = points[labels == k]
            if member.shape[0] < 5:  # DBSCAN noise survivors, as our support filter
                continue
            nearest.append(member[int(np.argmin(np.hypot(member[:, 0], member[:, 1]))), :2])
        t5 = time.perf_counter()
        stages = {"create_from_depth_image": t1 - t0}
        if self.floor == "known":
            stages["crop"] = t_band - t1
        stages["voxel_down_sample"] = t2 - t_band
        if self.floor == "ransac":
            stages["segment_plane"] = t3 - t2
        stages.update({"cluster_dbscan": t4 - t3, "nearest": t5 - t4, "total": t5 - t0})
        return nearest, stages


def kinect_sigma(z: float) -> float:
    """Axial depth noise of the rendered frames at depth ``z``, metres."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def matches_truth(nearest: list[npt.NDArray[np.float64]], voxel: float = VOXEL) -> bool:
    """Whether the nearest points are exactly the room's obstacles, one each: each point
    lies on its obstacle (within the tolerance of its footprint) and as far from the robot
    centre as the exact nearest point, within two voxels plus three noise sigmas at that
    distance (the nearest of thousands of noisy points lies a few sigma short; along a
    face seen head-on the nearest point itself is ill-defined under noise, its distance
    is not)."""
    if len(nearest) != len(ROOM):
        return False
    found = np.asarray(nearest, dtype=np.float64).reshape(-1, 2)
    from scipy.optimize import linear_sum_assignment

    exact = np.array([float(np.linalg.norm(o.nearest())) for o in ROOM])
    cost = np.array(
        [
            [max(o.footprint_distance(p), abs(float(np.linalg.norm(p)) - e)) for p in found]
            for o, e in zip(ROOM, exact)
        ]
    )
    rows, cols = linear_sum_assignment(cost)
    tolerance = 2 * voxel + 3 * (0.0012 + 0.0019 * (exact - 0.4) ** 2)
    return bool(np.all(cost[rows, cols] <= tolerance[rows]))


def _percentiles(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {"p50_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


def time_ours(
    sensor: Any, params: Any, depth_frames: list[npt.NDArray[np.uint16]], frames: int
) -> dict[str, Any]:
    """Our pipeline on ``frames`` frames cycled from ``depth_frames`` (after one untimed
    pass over them): percentiles, stage medians, and whether every frame matched the room."""
    from interfaces.frames import DepthFrame
    from perception.pipeline import STAGES, Pipeline

    pipeline = Pipeline(sensor, params)
    # Warm-up outside the timed loop: compiled kernels load (or compile) on first use.
    for i, d in enumerate(depth_frames):
        pipeline.process(DepthFrame(timestamp=i / 30.0, depth=d, sensor=sensor, index=i))
    times: list[float] = []
    cpu: list[float] = []
    stages: dict[str, list[float]] = {s: [] for s in STAGES}
    ok = True
    for i in range(frames):
        k = len(depth_frames) + i
        frame = DepthFrame(
            timestamp=k / 30.0, depth=depth_frames[i % len(depth_frames)], sensor=sensor, index=k
        )
        c0 = time.thread_time()
        t0 = time.perf_counter()
        result = pipeline.process(frame)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        for s in STAGES:
            stages[s].append(result.timings[s])
        ok &= matches_truth([np.asarray(o.nearest) for o in result.obstacles])
    return {
        **_percentiles(times),
        # CPU time of the calling thread (the passes run in it with threads = 1): on a
        # loaded machine the wall clock also counts the time the thread waited to run
        "cpu_p50_ms": float(np.median(cpu) * 1e3),
        "cpu_p99_ms": float(np.percentile(cpu, 99) * 1e3),
        "stages_p50_ms": {s: float(np.median(v) * 1e3) for s, v in stages.items()},
        "found_all": bool(ok),
    }


def time_reference(
    reference: Open3DReference, depth_frames: list[npt.NDArray[np.uint16]], frames: int
) -> dict[str, Any]:
    """The Open3D reference on ``frames`` frames cycled from ``depth_frames`` (after one
    untimed call)."""
    reference(depth_frames[0])
    times: list[float] = []
    stages: dict[str, list[float]] = {}
    ok = True
    for i in range(frames):
        nearest, st = reference(depth_frames[i % len(depth_frames)])
        times.append(st["total"])
        for key, value in st.items():
            stages.setdefault(key, []).append(value)
        ok &= matches_truth(nearest)
    return {
        **_percentiles(times),
        "stages_p50_ms": {s: float(np.median(v) * 1e3) for s, v in stages.items() if s != "total"},
        "found_all": bool(ok),
    }


def _pairing(ours: dict[str, Any], reference: dict[str, Any]) -> dict[str, Any]:
    return {
        "ours": {k: v for k, v in ours.items() if k != "found_all"},
        "open3d_reference": {k: v for k, v in reference.items() if k != "found_all"},
        "speedup_p50": reference["p50_ms"] / ours["p50_ms"],
        "same_obstacles": bool(ours["found_all"] and reference["found_all"]),
        "ours_found_all": bool(ours["found_all"]),
        "reference_found_all": bool(reference["found_all"]),
    }


def bench_resolution(
    width: int, height: int, focal: float, frames: int, reference_frames: int, threads: int
) -> dict[str, Any]:
    """The figures of one resolution (see the module docstring): the known-floor pairing
    at the top level, the found-floor pairing under ``auto_floor``."""
    from perception.params import PerceptionParams

    sensor = room_sensor(width, height, focal)
    depth_frames = render_room(sensor, 8)
    params = PerceptionParams(voxel_size=VOXEL, threads=threads)
    band = (params.min_height, params.max_height)
    known = _pairing(
        time_ours(sensor, params, depth_frames, frames),
        time_reference(
            Open3DReference(sensor, floor="known", band=band), depth_frames, reference_frames
        ),
    )
    auto_sensor = dataclasses.replace(sensor, ground="auto")
    auto = _pairing(
        time_ours(auto_sensor, params, depth_frames, frames),
        time_reference(Open3DReference(sensor, floor="ransac"), depth_frames, reference_frames),
    )
    return {**known, "auto_floor": auto, "pixels": width * height}


def run(args: argparse.Namespace) -> int:
    from perception.errors import ParameterError

    wanted = [r.strip() for r in args.resolutions.split(",") if r.strip()]
    known = {f"{w}x{h}": (w, h, f) for w, h, f in RESOLUTIONS}
    unknown = [r for r in wanted if r not in known]
    if unknown or not wanted:
        message = f"--resolutions: unknown {unknown!r}; choose among {', '.join(known)}"
        raise ParameterError(message)
    if args.frames < 1 or args.reference_frames < 1 or args.threads < 0:
        message = (
            "--frames and --reference-frames must be >= 1 and --threads >= 0, got "
            f"{args.frames}, {args.reference_frames}, {args.threads}"
        )
        raise ParameterError(message)
    load_before = os.getloadavg()[0]
    entries = {}
    for name in wanted:
        entries[name] = bench_resolution(
            *known[name], args.frames, args.reference_frames, args.threads
        )
    main = entries.get("640x480", entries[wanted[0]])
    doc: dict[str, Any] = {
        "ours": main["ours"],
        "open3d_reference": main["open3d_reference"],
        "speedup_p50": main["speedup_p50"],
        "same_obstacles": main["same_obstacles"],
        "auto_floor": main["auto_floor"],
        "pairings": {
            "top level": "known floor: ours ground='known' vs Open3D cropped to the height band",
            "auto_floor": "floor from the data: ours ground='auto' vs Open3D segment_plane",
        },
        "resolution": "640x480" if "640x480" in entries else wanted[0],
        "resolutions": entries,
        "threads": args.threads,
        "voxel_size": VOXEL,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "note": "shared machine: figures are noisy; compare medians and the ratio",
        },
    }
    print(
        f"perception benchmark: room with a floor and {len(ROOM)} obstacles, threads={args.threads}"
    )
    print(
        f"{'resolution':>11} {'floor':>6} {'ours p50':>9} {'ours p99':>9} {'o3d p50':>9} "
        f"{'o3d p99':>9} {'speed-up':>9}  same"
    )
    for name, e in entries.items():
        for label, pair in (("known", e), ("auto", e["auto_floor"])):
            print(
                f"{name:>11} {label:>6} {pair['ours']['p50_ms']:>8.3f}m "
                f"{pair['ours']['p99_ms']:>8.3f}m {pair['open3d_reference']['p50_ms']:>8.2f}m "
                f"{pair['open3d_reference']['p99_ms']:>8.2f}m {pair['speedup_p50']:>8.1f}x  "
                f"{'yes' if pair['same_obstacles'] else 'NO'}"
            )
    for name, e in entries.items():
        for label, pair in (("known", e), ("auto", e["auto_floor"])):
            o = pair["ours"]
            print(
                f"{name:>11} {label:>6} ours CPU time p50 {o['cpu_p50_ms']:.3f} ms, "
                f"p99 {o['cpu_p99_ms']:.3f} ms (one thread)"
            )
    print(
        "(m = milliseconds per frame; ours: frame -> tracked obstacles, all stages; "
        "known: both given the floor, Open3D cropped to our height band; "
        "auto: ours ground='auto' vs Open3D segment_plane)"
    )
    for label, pair in (("known", main), ("auto", main["auto_floor"])):
        stages = pair["ours"]["stages_p50_ms"]
        ref = pair["open3d_reference"]["stages_p50_ms"]
        print(
            f"{label}: ours, stage medians (ms): "
            + ", ".join(f"{k} {v:.3f}" for k, v in stages.items())
        )
        print(
            f"{label}: open3d, stage medians (ms): "
            + ", ".join(f"{k} {v:.2f}" for k, v in ref.items())
        )
    load = os.getloadavg()
    doc["machine"]["load_average"] = [load_before, load[0]]
    print(
        f"load average (1 min) {load_before:.2f} before, {load[0]:.2f} after, on {os.cpu_count()} CPUs",
        file=sys.stderr,
    )
    if args.json is not None:
        write_json_atomic(args.json, doc)
        print(f"wrote {args.json}")
    return 0
