"""Suites: seeded families, the train/test split, scene files that rerun alone."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from datasets.scene import load_scene
from wallguard.evaluation.families import KINDS, RobotDefaults, dropoffs_supported, generate
from wallguard.evaluation.planner import plan_path, static_distance
from wallguard.evaluation.suite import (
    DEFAULT_SUITE,
    TEST_SEED_BASE,
    SuiteError,
    load_suite,
)

from .eval_suites import write_tiny_suite

CHAIR = RobotDefaults(radius=0.33, speed=0.8, max_speed=1.5, goal_tolerance=0.2)


def test_train_and_test_seeds_never_overlap():
    # the (family, seed) pairs each split's scenarios are made from (Suite.scenarios draws
    # its scenes from exactly these; materialising all 132 here would take half a minute)
    suite = load_suite(DEFAULT_SUITE)
    train = {(f.name, seed) for f in suite.families for _, seed in f.seeds("train")}
    test = {(f.name, seed) for f in suite.families for _, seed in f.seeds("test")}
    assert train and test
    assert not train & test
    assert all(seed >= TEST_SEED_BASE for _, seed in test)
    assert all(seed < TEST_SEED_BASE for _, seed in train)


def test_a_generated_scene_file_reloads_as_the_same_scene_every_time(tmp_path):
    suite = load_suite(write_tiny_suite(tmp_path))
    first = suite.scenarios("all", tmp_path / "a")
    second = suite.scenarios("all", tmp_path / "b")
    for a, b in zip(first, second, strict=True):
        text_a = open(a.scene_file, encoding="utf-8").read()
        text_b = open(b.scene_file, encoding="utf-8").read()
        assert text_a.replace(str(tmp_path / "a"), "") == text_b.replace(str(tmp_path / "b"), "")
        scene = load_scene(a.scene_file)
        assert scene.name == a.id
        assert "wallguard sim" in text_a  # the file says how to rerun it alone


def test_seeds_draw_different_layouts_within_the_ranges(tmp_path):
    suite = load_suite(DEFAULT_SUITE)
    only_doors = replace(suite, families=tuple(f for f in suite.families if f.kind == "doorway"))
    doors = only_doors.scenarios("train", tmp_path)
    assert doors and all(s.family == "doorway" for s in doors)
    widths = set()
    for scenario in doors:
        scene = load_scene(scenario.scene_file)
        jambs = {o.name: o for o in scene.obstacles if o.name.startswith("jamb")}
        left, right = jambs["jamb_left"], jambs["jamb_right"]
        width = (left.center[1] - left.size[1] / 2) - (right.center[1] + right.size[1] / 2)
        assert 0.8 - 1e-9 <= width <= 1.2 + 1e-9
        widths.add(round(width, 6))
    assert len(widths) == len(doors)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_family_leaves_the_chair_a_free_way_to_its_goal(kind):
    if kind == "dropoff" and not dropoffs_supported():
        pytest.skip("scenes have no drop-offs in this tree")
    scene = generate(kind, np.random.default_rng(3), {}, CHAIR, 0.05)
    r = scene.robot
    assert r.goal is not None
    if (r.x, r.y) == r.goal:  # the parked chair has nowhere to go
        return
    path = plan_path(scene, (r.x, r.y), r.goal, r.radius)
    assert path is not None
    inner = path.waypoints[1:-1]
    if len(inner):
        assert static_distance(scene, inner).min() >= r.radius


def test_the_narrowest_doorway_passes_a_chair_0_66_m_wide():
    scene = generate("doorway", np.random.default_rng(0), {"door": 0.815}, CHAIR, 0.05)
    r = scene.robot
    assert plan_path(scene, (r.x, r.y), r.goal, r.radius) is not None


def test_a_suite_file_error_names_the_family_and_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[[families]]\nname = "x"\nkind = "doorway"\ndoor = [1.2, 0.8]\n', encoding="utf-8"
    )
    with pytest.raises(SuiteError, match=r"families\[0\] door\[1\]"):
        load_suite(bad)
    bad.write_text('[[families]]\nkind = "maze"\n', encoding="utf-8")
    with pytest.raises(SuiteError, match="'kind' must be one of"):
        load_suite(bad)
    with pytest.raises(FileNotFoundError):
        load_suite(tmp_path / "missing.toml")


def test_a_folder_suite_takes_its_split_from_the_train_subfolder(tmp_path):
    scene = "duration = 5.0\n[robot]\ngoal = [2.0, 0.0]\n"
    (tmp_path / "train").mkdir()
    (tmp_path / "test").mkdir()
    (tmp_path / "train" / "a.toml").write_text(scene, encoding="utf-8")
    (tmp_path / "test" / "b.toml").write_text(scene, encoding="utf-8")
    suite = load_suite(tmp_path)
    assert [s.split for s in suite.scenarios("train", tmp_path)] == ["train"]
    assert [s.id for s in suite.scenarios("test", tmp_path)] == ["test-b"]
