"""The paper's two simulation experiments (section 3), their claims, and a B_e sweep."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from avoidance import ImpedanceParams, resolve_params
from datasets.scene import load_scene
from interfaces.scene import Scene
from wallguard.files import write_atomic
from wallguard.sim import REST_SPEED, RobotKind, SimulationResult, simulate

#: The paper's stop time of experiment 2, seconds (section 3.2, "around 9.4 [s]").
PAPER_EXP2_STOP_TIME_S = 9.4

EXPERIMENTS = {"exp1": "paper_exp1", "exp2": "paper_exp2"}
#: The robot profile of the paper's experiments (``avoidance/profiles/paper.toml``).
PAPER_PROFILE = "paper"


@dataclass(frozen=True, slots=True)
class Claim:
    """One statement of the paper and whether the run bears it out."""

    text: str
    holds: bool
    detail: str


def experiment(
    which: str, b_e: float | None = None, robot: RobotKind = "pointmass"
) -> tuple[Scene, ImpedanceParams, SimulationResult]:
    """Run experiment ``"exp1"`` or ``"exp2"`` on its shipped layout and preset."""
    if which not in EXPERIMENTS:
        message = f"no experiment {which!r}; expected one of {sorted(EXPERIMENTS)}"
        raise ValueError(message)
    scene = load_scene(EXPERIMENTS[which])
    params = resolve_params(scene.params)
    if b_e is not None:
        params = params.with_robot_damping(b_e)
    # the paper's point mass: the model alone, no safety layer and no limits
    return scene, params, simulate(scene, params, robot=robot, profile=PAPER_PROFILE)


def claims(which: str, result: SimulationResult) -> list[Claim]:
    """The paper's claims for an experiment, checked against a run."""
    s = result.summary
    contact = Claim(
        "no contact with any obstacle",
        not s["collided"],
        "no obstacles"
        if s["min_clearance_m"] is None
        else f"minimum clearance {s['min_clearance_m']:.3f} m",
    )
    if which == "exp1":
        return [
            Claim(
                "the robot passes its obstacles and reaches the target",
                bool(s["reached_goal"]),
                f"time to goal {s['time_to_goal_s']} s",
            ),
            contact,
        ]
    speed = result.trajectory[:, 6]
    stop = s["stop_time_s"]
    return [
        Claim(
            f"the robot slows and comes to rest (speed < {REST_SPEED} m/s, and staying there)",
            bool(s["stopped"]),
            f"at rest from t = {stop} s; final speed {speed[-1]:.4f} m/s"
            + (f" (paper: ~{PAPER_EXP2_STOP_TIME_S} s)" if stop is not None else ""),
        ),
        contact,
    ]


def sweep_robot_damping(values: list[float], out_csv: Path) -> list[dict[str, object]]:
    """Run both experiments for each B_e; write and return one row per value."""
    rows: list[dict[str, object]] = []
    for b_e in values:
        _, _, r1 = experiment("exp1", b_e)
        _, _, r2 = experiment("exp2", b_e)
        final = r2.trajectory[-1]
        obstacle_x = 2.0  # the on-path obstacle of the exp-2 layout
        rows.append(
            {
                "B_e": b_e,
                "exp1_reached_goal": r1.summary["reached_goal"],
                "exp1_time_to_goal_s": None
                if r1.summary["time_to_goal_s"] is None
                else round(r1.summary["time_to_goal_s"], 2),
                "exp1_min_clearance_m": round(r1.summary["min_clearance_m"], 4),
                "exp1_max_accel_mps2": round(r1.summary["max_accel_mps2"], 2),
                "exp2_stopped": r2.summary["stopped"],
                "exp2_stop_time_s": None
                if r2.summary["stop_time_s"] is None
                else round(r2.summary["stop_time_s"], 2),
                "exp2_rest_distance_m": round(obstacle_x - float(final[1]), 4),
                "exp2_min_clearance_m": round(r2.summary["min_clearance_m"], 4),
            }
        )
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(out_csv, text.getvalue())
    return rows
