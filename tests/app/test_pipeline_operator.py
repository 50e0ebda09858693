"""The operator's nominal velocity: goal, constant, and arrow keys on a terminal."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from interfaces.errors import ValidationError
from wallguard.runtime.operators import (
    ConstantOperator,
    GoalOperator,
    Intent,
    KeyboardOperator,
    KeyboardSettings,
    KeyParser,
    OperatorError,
    operator_from_spec,
)


def test_goal_operator_heads_for_the_goal_at_its_speed():
    op = GoalOperator((3.0, 4.0), speed=0.5)
    v = op.nominal(0.0, (0.0, 0.0, 1.0))
    assert v == pytest.approx([0.3, 0.4])
    assert not op.finished


def test_goal_operator_stops_and_finishes_within_tolerance():
    op = GoalOperator((1.0, 0.0), speed=0.5, tolerance=0.1)
    assert op.nominal(0.0, (0.95, 0.0, 0.0)) == pytest.approx([0.0, 0.0])
    assert op.finished
    # once reached it stays reached (no creeping back toward the goal)
    assert op.nominal(0.0, (0.5, 0.0, 0.0)) == pytest.approx([0.0, 0.0])


def test_forward_in_the_base_frame_turns_with_the_robot():
    op = ConstantOperator((0.2, 0.0), frame="base")
    assert op.nominal(0.0, (0.0, 0.0, math.pi / 2)) == pytest.approx([0.0, 0.2], abs=1e-12)


def test_constant_world_velocity_ignores_the_heading():
    op = ConstantOperator((0.2, 0.1))
    assert op.nominal(0.0, (5.0, 5.0, 2.0)) == pytest.approx([0.2, 0.1])


def test_bad_operator_values_name_the_field():
    with pytest.raises(ValidationError, match=r"GoalOperator\.speed"):
        GoalOperator((1.0, 0.0), speed=-1.0)
    with pytest.raises(ValidationError, match=r"ConstantOperator\.velocity"):
        ConstantOperator((math.nan, 0.0))


@pytest.mark.parametrize(
    ("spec", "pose", "expected"),
    [
        ("goal:5,0", (0.0, 0.0, 0.0), [0.2, 0.0]),
        ("goal:0,2,0.5", (0.0, 0.0, 0.0), [0.0, 0.5]),
        ("constant:0.1,-0.1", (0.0, 0.0, 1.0), [0.1, -0.1]),
        ("forward:0.3", (0.0, 0.0, math.pi), [-0.3, 0.0]),
        ("forward", (0.0, 0.0, 0.0), [0.2, 0.0]),
    ],
)
def test_specifications(spec, pose, expected):
    assert operator_from_spec(spec).nominal(0.0, pose) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    "spec", ["goal:1", "goal:a,b", "constant:1,2,3", "forward:inf", "wander", "scene"]
)
def test_bad_specifications_say_what_is_expected(spec):
    with pytest.raises(OperatorError, match="nominal"):
        operator_from_spec(spec)


def test_arrow_key_escape_sequences_parse():
    assert KeyParser().feed(b"\x1b[A\x1b[A\x1b[D\x1b[B\x1b[C q") == [
        "up",
        "up",
        "left",
        "down",
        "right",
        "stop",
        "quit",
    ]


def test_an_escape_sequence_split_across_reads_is_kept_until_complete():
    parser = KeyParser()
    assert parser.feed(b"\x1b") == []
    assert parser.feed(b"[") == []
    assert parser.feed(b"A") == ["up"]


@given(st.binary(max_size=64), st.integers(min_value=0, max_value=64))
def test_arbitrary_bytes_never_break_the_parser_and_splitting_does_not_matter(data, cut):
    cut = min(cut, len(data))
    whole = KeyParser().feed(data)
    parser = KeyParser()
    split = parser.feed(data[:cut]) + parser.feed(data[cut:])
    assert split == whole


def test_intent_speed_steps_are_clamped_and_turns_rotate_the_heading():
    intent = Intent(KeyboardSettings(speed_step=0.1, max_speed=0.25, turn_step=math.pi / 2))
    intent.apply(["up"] * 5)
    assert intent.speed == pytest.approx(0.25)
    intent.apply(["left"])
    v = intent.velocity((0.0, 0.0, 0.0))
    assert v == pytest.approx([0.0, 0.25], abs=1e-12)
    intent.apply(["stop"])
    assert intent.velocity((0.0, 0.0, 0.0)) == pytest.approx([0.0, 0.0])


def test_keyboard_operator_reads_arrow_keys_from_a_terminal():
    master, slave = os.openpty()
    op = KeyboardOperator(fd=slave, settings=KeyboardSettings(speed_step=0.1))
    try:
        assert op.nominal(0.0, (0.0, 0.0, 0.0)) == pytest.approx([0.0, 0.0])
        os.write(master, b"\x1b[A\x1b[A")
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and op.intent.speed < 0.2 - 1e-9:
            time.sleep(0.01)
        assert op.nominal(0.0, (0.0, 0.0, 0.0)) == pytest.approx([0.2, 0.0])
        os.write(master, b"q")
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not op.finished:
            time.sleep(0.01)
        assert op.finished
        assert np.allclose(op.nominal(0.0, (0.0, 0.0, 0.0)), 0.0)
    finally:
        op.close()
        os.close(master)
        os.close(slave)
