"""The layouts of the paper's two simulation experiments (section 3.1).

Experiment 1: start (0, 0), target (5, 0), initial speed 0.6 m/s, obstacles placed at
random (here with a fixed seed). Experiment 2: a straight line at 0.2 m/s with obstacles
along the path. The shipped scene files ``paper_exp1.toml`` and ``paper_exp2.toml`` are
written by :func:`write_layout` and checked against these functions by the tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datasets.scene import SCENES_DIR, scene_to_dict
from interfaces.scene import PointObstacle, RobotSpec, Scene

#: The seed of experiment 1's random obstacle placement.
EXP1_SEED = 1
#: Create 2 footprint radius, metres.
CREATE2_RADIUS = 0.17


def exp1_scene(seed: int = EXP1_SEED, n_obstacles: int = 5, min_gap: float = 1.2) -> Scene:
    """Experiment 1: point obstacles uniformly at random in x in [0.8, 4.4] m,
    |y| <= 0.9 m, 0.7 m or more from the start and the target, and ``min_gap`` or more
    apart. The default gap is the outer wall's diameter 2 q_1: two obstacles closer than
    that form a gate the model cannot pass (the potential-field trap, tested separately)."""
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0])
    goal = np.array([5.0, 0.0])
    points: list[np.ndarray] = []
    while len(points) < n_obstacles:
        candidate = np.array([rng.uniform(0.8, 4.4), rng.uniform(-0.9, 0.9)])
        if np.hypot(*(candidate - start)) < 0.7 or np.hypot(*(candidate - goal)) < 0.7:
            continue
        if any(np.hypot(*(candidate - p)) < min_gap for p in points):
            continue
        points.append(np.round(candidate, 3))
    obstacles = tuple(
        PointObstacle(position=(float(p[0]), float(p[1])), height=0.5, name=f"o{k + 1}")
        for k, p in enumerate(points)
    )
    robot = RobotSpec(
        x=0.0,
        y=0.0,
        theta=0.0,
        radius=CREATE2_RADIUS,
        speed=0.6,
        mode="goal",
        goal=(5.0, 0.0),
        goal_tolerance=0.05,
        max_speed=1.0,
    )
    return Scene(
        robot=robot,
        obstacles=obstacles,
        duration=30.0,
        dt=0.01,
        params="paper-exp1",
        name="paper_exp1",
    )


def exp2_scene() -> Scene:
    """Experiment 2: a straight line along +x at 0.2 m/s; one obstacle on the path at
    x = 2 m and two beside it that the robot passes (outside the outer wall's reach)."""
    obstacles = (
        PointObstacle(position=(1.0, 0.75), height=0.5, name="beside-left"),
        PointObstacle(position=(1.4, -0.8), height=0.5, name="beside-right"),
        PointObstacle(position=(2.0, 0.0), height=0.5, name="on-path"),
    )
    robot = RobotSpec(
        x=0.0,
        y=0.0,
        theta=0.0,
        radius=CREATE2_RADIUS,
        speed=0.2,
        mode="constant",
        velocity=(0.2, 0.0),
        max_speed=1.0,
    )
    return Scene(
        robot=robot,
        obstacles=obstacles,
        duration=20.0,
        dt=0.01,
        params="paper-exp2",
        name="paper_exp2",
    )


def _toml(data: dict, header: str) -> str:
    def value(v: object) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [header.rstrip(), ""]
    lines += [f"{k} = {value(v)}" for k, v in data.items() if k not in ("robot", "obstacles")]
    lines += ["", "[robot]"] + [f"{k} = {value(v)}" for k, v in data["robot"].items()]
    for obstacle in data["obstacles"]:
        lines += ["", "[[obstacles]]"] + [f"{k} = {value(v)}" for k, v in obstacle.items()]
    return "\n".join(lines) + "\n"


def layout_toml(which: str) -> str:
    """The scene file text of ``"exp1"`` or ``"exp2"``."""
    if which == "exp1":
        scene = exp1_scene()
        header = (
            "# The paper's experiment 1 (section 3.1): start (0, 0), target (5, 0), 0.6 m/s,\n"
            f"# obstacles at random. Written by datasets.paper_layouts.write_layout('exp1'),\n"
            f"# seed {EXP1_SEED}; the tests check it against the generator."
        )
    elif which == "exp2":
        scene = exp2_scene()
        header = (
            "# The paper's experiment 2 (section 3.1): a straight line at 0.2 m/s towards an\n"
            "# obstacle on the path. Written by datasets.paper_layouts.write_layout('exp2')."
        )
    else:
        message = f"no paper layout {which!r}; expected 'exp1' or 'exp2'"
        raise ValueError(message)
    return _toml(scene_to_dict(scene), header)


def write_layout(which: str, directory: Path = SCENES_DIR) -> Path:
    """(Re)write the shipped scene file of a paper layout."""
    path = directory / f"paper_{which}.toml"
    path.write_text(layout_toml(which), encoding="utf-8")
    return path
