"""The Create 2 driver against the emulator, through the real serial stack (no mocks)."""

from __future__ import annotations

import math
import os
import time

import pytest

from robot.create2 import (
    Create2Driver,
    DriverConfig,
    EmulatorConfig,
    ManeuverParams,
    OIMode,
    drive_square,
)
from robot.create2.odometry import METRES_PER_COUNT, unwrap_counts
from robot.errors import (
    DriverError,
    ModeChangeError,
    NotConnectedError,
    ParameterError,
    SafetyStopError,
)

FAST = DriverConfig(
    watchdog_timeout=0.25, stale_timeout=0.1, restart_after=0.3, reconnect_interval=0.1
)


@pytest.fixture
def connect():
    """Factory: ``connect(emulator, config)`` -> an open driver (closed at teardown)."""
    opened: list[Create2Driver] = []

    def make(emulator, config: DriverConfig = FAST) -> Create2Driver:
        driver = Create2Driver(emulator.port, config).open()
        opened.append(driver)
        return driver

    yield make
    for driver in opened:
        driver.close()


def test_open_starts_passive_streams_and_decodes_the_battery(emulator, connect):
    robot = connect(emulator)
    state = robot.wait_for_frame()
    assert state.oi_mode == OIMode.PASSIVE
    assert state.capacity == pytest.approx(emulator.config.battery_capacity)
    assert 13.0 < state.voltage < 17.0
    assert state.current < 0  # discharging
    assert not state.hazards()


def test_mode_changes_are_read_back(emulator, connect):
    robot = connect(emulator)
    assert robot.set_mode(OIMode.SAFE) == OIMode.SAFE
    assert emulator.mode == OIMode.SAFE
    assert robot.set_mode(OIMode.FULL) == OIMode.FULL
    assert robot.set_mode(OIMode.PASSIVE) == OIMode.PASSIVE


def test_safe_mode_refused_with_a_wheel_dropped_raises_mode_change_error(emulator, connect):
    emulator.set_wheel_drop(left=True)
    robot = connect(emulator)
    with pytest.raises(ModeChangeError, match="did not enter SAFE"):
        robot.set_mode(OIMode.SAFE)


def test_drive_direct_scales_both_wheels_to_keep_the_curvature(emulator, connect, wait_until):
    robot = connect(emulator)
    robot.set_mode(OIMode.SAFE)
    sent = robot.drive_direct(0.8, 0.4)
    assert sent == (0.5, 0.25)
    assert wait_until(lambda: emulator.commanded == (0.5, 0.25))
    state = robot.wait_for_frame()
    assert (state.requested_left, state.requested_right) == (0.5, 0.25)


def test_drive_with_a_radius_and_turning_in_place(emulator, connect, wait_until):
    robot = connect(emulator)
    robot.set_mode(OIMode.FULL)
    robot.drive(0.2, 0.5)
    half = 0.235 / 2
    expected = (0.2 * (0.5 - half) / 0.5, 0.2 * (0.5 + half) / 0.5)
    assert wait_until(lambda: emulator.commanded == pytest.approx(expected))
    robot.turn_in_place(-0.1)
    assert wait_until(lambda: emulator.commanded == (0.1, -0.1))
    with pytest.raises(ParameterError, match="radius 0"):
        robot.drive(0.1, 0.0)


def test_driving_in_passive_mode_is_refused_with_a_reason(emulator, connect):
    robot = connect(emulator)
    with pytest.raises(DriverError, match="PASSIVE mode"):
        robot.drive_direct(0.1, 0.1)


def test_watchdog_stops_the_robot_within_its_time(emulator, connect, wait_until):
    robot = connect(emulator)
    robot.set_mode(OIMode.SAFE)
    # while commands keep coming, the robot keeps driving
    for _ in range(12):
        robot.drive_direct(0.2, 0.2)
        time.sleep(0.05)
    assert emulator.commanded == (0.2, 0.2)
    last = time.monotonic()
    assert wait_until(lambda: emulator.commanded == (0.0, 0.0), timeout=2.0)
    elapsed = time.monotonic() - last
    # watchdog 0.25 s; the margin covers the reader's poll and a loaded machine
    assert 0.2 <= elapsed <= 0.25 + 0.35
    assert robot.stats.watchdog_stops == 1
    robot.drive_direct(0.1, 0.1)  # a new command drives again
    assert wait_until(lambda: emulator.commanded == (0.1, 0.1))


def test_a_bump_stops_the_robot_and_latches_until_cleared(
    make_emulator, connect, wait_until, wall_world
):
    emulator = make_emulator(world=wall_world(0.5), pose=(0.2, 0.0, 0.0))
    robot = connect(emulator, DriverConfig(watchdog_timeout=math.inf))
    robot.set_mode(OIMode.SAFE)
    robot.drive_direct(0.3, 0.3)
    assert wait_until(lambda: robot.safety_stop is not None, timeout=3.0)
    assert robot.safety_stop.startswith("bump")
    assert wait_until(lambda: emulator.commanded == (0.0, 0.0), timeout=0.5)
    with pytest.raises(SafetyStopError, match="latched"):
        robot.drive_direct(-0.1, -0.1)
    robot.clear_safety_stop()
    with pytest.raises(SafetyStopError, match="only reversing or turning"):
        robot.drive_direct(0.1, 0.1)  # still pressed: no forward motion
    robot.drive_direct(-0.1, -0.1)  # backing off is allowed
    assert wait_until(lambda: not any(emulator.bumps), timeout=2.0)
    assert robot.stats.safety_stops == 1


def test_a_cliff_in_full_mode_is_stopped_by_the_driver(emulator, connect, wait_until):
    robot = connect(emulator)
    robot.set_mode(OIMode.FULL)  # the robot's own cliff safety is off
    robot.drive_direct(0.2, 0.2)
    emulator.set_cliff(front_right=True)
    assert wait_until(lambda: robot.safety_stop == "cliff_front_right", timeout=1.0)
    assert wait_until(lambda: emulator.commanded == (0.0, 0.0), timeout=0.5)
    assert emulator.mode == OIMode.FULL


def test_a_wheel_drop_in_safe_mode_reverts_to_passive_and_refuses_motion(
    emulator, connect, wait_until
):
    robot = connect(emulator)
    robot.set_mode(OIMode.SAFE)
    robot.drive_direct(0.2, 0.2)
    emulator.set_wheel_drop(right=True)
    assert wait_until(lambda: robot.safety_stop == "wheel_drop_right", timeout=1.0)
    assert wait_until(lambda: robot.mode == OIMode.PASSIVE, timeout=1.0)
    robot.clear_safety_stop()
    with pytest.raises(DriverError):
        robot.drive_direct(-0.1, -0.1)


def test_a_stale_stream_stops_the_robot_and_recovers(emulator, connect, wait_until):
    robot = connect(
        emulator, DriverConfig(watchdog_timeout=math.inf, stale_timeout=0.1, restart_after=0.2)
    )
    robot.set_mode(OIMode.SAFE)
    robot.drive_direct(0.2, 0.2)
    assert wait_until(lambda: emulator.wheel_speeds == (0.2, 0.2))
    emulator.stall(0.6)
    assert wait_until(lambda: robot.stale, timeout=1.0)
    assert wait_until(lambda: emulator.commanded == (0.0, 0.0), timeout=0.5)
    with pytest.raises(SafetyStopError, match="stale"):
        robot.drive_direct(0.2, 0.2)
    # the stall ends; frames flow again and the requested mode is back
    assert wait_until(lambda: not robot.stale, timeout=2.0)
    assert wait_until(lambda: robot.mode == OIMode.SAFE, timeout=1.0)
    assert emulator.mode == OIMode.SAFE
    assert robot.stats.stale_events == 1
    robot.drive_direct(0.1, 0.1)
    assert wait_until(lambda: emulator.commanded == (0.1, 0.1))


def test_port_loss_stops_then_reconnects(emulator, connect, wait_until):
    robot = connect(emulator, DriverConfig(watchdog_timeout=math.inf, reconnect_interval=0.1))
    robot.set_mode(OIMode.SAFE)
    robot.drive_direct(0.2, 0.2)
    assert wait_until(lambda: emulator.wheel_speeds == (0.2, 0.2))
    emulator.lose_port(0.4)
    assert wait_until(lambda: not robot.connected, timeout=1.0)
    with pytest.raises(NotConnectedError):
        robot.drive_direct(0.2, 0.2)
    assert robot.command == (0.0, 0.0)
    # the robot kept its last command while the cable was out ...
    assert emulator.commanded == (0.2, 0.2)
    # ... and is stopped first thing on reconnect, then put back in the requested mode
    assert wait_until(lambda: robot.connected, timeout=3.0)
    assert wait_until(lambda: emulator.commanded == (0.0, 0.0), timeout=0.5)
    assert wait_until(lambda: robot.mode == OIMode.SAFE, timeout=1.0)
    assert emulator.mode == OIMode.SAFE
    assert robot.stats.port_losses == 1 and robot.stats.reconnects == 1
    robot.drive_direct(0.1, 0.1)
    assert wait_until(lambda: emulator.commanded == (0.1, 0.1))


def test_a_reconnect_restores_the_mode_when_the_first_frames_predate_start(
    make_emulator, connect, wait_until
):
    # a slow link: the robot acts on each command 0.3 s after it arrives and streams
    # meanwhile, so the first frames after the reconnect still show Safe, then Start
    # takes it to Passive; the driver must put it back in Safe even so
    emulator = make_emulator(EmulatorConfig(command_latency=0.3))
    config = DriverConfig(watchdog_timeout=math.inf, reconnect_interval=0.1, mode_timeout=2.0)
    robot = connect(emulator, config)
    robot.set_mode(OIMode.SAFE)
    emulator.lose_port(0.2)
    assert wait_until(lambda: not robot.connected, timeout=1.0)
    assert wait_until(lambda: robot.connected, timeout=3.0)
    # the first frames still say Safe, but the driver knows its Start is on the way:
    # it reports Passive and refuses motion until the robot is back in Safe
    assert robot.sensors.oi_mode == OIMode.SAFE and robot.mode == OIMode.PASSIVE
    with pytest.raises(DriverError, match="being put back in SAFE"):
        robot.drive_direct(0.1, 0.1)
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE, timeout=1.0)  # Start took
    assert wait_until(lambda: robot.mode == OIMode.SAFE and emulator.mode == OIMode.SAFE, 2.0)
    robot.drive_direct(0.1, 0.1)
    assert wait_until(lambda: emulator.commanded == (0.1, 0.1))


def test_the_driver_does_not_undo_a_mode_change_the_robot_made_itself(
    emulator, connect, wait_until
):
    # a Create 2 in Safe drops to Passive by itself (a cliff, a wheel drop, the charger):
    # only the driver's own Start is followed by a mode restore
    robot = connect(emulator, DriverConfig(watchdog_timeout=math.inf))
    robot.set_mode(OIMode.SAFE)
    count = robot.frame_count
    assert wait_until(lambda: robot.frame_count > count + 10)
    emulator.set_charger(True)
    assert wait_until(lambda: robot.mode == OIMode.PASSIVE)
    emulator.set_charger(False)
    count = robot.frame_count
    assert wait_until(lambda: robot.frame_count > count + 20)
    assert emulator.mode == OIMode.PASSIVE and robot.mode == OIMode.PASSIVE


def test_closing_leaves_the_robot_stopped_in_passive(emulator, wait_until):
    with Create2Driver(emulator.port, FAST) as robot:
        robot.set_mode(OIMode.SAFE)
        robot.drive_direct(0.2, 0.2)
        assert wait_until(lambda: emulator.commanded == (0.2, 0.2))
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE)
    assert emulator.commanded == (0.0, 0.0)
    count = emulator.frames_sent
    time.sleep(0.1)
    assert emulator.frames_sent == count  # the stream is paused


def test_text_and_corrupted_frames_do_not_disturb_the_driver(make_emulator, connect, wait_until):
    emulator = make_emulator(EmulatorConfig(corrupt_rate=0.001, seed=3))
    robot = connect(emulator)
    emulator.send_text("bat:   min 1  sec 23  mV 15654  mA 1262  state 5\r\n")
    emulator.corrupt_next_frames(3)
    assert wait_until(lambda: robot.frame_count > 40, timeout=3.0)
    assert wait_until(lambda: any("mV 15654" in m for m in robot.messages), timeout=1.0)
    assert robot.stats.bad_checksum + robot.stats.bad_layout >= 3
    assert robot.sensors.oi_mode == OIMode.PASSIVE
    assert not robot.stale


def test_mode_offset_workaround_decodes_a_roomba_that_reports_mode_plus_one(make_emulator, connect):
    emulator = make_emulator(EmulatorConfig(mode_report_offset=1))
    robot = connect(emulator, DriverConfig(mode_offset=1))
    assert robot.set_mode(OIMode.FULL) == OIMode.FULL  # reported as 4


def test_odometry_follows_the_encoders_across_the_wrap_backwards(emulator, connect, wait_until):
    emulator.set_encoder_counts(-32700, -32700)
    robot = connect(emulator, DriverConfig(watchdog_timeout=math.inf))
    robot.set_mode(OIMode.FULL)
    robot.reset_odometry()
    robot.wait_for_frame()
    robot.drive_direct(-0.3, -0.3)
    assert wait_until(lambda: emulator.encoder_counts[0] > 0, timeout=2.0)  # wrapped
    time.sleep(0.1)
    # a hard stop: the wheels run down 30 mm backwards while the firmware counts up;
    # the driver knows it stopped from reverse and counts that run-down backwards
    robot.stop()
    assert wait_until(lambda: emulator.wheel_speeds == (0.0, 0.0))
    robot.wait_for_frame()
    robot.wait_for_frame()
    # the emulator's true travel (it started at x = 0 facing +x); the frame in which the
    # stop took effect mixes counts down and up and cannot be decoded exactly: at most
    # one frame of travel at 0.3 m/s either way
    true_x = emulator.pose[0]
    one_frame = 0.3 * 0.015
    assert robot.odometry.x == pytest.approx(true_x, abs=2 * one_frame)
    assert robot.stats.rundown_corrections > 0
    # the raw counts alone put the robot 2 x 30 mm (the run-down at 1.5 m/s^2) short
    raw_x = unwrap_counts(-32700, emulator.encoder_counts[0]) * METRES_PER_COUNT
    assert 0.05 < raw_x - true_x < 0.07


def test_opening_a_missing_port_names_it(tmp_path):
    with pytest.raises(DriverError, match=r"cannot open serial port .*missing"):
        Create2Driver(str(tmp_path / "missing"), FAST).open()


def test_opening_a_silent_port_fails_after_the_connect_timeout(tmp_path):
    master, slave = os.openpty()  # a tty with nothing behind it
    try:
        config = DriverConfig(connect_timeout=0.3)
        start = time.monotonic()
        with pytest.raises(DriverError, match="no valid sensor stream"):
            Create2Driver(os.ttyname(slave), config).open()
        assert time.monotonic() - start < 2.0
    finally:
        os.close(master)
        os.close(slave)


def test_driver_config_is_validated():
    with pytest.raises(ParameterError, match="max_wheel_speed"):
        DriverConfig(max_wheel_speed=0.6)
    with pytest.raises(ParameterError, match="stream_packets must include"):
        DriverConfig(stream_packets=(7, 35))
    with pytest.raises(ParameterError, match="does not fit"):
        DriverConfig(baudrate=19200)  # 47 bytes > 28 bytes per 15 ms at 19200


@pytest.mark.slow
def test_closed_loop_one_metre_square_ends_near_the_start(emulator, connect):
    # a stale stop mid-turn would leave the run-down miscounted (the stop's own test is
    # elsewhere); 0.3 s keeps an in-process emulator on a loaded machine clear of it
    robot = connect(emulator, DriverConfig(stale_timeout=0.3))
    robot.set_mode(OIMode.SAFE)
    robot.reset_odometry()
    robot.wait_for_frame()
    end = drive_square(robot, 1.0, ManeuverParams(speed=0.5, turn_speed=0.4, decel=1.2))
    x, y, theta = emulator.pose
    stats = robot.stats
    assert stats.stale_events == 0, stats  # a stale stop would be a different test
    # the truth agrees with odometry within what the encoder model allows: counts are
    # quantised (0.44 mm) and follow the commanded direction, which the manoeuvres'
    # sign-held run-down keeps right at each of the stops
    assert math.hypot(end.x - x, end.y - y) < 0.003
    assert abs(math.remainder(end.theta - theta, 2 * math.pi)) < math.radians(0.3)
    # and the robot is back at the start: goal tolerances 3 mm and 0.3 deg, plus what a
    # late frame on a loaded machine lets it overshoot before the stop acts
    assert math.hypot(x, y) < 0.015
    assert abs(theta) < math.radians(2.0)
    assert robot.stats.safety_stops == 0 and robot.stats.watchdog_stops == 0


def test_commands_racing_a_port_loss_raise_only_driver_errors(emulator, connect, wait_until):
    # a write from the control thread while the reader closes the lost port used to
    # surface pyserial's TypeError/AttributeError (its descriptor gone)
    import threading

    from robot.errors import RobotError

    robot = connect(emulator, DriverConfig(watchdog_timeout=math.inf, reconnect_interval=0.05))
    robot.set_mode(OIMode.SAFE)
    others: list[BaseException] = []
    done = threading.Event()

    def hammer() -> None:
        while not done.is_set():
            try:
                robot.drive_direct(0.05, 0.05)
            except RobotError:
                pass
            except BaseException as exc:
                others.append(exc)

    thread = threading.Thread(target=hammer)
    thread.start()
    try:
        for _ in range(3):
            emulator.lose_port(0.1)
            assert wait_until(lambda: not robot.connected, timeout=1.0)
            assert wait_until(lambda: robot.connected, timeout=3.0)
    finally:
        done.set()
        thread.join(timeout=2.0)
    assert others == []
    assert robot.stats.port_losses == 3
