"""Figures of an evaluation: rates with their intervals, distributions, trajectories.

* ``rates-OPERATOR.png``: success and collision rates per family and controller, with
  95 % Wilson intervals, one figure per operator;
* ``distributions.png``: minimum clearance, comfort peaks and RMS jerk per controller
  and operator (box plots over runs);
* ``trajectories.png``: per family, its first scenario with every controller's path
  overlaid (one operator), contacts marked with a cross.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wallguard.evaluation.metrics import aggregate

COLORS = ("#4c4c4c", "#d95f02", "#7570b3", "#1b9e77", "#e7298a", "#66a61e", "#e6ab02", "#a6761d")


def _figure_module() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _order(values: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(values))


def plot_rates(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """One ``rates-OPERATOR.png`` per operator."""
    plt = _figure_module()
    paths = []
    families = _order([r["family"] for r in rows])
    controllers = _order([r["controller"] for r in rows])
    for operator in _order([r["operator"] for r in rows]):
        groups = {
            (e["family"], e["controller"]): e
            for e in aggregate(
                [r for r in rows if r["operator"] == operator], ("family", "controller")
            )
        }
        fig, axes = plt.subplots(
            2, 1, figsize=(max(8, 0.9 * len(families) * len(controllers) / 3), 7), sharex=True
        )
        width = 0.8 / max(1, len(controllers))
        x = np.arange(len(families))
        for ax, name in zip(axes, ("success", "collision"), strict=True):
            for k, c in enumerate(controllers):
                entries = [groups.get((f, c)) for f in families]
                value = np.array([e[name] if e else np.nan for e in entries])
                lo = np.array([e[f"{name}_lo"] if e else np.nan for e in entries])
                hi = np.array([e[f"{name}_hi"] if e else np.nan for e in entries])
                ax.bar(
                    x + (k - (len(controllers) - 1) / 2) * width,
                    value,
                    width,
                    color=COLORS[k % len(COLORS)],
                    label=c,
                )
                ax.errorbar(
                    x + (k - (len(controllers) - 1) / 2) * width,
                    value,
                    yerr=np.vstack([value - lo, hi - value]),
                    fmt="none",
                    ecolor="black",
                    elinewidth=0.8,
                    capsize=2,
                )
            ax.set_ylim(0, 1.05)
            ax.set_ylabel(f"{name} rate")
            ax.grid(axis="y", alpha=0.3)
        axes[0].legend(
            ncol=len(controllers), fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0)
        )
        axes[0].set_title(
            f"operator: {operator} (bars: rate, whiskers: 95 % Wilson interval)", pad=28
        )
        axes[1].set_xticks(x, families, rotation=30, ha="right")
        fig.tight_layout()
        path = out_dir / f"rates-{operator}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_distributions(rows: Sequence[dict[str, Any]], out_dir: Path) -> Path:
    """``distributions.png``: box plots per controller x operator."""
    plt = _figure_module()
    metrics = (
        ("min_clearance_m", "minimum clearance, m"),
        ("peak_accel_mps2", "peak acceleration outside emergencies, m/s²"),
        ("peak_jerk_mps3", "peak jerk outside emergencies, m/s³"),
        ("rms_jerk_mps3", "RMS jerk, m/s³"),
    )
    groups = _order([f"{r['controller']}\n{r['operator']}" for r in rows])
    fig, axes = plt.subplots(len(metrics), 1, figsize=(max(8, 0.6 * len(groups)), 3 * len(metrics)))
    for ax, (name, label) in zip(axes, metrics, strict=True):
        data = []
        for g in groups:
            vals = [
                r[name]
                for r in rows
                if f"{r['controller']}\n{r['operator']}" == g
                and r[name] is not None
                and math.isfinite(r[name])
            ]
            data.append(vals if vals else [np.nan])
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(groups) + 1), groups, fontsize=7)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        if name == "min_clearance_m":
            ax.axhline(0.0, color="red", lw=0.8)
    fig.tight_layout()
    path = out_dir / "distributions.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_scene(ax: Any, scene: Any) -> None:
    from matplotlib.patches import Circle, Polygon

    from interfaces.scene import BoxObstacle, CircleObstacle, PointObstacle

    def box(center: tuple[float, float], size: tuple[float, float], yaw: float) -> np.ndarray:
        hx, hy = size[0] / 2, size[1] / 2
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(yaw), math.sin(yaw)
        return corners @ np.array([[c, s], [-s, c]]) + np.asarray(center)

    for o in scene.obstacles:
        moving = any(o.velocity)
        color = "#e7298a" if moving else "#999999"
        if isinstance(o, CircleObstacle):
            ax.add_patch(Circle(o.center, o.radius, color=color, alpha=0.6))
        elif isinstance(o, PointObstacle):
            ax.plot(*o.position, "o", color=color, ms=3)
        elif isinstance(o, BoxObstacle):
            ax.add_patch(Polygon(box(o.center, o.size, o.yaw), color=color, alpha=0.6))
        if moving:
            start = (
                o.center if isinstance(o, CircleObstacle) else getattr(o, "position", (0.0, 0.0))
            )
            ax.arrow(start[0], start[1], o.velocity[0], o.velocity[1], width=0.02, color=color)
    for d in getattr(scene, "dropoffs", ()):
        ax.add_patch(Polygon(box(d.center, d.size, d.yaw), color="#1f78b4", alpha=0.35, hatch="//"))
    r = scene.robot
    ax.add_patch(Circle((r.x, r.y), r.radius, fill=False, ls="--", color="black"))
    if r.goal is not None:
        ax.plot(*r.goal, "*", color="gold", ms=12, mec="black")


def plot_trajectories(
    rows: Sequence[dict[str, Any]],
    trajectories: dict[tuple[str, str, str], np.ndarray],
    scene_files: dict[str, str],
    out_dir: Path,
    operator: str,
) -> Path:
    """``trajectories.png``: each family's first scenario, every controller overlaid.

    Args:
        trajectories: (scenario, controller, operator) -> (T, 10) trajectory.
        scene_files: scenario -> its scene file.
    """
    from datasets.scene import load_scene

    plt = _figure_module()
    families = _order([r["family"] for r in rows])
    controllers = _order([r["controller"] for r in rows])
    first: dict[str, str] = {}
    for r in rows:
        first.setdefault(r["family"], r["scenario"])
    cols = min(4, len(families))
    nrows = math.ceil(len(families) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.5 * cols, 3.6 * nrows), squeeze=False)
    for ax in axes.ravel()[len(families) :]:
        ax.axis("off")
    for ax, family in zip(axes.ravel(), families, strict=False):
        scenario = first[family]
        _draw_scene(ax, load_scene(scene_files[scenario]))
        for k, c in enumerate(controllers):
            traj = trajectories.get((scenario, c, operator))
            if traj is None or len(traj) == 0:
                continue
            ax.plot(traj[:, 1], traj[:, 2], color=COLORS[k % len(COLORS)], lw=1.2, label=c)
            if traj[-1, 8] < 0:
                ax.plot(traj[-1, 1], traj[-1, 2], "x", color=COLORS[k % len(COLORS)], ms=9, mew=2)
        ax.set_title(f"{family}: {scenario}", fontsize=9)
        ax.set_aspect("equal")
        ax.autoscale_view()
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(labels)), fontsize=8)
    fig.suptitle(f"trajectories, operator {operator} (x: contact)")
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 1.0))
    path = out_dir / "trajectories.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["plot_distributions", "plot_rates", "plot_trajectories"]
