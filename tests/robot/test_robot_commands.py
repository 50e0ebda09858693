"""`wallguard drive` and `wallguard emulate create2`, end to end on a pty; drive fails safe
(signals, an outright kill, a lost port)."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from robot.create2 import Create2Driver, DriverConfig, EmulatorConfig, OIMode
from robot.create2.odometry import METRES_PER_COUNT
from wallguard.cli import main

REPO = Path(__file__).resolve().parents[2]

SCENE = """\
name = "wall-ahead"
duration = 10.0

[robot]
x = 0.1
y = 0.0
theta = 0.0
radius = 0.17
goal = [2.0, 0.0]

[[obstacles]]
kind = "box"
center = [0.6, 0.0]
size = [0.1, 1.0]
"""


def test_drive_command_prints_battery_and_odometry_and_ends_near_the_start(
    emulator, capsys, wait_until
):
    argv = [
        "drive",
        "--port",
        emulator.port,
        "--side",
        "0.2",
        "--speed",
        "0.4",
        "--turn-speed",
        "0.5",
    ]
    # a 0.3 s stale limit: an in-process emulator on a loaded machine can miss 0.1 s
    rc = main([*argv, "--decel", "1.2", "--stale-timeout", "0.3"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "connected, OI mode PASSIVE" in out
    assert "battery" in out and " V " in out and "Ah" in out
    assert "bumps: none" in out and "cliffs: none" in out
    assert "theta=" in out and "end after" in out
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE)
    x, y, theta = emulator.pose
    assert math.hypot(x, y) < 0.01 and abs(theta) < math.radians(1.0)
    # it really drove the square: four 0.2 m sides and four quarter turns to the left
    left, right = (c * METRES_PER_COUNT for c in emulator.encoder_counts)
    assert (left + right) / 2 == pytest.approx(0.8, rel=0.02)
    assert (right - left) / 0.235 == pytest.approx(2 * math.pi, rel=0.01)


@pytest.mark.parametrize("where", [[], ["--no-supervisor"]])
def test_drive_command_without_moving_only_reports(emulator, capsys, where):
    assert main(["drive", "--port", emulator.port, "--no-move", *where]) == 0
    assert "light bumper: none" in capsys.readouterr().out
    assert emulator.encoder_counts == (0, 0)
    assert emulator.mode == OIMode.PASSIVE


def test_drive_command_names_a_missing_port(tmp_path, capsys):
    assert main(["drive", "--port", str(tmp_path / "ttyNONE")]) == 2
    err = capsys.readouterr().err
    assert "wallguard drive: error: cannot open serial port" in err and "ttyNONE" in err


def test_emulate_refuses_a_missing_scene(tmp_path, capsys):
    assert (
        main(["emulate", "create2", "--scene", str(tmp_path / "none.toml"), "--duration", "1"]) == 2
    )
    assert "none.toml" in capsys.readouterr().err


def test_emulate_command_prints_its_port_and_bumps_on_the_scene_obstacle(tmp_path):
    scene = tmp_path / "wall.toml"
    scene.write_text(SCENE, encoding="utf-8")
    link = tmp_path / "create2"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wallguard",
            "emulate",
            "create2",
            "--scene",
            str(scene),
            "--link",
            str(link),
            "--duration",
            "8",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first: list[str] = []
        reader = threading.Thread(target=lambda: first.append(proc.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout=20)
        assert first and first[0].startswith("Create 2 emulator on /dev/pts/"), first
        assert str(link) in first[0]
        with Create2Driver(str(link), DriverConfig(watchdog_timeout=math.inf)) as robot:
            robot.set_mode(OIMode.SAFE)
            robot.drive_direct(0.3, 0.3)
            # the box's near face is at x = 0.55; the robot (radius 0.17) starts at 0.1
            deadline = 5.0
            state = robot.wait_for_frame()
            waited = 0.0
            while robot.safety_stop is None and waited < deadline:
                state = robot.wait_for_frame()
                waited += 0.015
            assert robot.safety_stop is not None and robot.safety_stop.startswith("bump")
            assert state.bump_left and state.bump_right
            assert robot.odometry.x == pytest.approx(0.55 - 0.17 - 0.1, abs=0.01)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_drive_command_stops_on_a_bump_and_names_it(make_emulator, wall_world, capsys, wait_until):
    emulator = make_emulator(world=wall_world(0.45))
    assert main(["drive", "--port", emulator.port, "--side", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "wallguard drive: error: safety stop latched (bump_" in err
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE)
    assert emulator.commanded == (0.0, 0.0)
    assert emulator.pose[0] == pytest.approx(0.45 - 0.17, abs=0.005)


@pytest.mark.parametrize("latency", [0.0, 0.05], ids=["fast-link", "slow-link"])
def test_drive_waits_for_a_port_that_comes_back_and_finishes_the_square(
    make_emulator, capsys, wait_until, latency
):
    # slow link: the robot acts on each byte 50 ms late, so frames from before it acted
    # on the reconnect's Start arrive first (the driver must still restore Safe)
    emulator = make_emulator(EmulatorConfig(command_latency=latency))

    def pull_the_cable() -> None:
        assert wait_until(lambda: emulator.commanded[0] > 0.1, timeout=20.0)
        emulator.lose_port(0.3)  # a USB glitch of 0.3 s in the middle of a side

    thread = threading.Thread(target=pull_the_cable, daemon=True)
    thread.start()
    argv = ["drive", "--port", emulator.port, "--side", "0.3", "--stale-timeout", "0.15"]
    rc = main(argv)
    thread.join(timeout=5.0)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "link to the robot lost" in out and "link back after" in out
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE)
    x, y, _ = emulator.pose
    # the robot drove on for the 0.3 s no host could reach it (as a real one would);
    # odometry counted that, and the square still closes
    assert math.hypot(x, y) < 0.05


def test_drive_gives_up_on_a_port_that_does_not_return_and_warns_the_robot_may_move(
    emulator, capsys, wait_until
):
    def pull_the_cable() -> None:
        assert wait_until(lambda: emulator.commanded[0] > 0.1, timeout=20.0)
        emulator.lose_port(60.0)

    thread = threading.Thread(target=pull_the_cable, daemon=True)
    thread.start()
    rc = main(["drive", "--port", emulator.port, "--side", "1.0", "--link-timeout", "0.5"])
    thread.join(timeout=5.0)
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "did not come back within" in err
    assert "a real robot may still be moving" in err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_a_signal_or_a_kill_to_drive_stops_the_robot_and_leaves_it_in_passive(
    emulator, wait_until, signum
):
    process = subprocess.Popen(
        [sys.executable, "-m", "wallguard", "drive", "--port", emulator.port, "--side", "1.0"],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_until(lambda: emulator.commanded[0] > 0.05, timeout=30.0)
        process.send_signal(signum)
        _, err = process.communicate(timeout=20)
        assert wait_until(
            lambda: emulator.commanded == (0.0, 0.0) and emulator.mode == OIMode.PASSIVE,
            timeout=5.0,
        )
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    if signum == signal.SIGKILL:
        assert process.returncode == -signum
        assert "the client's pipe closed" in err  # the supervisor stopped it
    else:
        assert process.returncode == 128 + signum, err
        assert "robot stopped, left in PASSIVE" in err
