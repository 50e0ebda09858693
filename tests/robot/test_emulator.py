"""The emulated Create 2 at byte level, through pyserial on its pty."""

from __future__ import annotations

import math
import os
import stat
import time

import pytest
import serial

from robot.create2 import protocol as oi
from robot.create2.emulator import EmulatorConfig
from robot.errors import ParameterError

START = oi.encode_start()
SAFE = oi.encode_safe()
FULL = oi.encode_full()


def _drive_direct(left: int, right: int) -> bytes:
    return oi.encode_drive_direct(right_mm_s=right, left_mm_s=left)


def test_the_pty_is_a_character_device_behind_a_stable_link(emulator):
    assert os.path.islink(emulator.port)
    assert os.readlink(emulator.port) == emulator.device_path
    assert stat.S_ISCHR(os.stat(emulator.device_path).st_mode)


def test_off_mode_listens_for_start_only(emulator, raw):
    raw.send(oi.encode_stream([35]) + SAFE + _drive_direct(200, 200))
    assert raw.read_for(0.1) == b""
    assert emulator.mode == oi.OIMode.OFF
    raw.send(START + oi.encode_stream([35]))
    frames = raw.frames([35], 0.2)
    assert frames and frames[-1].values[35] == oi.OIMode.PASSIVE
    assert emulator.wheel_speeds == (0.0, 0.0)


def test_stream_frames_come_every_15_ms_with_valid_checksums(emulator, raw):
    raw.send(START + oi.encode_stream([7, 43, 44, 35]))
    raw.read_for(0.05)
    data = raw.read_for(0.6)
    framer = oi.StreamFramer([7, 43, 44, 35])
    frames = framer.feed(data)
    # 0.6 s / 15 ms = 40 frames; a loaded machine may deliver them late, not wrong
    assert 20 <= len(frames) <= 45
    assert framer.stats.bad_checksum == 0 and framer.stats.skipped_bytes == 0


def test_drive_is_ignored_in_passive_but_its_data_bytes_are_consumed(emulator, raw, wait_until):
    raw.send(START + _drive_direct(200, 200) + SAFE)
    assert wait_until(lambda: emulator.mode == oi.OIMode.SAFE)
    assert emulator.commanded == (0.0, 0.0)


def test_a_command_waits_for_all_its_data_bytes(emulator, raw, wait_until):
    raw.send(START + SAFE + _drive_direct(150, 150)[:3])
    time.sleep(0.1)
    assert emulator.commanded == (0.0, 0.0)
    raw.send(_drive_direct(150, 150)[3:])
    assert wait_until(lambda: emulator.commanded == (0.15, 0.15))


def test_drive_with_a_radius_sets_the_wheels_of_that_turn(emulator, raw, wait_until):
    raw.send(START + SAFE + oi.encode_drive(200, 500))
    assert wait_until(lambda: emulator.commanded != (0.0, 0.0))
    left, right = emulator.commanded
    half = 0.235 / 2
    assert left == pytest.approx(0.2 * (0.5 - half) / 0.5)
    assert right == pytest.approx(0.2 * (0.5 + half) / 0.5)
    raw.send(oi.encode_drive(100, oi.RADIUS_TURN_CW))
    assert wait_until(lambda: emulator.commanded == (0.1, -0.1))


def test_wheel_speeds_beyond_500_mm_s_are_limited(emulator, raw, wait_until):
    too_fast = bytes([145]) + (600).to_bytes(2, "big") + (600).to_bytes(2, "big")
    raw.send(START + FULL + too_fast)
    assert wait_until(lambda: emulator.commanded == (0.5, 0.5))
    assert wait_until(lambda: emulator.wheel_speeds == (0.5, 0.5))


def test_safe_mode_reverts_to_passive_and_stops_on_a_wheel_drop(emulator, raw, wait_until):
    raw.send(START + SAFE + _drive_direct(200, 200))
    assert wait_until(lambda: emulator.wheel_speeds == (0.2, 0.2))
    emulator.set_wheel_drop(left=True)
    assert wait_until(lambda: emulator.mode == oi.OIMode.PASSIVE)
    assert emulator.commanded == (0.0, 0.0)
    assert wait_until(lambda: emulator.wheel_speeds == (0.0, 0.0))


def test_full_mode_keeps_driving_on_a_wheel_drop(emulator, raw):
    raw.send(START + FULL + _drive_direct(200, 200))
    emulator.set_wheel_drop(right=True)
    time.sleep(0.1)
    assert emulator.mode == oi.OIMode.FULL
    assert emulator.commanded == (0.2, 0.2)


def test_a_cliff_stops_safe_mode_driving_forward_but_not_backing_straight(
    emulator, raw, wait_until
):
    emulator.set_cliff(front_left=True)
    raw.send(START + SAFE + _drive_direct(-100, -100))
    time.sleep(0.1)
    assert emulator.mode == oi.OIMode.SAFE
    raw.send(_drive_direct(100, 100))
    assert wait_until(lambda: emulator.mode == oi.OIMode.PASSIVE)


def test_the_charger_keeps_the_robot_out_of_safe_mode_and_prints_text(make_emulator, open_raw):
    emu = make_emulator(EmulatorConfig())
    port = open_raw(emu.port)
    emu.set_charger(True)
    port.send(START + SAFE)
    time.sleep(0.1)
    assert emu.mode == oi.OIMode.PASSIVE
    text = port.read_for(0.15)
    assert b"bat:" in text and b"mAH" in text


def test_bumping_into_a_wall_stops_the_robot_and_closes_both_switches(
    make_emulator, open_raw, wait_until, wall_world
):
    emu = make_emulator(EmulatorConfig(), world=wall_world(0.5), pose=(0.2, 0.0, 0.0))
    port = open_raw(emu.port)
    port.send(START + oi.encode_stream([7, 14]) + SAFE + _drive_direct(300, 300))
    assert wait_until(lambda: any(emu.bumps), timeout=3.0)
    assert emu.bumps == (True, True)
    x = emu.pose[0]
    assert x == pytest.approx(0.5 - 0.17, abs=0.003)
    time.sleep(0.1)
    assert emu.pose[0] <= 0.5 - 0.17  # pushing does not move it through
    frames = port.frames([7, 14], 0.1)
    assert frames[-1].values[7] & (oi.BUMP_LEFT | oi.BUMP_RIGHT) == 3
    assert frames[-1].values[14] != 0  # the stalled wheels draw overcurrent


def test_a_post_on_the_left_closes_the_left_switch_only(
    make_emulator, open_raw, wait_until, post_world
):
    world = post_world(0.6, 0.15, 0.05)
    emu = make_emulator(EmulatorConfig(), world=world, pose=(0.3, 0.0, 0.0))
    port = open_raw(emu.port)
    port.send(START + oi.encode_stream([45]) + SAFE + _drive_direct(250, 250))
    assert wait_until(lambda: any(emu.bumps), timeout=3.0)
    assert emu.bumps == (True, False)
    frames = port.frames([45], 0.05)
    assert frames[-1].values[45] != 0  # the light bumper sees it too


def test_light_bumper_sees_an_obstacle_before_contact(make_emulator, open_raw, wall_world):
    emu = make_emulator(EmulatorConfig(), world=wall_world(0.5), pose=(0.25, 0.0, 0.0))
    port = open_raw(emu.port)
    port.send(START + oi.encode_stream([45, 48, 49, 7]))
    frame = port.frames([45, 48, 49, 7], 0.1)[-1]
    # 0.08 m from the wall: centre sensors light up, no bump
    assert frame.values[45] & 0b001100
    assert frame.values[48] > 0 and frame.values[7] == 0


def test_encoders_count_in_the_commanded_direction(make_emulator, open_raw, wait_until):
    # [SPEC] p. 30: square-wave encoders follow the commanded direction, so a wheel
    # still rolling forward after a reverse command counts down
    config = EmulatorConfig(max_wheel_accel=0.5)
    emu = make_emulator(config)
    port = open_raw(emu.port)
    port.send(START + FULL + _drive_direct(300, 300))
    assert wait_until(lambda: emu.wheel_speeds == (0.3, 0.3), timeout=2.0)
    counts_before, x_before = emu.encoder_counts[0], emu.pose[0]
    port.send(_drive_direct(-300, -300))
    time.sleep(0.2)  # still rolling forward: 0.3 m/s minus 0.5 m/s^2 * 0.2 s
    assert emu.wheel_speeds[0] > 0
    assert emu.pose[0] > x_before
    assert emu.encoder_counts[0] < counts_before


def test_encoder_counts_roll_over_at_16_bits(emulator, raw):
    emulator.set_encoder_counts(32760, -32760)
    raw.send(START + FULL + _drive_direct(100, -100))
    time.sleep(0.2)
    left, right = emulator.encoder_counts
    assert left < 0 and right > 0  # both crossed the wrap


def test_sensors_and_query_list_reply_with_raw_data(emulator, raw):
    raw.send(START + oi.encode_sensors(100))
    reply = raw.read_exactly(80)
    assert len(reply) == 80
    values = oi.decode_packets([100], reply)
    assert values[35] == oi.OIMode.PASSIVE
    assert values[26] == round(emulator.config.battery_capacity * 1000)
    raw.send(oi.encode_query_list([35, 22]))
    reply = raw.read_exactly(3)
    assert oi.decode_packets([35, 22], reply)[35] == oi.OIMode.PASSIVE


def test_distance_resets_on_every_report(emulator, raw, wait_until):
    raw.send(START + FULL + _drive_direct(200, 200))
    time.sleep(0.2)
    raw.send(_drive_direct(0, 0))
    assert wait_until(lambda: emulator.wheel_speeds == (0.0, 0.0))
    raw.send(oi.encode_sensors(19))
    first = oi.decode_value(19, raw.read_exactly(2))
    time.sleep(0.1)
    raw.send(oi.encode_sensors(19))
    assert first > 20  # mm since the start
    assert oi.decode_value(19, raw.read_exactly(2)) == 0  # nothing since the last report


def test_reset_prints_the_banner_and_turns_the_oi_off(emulator, raw):
    raw.send(START + oi.encode_stream([35]))
    raw.read_for(0.05)
    raw.send(oi.encode_reset())
    text = raw.read_for(0.1)
    assert b"Roomba by iRobot!" in text and b"release-stm32-3.7.7" in text
    assert emulator.mode == oi.OIMode.OFF
    assert raw.read_for(0.05) == b""  # the stream stopped


def test_pause_keeps_the_list_and_resume_restarts_it(emulator, raw):
    raw.send(START + oi.encode_stream([35]))
    raw.read_for(0.05)
    raw.send(oi.encode_pause_resume_stream(False))
    raw.read_for(0.03)
    assert raw.read_for(0.1) == b""
    raw.send(oi.encode_pause_resume_stream(True))
    assert raw.frames([35], 0.1)


def test_stop_ends_the_stream_and_the_oi(emulator, raw):
    raw.send(START + oi.encode_stream([35]) + oi.encode_stop())
    raw.read_for(0.05)
    assert raw.read_for(0.1) == b""
    assert emulator.mode == oi.OIMode.OFF


def test_passive_robot_sleeps_after_inactivity(make_emulator, open_raw, wait_until):
    emu = make_emulator(EmulatorConfig(sleep_after=0.3))
    port = open_raw(emu.port)
    port.send(START + oi.encode_stream([35]))
    assert port.frames([35], 0.1)
    assert wait_until(lambda: emu.mode == oi.OIMode.OFF, timeout=2.0)
    port.read_for(0.03)
    assert port.read_for(0.1) == b""
    emu.press_button()
    port.send(START + oi.encode_stream([35]))
    assert port.frames([35], 0.1)


def test_injected_faults_reach_the_wire(emulator, raw):
    ids = [7, 43, 44, 35]
    framer = oi.StreamFramer(ids)
    raw.send(START + oi.encode_stream(ids))
    raw.read_for(0.05)
    emulator.corrupt_next_frames(3)
    framer.feed(raw.read_for(0.15))
    # a flipped byte breaks the length, an ID or the checksum: each frame is rejected
    assert framer.stats.bad_checksum + framer.stats.bad_layout >= 3

    def paused_counts() -> tuple[int, int]:
        raw.send(oi.encode_pause_resume_stream(False))
        framer.feed(raw.read_for(0.08))
        return emulator.frames_sent, framer.stats.frames

    sent, got = paused_counts()
    emulator.drop_byte_next_frames(2)
    emulator.send_text("Charging fault\r\n")
    raw.send(oi.encode_pause_resume_stream(True))
    framer.feed(raw.read_for(0.15))
    sent_after, got_after = paused_counts()
    assert got_after - got == (sent_after - sent) - 2  # exactly the two damaged frames lost
    assert b"Charging fault" in framer.take_text()


def test_a_stall_silences_the_robot_for_its_duration(emulator, raw, wait_until):
    raw.send(START + oi.encode_stream([35]))
    raw.read_for(0.05)
    emulator.stall(0.3)
    raw.read_for(0.02)
    assert raw.read_for(0.15) == b""
    assert wait_until(lambda: bool(raw.read_for(0.02)), timeout=1.0)


def test_port_loss_breaks_the_open_port_and_a_new_pty_appears_at_the_link(
    emulator, raw, wait_until, open_raw
):
    first = emulator.device_path
    raw.send(START + oi.encode_stream([35]))
    raw.read_for(0.05)
    emulator.lose_port(0.3)
    with pytest.raises(serial.SerialException):
        for _ in range(200):
            raw.serial.read(100)
            time.sleep(0.005)
    assert wait_until(lambda: emulator.port_up and os.path.exists(emulator.port), timeout=2.0)
    assert emulator.device_path != first or emulator.port_generation == 2
    again = open_raw(emulator.port)
    assert again.frames([35], 0.1)  # the robot kept its stream


def test_emulator_config_is_validated():
    with pytest.raises(ParameterError, match="drop_rate"):
        EmulatorConfig(drop_rate=1.5)
    with pytest.raises(ParameterError, match="battery_charge"):
        EmulatorConfig(battery_charge=10.0)


def test_a_noisy_line_still_carries_most_frames(make_emulator, open_raw):
    config = EmulatorConfig(corrupt_rate=0.002, drop_rate=0.002, seed=7)
    emu = make_emulator(config)
    port = open_raw(emu.port)
    ids = [7, 9, 10, 11, 12, 43, 44, 35]
    port.send(START + oi.encode_stream(ids))
    framer = oi.StreamFramer(ids)
    frames = framer.feed(port.read_for(0.6))
    assert len(frames) >= 15
    assert all(f.values[35] == oi.OIMode.PASSIVE for f in frames)


def test_moving_obstacles_use_the_emulator_clock(make_emulator, wait_until):
    # a wall approaching at 0.5 m/s from x = 0.4 meets a robot standing at the origin
    def world(x, y, t):
        import numpy as np

        wall = 0.4 - 0.5 * t
        return np.array([wall - x - 0.17]), np.array([[wall, y]])

    emu = make_emulator(EmulatorConfig(), world=world)
    assert wait_until(lambda: any(emu.bumps), timeout=3.0)
    assert emu.time == pytest.approx((0.4 - 0.17) / 0.5, abs=0.2)
    assert math.isclose(emu.pose[0], 0.0)
