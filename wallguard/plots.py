"""Figures like the paper's Fig. 3 (paths with obstacles and virtual walls) and Fig. 4
(speed overall and per axis, and virtual force per axis, against time), as PNG files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from avoidance import ImpedanceParams
from datasets.geometry import placed_mesh
from interfaces.scene import BoxObstacle, CircleObstacle, MeshObstacle, PointObstacle, Scene


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(
    scene: Scene, params: ImpedanceParams, trajectory: np.ndarray, path: Path, title: str = ""
) -> Path:
    """Fig. 3: the robot's path, the obstacles, and each obstacle's virtual-wall circles
    (an obstacle is inside the robot's wall i exactly when the robot centre is inside
    the circle of radius q_i around the obstacle's nearest point)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
    colours = plt.cm.viridis(np.linspace(0.2, 0.8, len(params.layers)))
    for k, obstacle in enumerate(scene.obstacles):
        label = "obstacle" if k == 0 else None
        if isinstance(obstacle, PointObstacle):
            cx, cy = obstacle.position
            ax.plot(cx, cy, "ks", ms=5, label=label)
            for i, layer in enumerate(params.layers):
                ax.add_patch(
                    plt.Circle(
                        (cx, cy),
                        layer.radius,
                        fill=False,
                        ls="--",
                        lw=0.8,
                        color=colours[i],
                        label=f"wall q{i + 1} = {layer.radius} m" if k == 0 else None,
                    )
                )
        elif isinstance(obstacle, CircleObstacle):
            ax.add_patch(
                plt.Circle(obstacle.center, obstacle.radius, color="k", alpha=0.6, label=label)
            )
            for i, layer in enumerate(params.layers):
                ax.add_patch(
                    plt.Circle(
                        obstacle.center,
                        obstacle.radius + layer.radius,
                        fill=False,
                        ls="--",
                        lw=0.8,
                        color=colours[i],
                    )
                )
        elif isinstance(obstacle, BoxObstacle):
            sx, sy = obstacle.size
            c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
            corners = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy], [-sx, -sy]]) / 2
            world = corners @ np.array([[c, s], [-s, c]]) + np.asarray(obstacle.center)
            ax.fill(world[:, 0], world[:, 1], color="k", alpha=0.6, label=label)
        elif isinstance(obstacle, MeshObstacle):
            vertices, _ = placed_mesh(obstacle)
            ax.plot(vertices[:, 0], vertices[:, 1], "k.", ms=1, label=label)
    ax.plot(trajectory[:, 1], trajectory[:, 2], "r-", lw=1.5, label="robot path")
    r = scene.robot
    ax.add_patch(plt.Circle((r.x, r.y), r.radius, fill=False, color="r", lw=0.8))
    ax.add_patch(
        plt.Circle((trajectory[-1, 1], trajectory[-1, 2]), r.radius, fill=False, color="r", lw=0.8)
    )
    ax.plot(r.x, r.y, "go", label="start")
    if r.mode == "goal" and r.goal is not None:
        ax.plot(*r.goal, "b*", ms=10, label="target")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=7, ncols=3)
    ax.set_title(title or f"{scene.name}: path")
    ax.autoscale_view()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_time_series(trajectory: np.ndarray, path: Path, title: str = "") -> Path:
    """Fig. 4: speed (overall, x, y) and virtual force (x, y) against time."""
    plt = _pyplot()
    t = trajectory[:, 0]
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), dpi=120, sharex=True)
    axes[0].plot(t, trajectory[:, 6], "k-")
    axes[0].set_ylabel("speed [m/s]")
    axes[1].plot(t, trajectory[:, 4], "r-")
    axes[1].set_ylabel("v_x [m/s]")
    axes[2].plot(t, trajectory[:, 5], "b-")
    axes[2].set_ylabel("v_y [m/s]")
    axes[3].plot(t, trajectory[:, 7], "r-", label="F_x")
    axes[3].plot(t, trajectory[:, 8], "b-", label="F_y")
    axes[3].set_ylabel("virtual force [N]")
    axes[3].legend(fontsize=7)
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, lw=0.3)
    axes[0].set_title(title or "velocities and virtual forces")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
