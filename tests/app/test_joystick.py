"""A joystick or gamepad as the operator (evdev): normalisation, deadzone, scaling, and the
watchdog, against recorded event streams and, where the machine allows, evdev's UInput."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from wallguard.runtime.joystick import (
    EV_ABS,
    EV_KEY,
    EV_SYN,
    SYN_DROPPED,
    SYN_REPORT,
    JoystickOperator,
    JoystickSettings,
    StickIntent,
    StickState,
    normalise,
    shape,
)
from wallguard.runtime.operators import OperatorError

ABS_X, ABS_Y, BTN_SOUTH = 0, 1, 304

#: A gamepad's 8-bit sticks (0..255, centre 128) and a joystick's 16-bit ones.
GAMEPAD = {ABS_X: (0.0, 255.0), ABS_Y: (0.0, 255.0)}
JOYSTICK = {ABS_X: (-32768.0, 32767.0), ABS_Y: (-32768.0, 32767.0)}


def _events(samples: list[tuple[int, int]]) -> list[tuple[int, int, int]]:
    """(x, y) samples as the kernel reports them: two axis events and a SYN_REPORT each."""
    out = []
    for x, y in samples:
        out += [(EV_ABS, ABS_X, x), (EV_ABS, ABS_Y, y), (EV_SYN, SYN_REPORT, 0)]
    return out


#: Recorded: a gamepad at rest drifting a few counts around its centre (sensor noise).
RESTING = _events([(128, 128), (130, 126), (126, 131), (129, 124), (131, 129), (127, 127)])
#: Recorded: the stick pushed fully away from the user (Y to 0) and held there.
PUSHED_AWAY = _events([(128, 128), (128, 96), (129, 48), (127, 8), (128, 0), (128, 0)])


def test_axes_are_normalised_to_minus_one_one_about_the_devices_own_centre():
    assert normalise(127.5, 0, 255) == 0.0
    assert normalise(0, 0, 255) == -1.0 and normalise(255, 0, 255) == 1.0
    assert normalise(-32768, -32768, 32767) == -1.0
    assert normalise(1e9, -32768, 32767) == 1.0  # out-of-range readings are clipped
    assert normalise(5, 3, 3) == 0.0  # a degenerate range asks for nothing


def test_the_deadzone_is_radial_and_the_response_rises_from_zero_at_its_edge():
    assert shape(0.1, 0.1, deadzone=0.15) == (0.0, 0.0)  # |(0.1, 0.1)| = 0.141 < 0.15
    just_beyond = shape(0.16, 0.0, deadzone=0.15)
    assert 0.0 < just_beyond[0] < 0.02  # no step at the edge
    assert shape(1.0, 0.0, deadzone=0.15) == pytest.approx((1.0, 0.0))
    f, t = shape(0.6, 0.8, deadzone=0.15, curve=2.0)
    assert math.hypot(f, t) == pytest.approx(1.0)  # full deflection stays full
    assert f / t == pytest.approx(0.6 / 0.8)  # the direction is kept
    f, _ = shape(0.5, 0.0, deadzone=0.0, curve=2.0)
    assert f == pytest.approx(0.25)  # the curve gives finer control at low deflection


def test_a_resting_stick_that_drifts_around_its_centre_asks_for_nothing():
    state = StickState(JoystickSettings(), GAMEPAD)
    for event in RESTING:
        state.feed([event])
        assert state.deflection() == (0.0, 0.0)


def test_a_stick_pushed_away_asks_for_full_speed_ahead():
    settings = JoystickSettings(max_speed=0.6)
    state = StickState(settings, GAMEPAD)
    state.feed(PUSHED_AWAY)
    forward, turn = state.deflection()
    assert forward == pytest.approx(1.0, abs=1e-3)
    assert turn == pytest.approx(0.0, abs=0.01)
    v = StickIntent(settings).velocity((forward, turn), (0.0, 0.0, math.pi / 2), now=0.0)
    assert v == pytest.approx([0.0, 0.6], abs=1e-3)  # along the robot's heading


def test_backwards_is_limited_to_the_reverse_fraction():
    settings = JoystickSettings(max_speed=0.6, reverse_fraction=0.5)
    state = StickState(settings, JOYSTICK)
    state.feed(_events([(0, 32767)]))  # pulled fully toward the user
    v = StickIntent(settings).velocity(state.deflection(), (0.0, 0.0, 0.0), now=0.0)
    assert v == pytest.approx([-0.3, 0.0])


def test_the_turn_axis_turns_the_intended_heading_at_the_turn_rate():
    settings = JoystickSettings(max_speed=0.5, max_turn_rate=1.0, deadzone=0.0, curve=1.0)
    intent = StickIntent(settings)
    pose = (0.0, 0.0, 0.0)
    intent.velocity((0.8, 0.0), pose, now=0.0)
    for k in range(1, 11):  # half-left deflection for 1 s in 0.1 s ticks
        v = intent.velocity((0.6, 0.8), pose, now=0.1 * k)
    assert intent.heading == pytest.approx(0.8, abs=1e-9)
    assert np.hypot(*v) == pytest.approx(0.5 * 0.6)
    # released: no motion, and the heading follows the robot's again
    assert not intent.velocity((0.0, 0.0), (0.0, 0.0, 0.3), now=1.1).any()
    assert intent.heading == pytest.approx(0.3)


def test_a_dropped_event_buffer_asks_for_a_resync_from_the_device():
    state = StickState(JoystickSettings(), GAMEPAD)
    state.feed([*PUSHED_AWAY, (EV_SYN, SYN_DROPPED, 0)])
    assert state.needs_resync
    state.resync({ABS_X: 128.0, ABS_Y: 128.0})  # the device's state: back at the centre
    assert not state.needs_resync
    assert state.deflection() == (0.0, 0.0)


def test_the_stop_button_ends_the_run():
    state = StickState(JoystickSettings(stop_button="BTN_SOUTH"), GAMEPAD)
    state.feed([(EV_KEY, BTN_SOUTH, 1)])
    assert state.stopped


def test_bad_settings_and_missing_axes_are_named():
    with pytest.raises(OperatorError, match="ABS_Q"):
        JoystickSettings(forward_axis="ABS_Q")
    with pytest.raises(ValueError, match="deadzone"):
        JoystickSettings(deadzone=0.95)
    with pytest.raises(OperatorError, match="no ABS_Y axis"):
        StickState(JoystickSettings(), {ABS_X: (0.0, 255.0)})


def _uinput_problem() -> str | None:
    if not os.path.exists("/dev/uinput"):
        return "this machine has no /dev/uinput (no uinput kernel module or not in a container's devices)"
    if not os.access("/dev/uinput", os.W_OK):
        return "/dev/uinput is not writable by this user"
    return None


@pytest.mark.skipif(_uinput_problem() is not None, reason=str(_uinput_problem()))
def test_a_virtual_joystick_drives_the_intent_and_unplugging_it_stops_the_robot():
    import evdev
    from evdev import AbsInfo, UInput, ecodes

    axis = AbsInfo(value=0, min=-32768, max=32767, fuzz=16, flat=128, resolution=0)
    ui = UInput(
        {ecodes.EV_ABS: [(ecodes.ABS_X, axis), (ecodes.ABS_Y, axis)]}, name="wallguard-test-stick"
    )
    op = None
    try:
        deadline = time.monotonic() + 5.0
        path = None
        while path is None and time.monotonic() < deadline:
            path = next(
                (
                    p
                    for p in evdev.list_devices()
                    if evdev.InputDevice(p).name == "wallguard-test-stick"
                ),
                None,
            )
            time.sleep(0.05)
        assert path is not None
        op = JoystickOperator(evdev.InputDevice(path), JoystickSettings(max_speed=0.4))
        ui.write(ecodes.EV_ABS, ecodes.ABS_Y, -32768)
        ui.syn()
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and not op.nominal(0.0, (0.0, 0.0, 0.0)).any():
            time.sleep(0.01)
        assert op.nominal(0.0, (0.0, 0.0, 0.0)) == pytest.approx([0.4, 0.0], abs=1e-3)
        ui.close()  # unplugged
        ui = None
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and op.fault is None:
            time.sleep(0.01)
        assert op.fault is not None
        assert not op.nominal(0.0, (0.0, 0.0, 0.0)).any()
    finally:
        if op is not None:
            op.close()
        if ui is not None:
            ui.close()
