"""The operator's nominal velocity: goal, constant, and arrow keys on a terminal (a dead-man
input with a watchdog)."""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from interfaces.errors import ValidationError
from wallguard.runtime.operators import (
    ConstantOperator,
    GoalOperator,
    InputWatchdog,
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


def test_a_held_arrow_drives_at_the_speed_setting_and_plus_minus_change_it():
    intent = Intent(KeyboardSettings(speed=0.2, speed_step=0.1, max_speed=0.25))
    intent.apply(["up"], now=0.0)
    assert intent.velocity((0.0, 0.0, 0.0), now=0.1) == pytest.approx([0.2, 0.0])
    intent.apply(["faster"] * 5, now=0.2)  # the setting is clamped to max_speed
    assert intent.velocity((0.0, 0.0, 0.0), now=0.3) == pytest.approx([0.25, 0.0])
    intent.apply(["down"], now=0.4)
    assert intent.velocity((0.0, 0.0, 0.0), now=0.5) == pytest.approx([-0.25, 0.0])
    intent.apply(["stop"], now=0.6)
    assert intent.velocity((0.0, 0.0, 0.0), now=0.7) == pytest.approx([0.0, 0.0])


def test_turn_keys_rotate_the_intended_heading():
    intent = Intent(KeyboardSettings(speed=0.2, turn_step=math.pi / 2))
    intent.apply(["up", "left"], now=0.0)
    assert intent.velocity((0.0, 0.0, 0.0), now=0.1) == pytest.approx([0.0, 0.2], abs=1e-12)


def test_keys_are_a_dead_man_input_no_key_within_the_timeout_means_no_intent():
    intent = Intent(KeyboardSettings(speed=0.3, hold_timeout=0.5))
    intent.apply(["up"], now=10.0)
    assert intent.velocity((0.0, 0.0, 0.0), now=10.4) == pytest.approx([0.3, 0.0])
    # key repeat keeps it alive ...
    for k in range(1, 20):
        intent.apply(["up"], now=10.0 + 0.04 * k)
    assert intent.velocity((0.0, 0.0, 0.0), now=11.2) == pytest.approx([0.3, 0.0])
    # ... releasing the key ends it, and it stays ended until a key asks again
    assert intent.velocity((0.0, 0.0, 0.0), now=11.3) == pytest.approx([0.0, 0.0])
    intent.apply(["left"], now=11.4)
    assert intent.velocity((0.0, 0.0, 0.0), now=11.5) == pytest.approx([0.0, 0.0])


def test_the_watchdog_names_a_timeout_a_fault_and_a_dead_reader_thread():
    watchdog = InputWatchdog(timeout=0.3, clock=lambda: 5.0)
    watchdog.fresh(now=5.0)
    assert watchdog.problem(now=5.2) is None
    assert "no fresh input" in watchdog.problem(now=5.5)
    thread = threading.Thread(target=lambda: None)
    thread.start()
    thread.join()
    watchdog.thread = thread
    assert watchdog.problem(now=5.1) == "the input reader thread died"
    watchdog.fail("the terminal closed")
    watchdog.fail("a later reason")
    assert watchdog.problem(now=5.1) == "the terminal closed"


def _wait_for(predicate, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_keyboard_operator_reads_arrow_keys_from_a_terminal():
    master, slave = os.openpty()
    op = KeyboardOperator(fd=slave, settings=KeyboardSettings(speed=0.2, hold_timeout=0.3))
    try:
        assert op.nominal(0.0, (0.0, 0.0, 0.0)) == pytest.approx([0.0, 0.0])
        os.write(master, b"\x1b[A")
        assert _wait_for(lambda: op.intent.speed > 0.1)
        assert op.nominal(0.0, (0.0, 0.0, 0.0)) == pytest.approx([0.2, 0.0])
        # no key repeat: the intent ends by itself
        assert _wait_for(lambda: not op.nominal(0.0, (0.0, 0.0, 0.0)).any())
        os.write(master, b"q")
        assert _wait_for(lambda: op.finished)
        assert np.allclose(op.nominal(0.0, (0.0, 0.0, 0.0)), 0.0)
        assert op.fault is None
    finally:
        op.close()
        os.close(master)
        os.close(slave)


def test_a_lost_terminal_stops_the_intent_ends_the_run_and_closing_does_not_crash():
    master, slave = os.openpty()
    op = KeyboardOperator(fd=slave, settings=KeyboardSettings(speed=0.2, hold_timeout=5.0))
    try:
        os.write(master, b"\x1b[A")
        assert _wait_for(lambda: op.intent.speed > 0.1)
        os.close(master)  # the terminal window closes, the SSH link drops
        assert _wait_for(lambda: op.fault is not None)
        assert "terminal" in op.fault
        assert op.finished
        assert np.allclose(op.nominal(0.0, (0.0, 0.0, 0.0)), 0.0)
    finally:
        op.close()  # restoring a terminal that is gone must not raise termios.error
        os.close(slave)


def test_keys_from_something_that_is_not_a_terminal_are_refused():
    read_end, write_end = os.pipe()
    try:
        with pytest.raises(OperatorError, match="not one"):
            KeyboardOperator(fd=read_end)
    finally:
        os.close(read_end)
        os.close(write_end)


def test_the_hold_timeout_of_keys_is_checked():
    with pytest.raises(OperatorError, match="hold timeout"):
        operator_from_spec("keys:1e9")
