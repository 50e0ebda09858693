"""A tiny suite for the evaluation tests: two families, one seed per split, short runs."""

from __future__ import annotations

from pathlib import Path

TINY_SUITE = """
name = "tiny"
profile = "create2"
dt = 0.1
train_seeds = 1
test_seeds = 1

[robot]
radius = 0.17
speed = 0.5
max_speed = 0.5
goal_tolerance = 0.15

[[families]]
name = "door"
kind = "doorway"
door = [0.8, 1.0]
room = 2.0
wall_x = 1.5
duration = 12.0

[[families]]
name = "cup"
kind = "dead_end"
cup_width = 1.2
cup_depth = 0.8
cup_x = 2.0
duration = 15.0
"""


def write_tiny_suite(folder: Path) -> Path:
    path = folder / "tiny.toml"
    path.write_text(TINY_SUITE, encoding="utf-8")
    return path
