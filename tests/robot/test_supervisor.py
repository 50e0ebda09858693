"""The Create 2 driver in a supervisor process: it drives as the driver does, and it stops
the robot and leaves it in Passive when its client dies, freezes or closes."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from robot.create2 import OIMode
from robot.create2.supervisor import SupervisedDriver, SupervisorConfig
from robot.errors import DriverError, ParameterError, SafetyStopError

REPO = Path(__file__).resolve().parents[2]


def test_a_supervised_driver_drives_reads_odometry_and_closes_into_passive(emulator, wait_until):
    with SupervisedDriver(emulator.port) as robot:
        assert robot.pid is not None and robot.pid > 0
        assert robot.mode == OIMode.PASSIVE
        robot.set_mode(OIMode.SAFE)
        assert robot.drive_direct(0.2, 0.2) == (0.2, 0.2)
        assert wait_until(lambda: robot.odometry.x > 0.05)
        state = robot.wait_for_frame()
        assert state.voltage > 10.0
        assert emulator.commanded == (0.2, 0.2)
        pid = robot.pid
        process = robot.process
    assert process is not None and process.poll() is not None  # the supervisor ended
    assert pid is not None
    assert wait_until(lambda: emulator.mode == OIMode.PASSIVE)
    assert emulator.commanded == (0.0, 0.0)


def test_the_drivers_own_errors_come_through_the_supervisor(make_emulator, wall_world, wait_until):
    emulator = make_emulator(world=wall_world(0.2))  # 3 cm ahead of the bumper
    with SupervisedDriver(emulator.port) as robot:
        robot.set_mode(OIMode.SAFE)
        robot.drive_direct(0.2, 0.2)
        assert wait_until(lambda: robot.safety_stop is not None, timeout=5.0)
        with pytest.raises(SafetyStopError, match="safety stop latched"):
            robot.drive_direct(0.2, 0.2)
        with pytest.raises(ParameterError, match="finite"):
            robot.drive_direct(math.nan, 0.0)


def test_a_port_that_cannot_be_opened_is_named(tmp_path):
    with pytest.raises(DriverError, match="ttyNONE"):
        SupervisedDriver(str(tmp_path / "ttyNONE")).open()


def test_supervisor_timing_is_checked():
    with pytest.raises(ParameterError, match="heartbeat_timeout"):
        SupervisorConfig(heartbeat_period=0.1, heartbeat_timeout=0.2)


CLIENT = """
import sys, time
from robot.create2 import OIMode
from robot.create2.supervisor import SupervisedDriver
robot = SupervisedDriver(sys.argv[1]).open()
robot.set_mode(OIMode.SAFE)
print(robot.pid, flush=True)
speed = float(sys.argv[2])
while True:
    if speed:
        robot.drive_direct(speed, speed)
    time.sleep(0.03)
"""


class Client:
    """A loop process that drives through a supervised driver (ended by its handle)."""

    def __init__(self, port: str, speed: float) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", textwrap.dedent(CLIENT), port, str(speed)],
            cwd=REPO,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.process.stdout is not None
        self.supervisor = int(self.process.stdout.readline())

    def end(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)


def _alive(pid: int) -> bool:
    try:
        return " Z " not in Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False


def test_a_frozen_client_gets_its_moving_robot_stopped_and_left_in_passive(emulator, wait_until):
    client = Client(emulator.port, 0.2)
    try:
        assert wait_until(lambda: emulator.commanded == (0.2, 0.2), timeout=10.0)
        client.process.send_signal(signal.SIGSTOP)  # frozen: no handler can run
        assert wait_until(
            lambda: emulator.commanded == (0.0, 0.0) and emulator.mode == OIMode.PASSIVE,
            timeout=5.0,
        )
        assert wait_until(lambda: not _alive(client.supervisor), timeout=5.0)
    finally:
        client.end()


def test_a_frozen_client_whose_robot_stands_still_keeps_its_supervisor(emulator, wait_until):
    client = Client(emulator.port, 0.0)
    try:
        client.process.send_signal(signal.SIGSTOP)
        time.sleep(1.5)  # longer than the heartbeat timeout (1 s)
        assert _alive(client.supervisor)
        assert emulator.mode == OIMode.SAFE
        client.process.send_signal(signal.SIGCONT)
        client.process.kill()  # and when it dies, the robot is left in Passive
        client.process.wait(timeout=10)
        assert wait_until(lambda: emulator.mode == OIMode.PASSIVE, timeout=5.0)
        assert wait_until(lambda: not _alive(client.supervisor), timeout=5.0)
    finally:
        client.end()
