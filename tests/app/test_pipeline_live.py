"""The live loop against the emulated Create 2 (a pty, the real serial stack): safety stops."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from avoidance import resolve_params
from interfaces.scene import CircleObstacle, RobotSpec, Scene
from perception.params import PerceptionParams
from wallguard.runtime.loop import LoopParams
from wallguard.runtime.robot_backends import emulator_drive_log, first_stop_after
from wallguard.runtime.session import RobotBackendSpec as RobotChoice
from wallguard.runtime.session import SensorSpec, Session, SessionOptions

REPO = Path(__file__).resolve().parents[2]

#: An open floor: the robot drives straight ahead at 0.2 m/s; the only obstacle is far off.
OPEN_FLOOR = Scene(
    robot=RobotSpec(mode="constant", velocity=(0.2, 0.0), speed=0.2, max_speed=0.5),
    obstacles=(CircleObstacle((6.0, 2.5), 0.3),),
    duration=10.0,
    name="open_floor",
)


def _session(**options) -> Session:
    settings = LoopParams(stall_timeout=0.1, link_timeout=options.pop("link_timeout", 5.0))
    opts = SessionOptions(
        params=resolve_params("paper-exp2"),
        nominal="forward:0.2",
        width=160,
        height=120,
        rate=20.0,
        loop=settings,
        perception_params=PerceptionParams(threads=1),  # predictable on a shared machine
        **options,
    )
    return Session(
        SensorSpec("synthetic", "open_floor"), RobotChoice("emulator"), opts, scene=OPEN_FLOOR
    )


def _drive_commands(emulator, since: float) -> list[tuple[float, float, float]]:
    """(monotonic time, left m/s, right m/s) of every Drive Direct the emulator got since."""
    return [entry for entry in emulator_drive_log(emulator) if entry[0] >= since]


def _first_stop_after(commands, t0: float) -> float:
    stop = first_stop_after(commands, t0)
    return math.inf if stop is None else stop


def test_the_emulated_robot_drives_on_perception_and_ends_in_passive():
    session = _session()
    try:
        report = session.run(1.5)
        emulator = session.emulator
        assert report.reason == "duration"
        assert report.ticks >= 5  # ~20 fps for 1.5 s on an idle machine; far fewer under load
        # it drove forward on the way (the run's end then stops it)
        assert max(left for _, left, _ in emulator_drive_log(emulator)) > 0.15
    finally:
        session.close()
    assert emulator.mode.name == "PASSIVE"
    assert emulator.commanded == (0.0, 0.0)


def test_a_stalled_sensor_stops_the_robot_within_0_2_s():
    session = _session(stall_at=1.0)
    try:
        report = session.run(1.6)
        emulator = session.emulator
        stalled_at = session.source.stalled_at  # when the first missing frame was due
        commands = _drive_commands(emulator, stalled_at - 0.5)
    finally:
        session.close()
    assert report.stalls == 1
    assert any(left > 0 for t, left, _ in commands if t < stalled_at)  # it was moving
    stop = _first_stop_after(commands, stalled_at)
    assert stop - stalled_at <= 0.2, f"stop command {stop - stalled_at:.3f} s after the stall"
    # and nothing but zero speed was commanded for the rest of the stall
    assert all(left == 0 and right == 0 for t, left, right in commands if t >= stop)


def test_a_brief_port_loss_stops_the_robot_within_0_2_s_then_driving_resumes():
    session = _session()
    emulator = session.emulator
    lost_at: list[float] = []

    def pull_the_cable() -> None:
        time.sleep(1.0)
        lost_at.append(time.monotonic())
        emulator.lose_port(0.05)  # a USB glitch: the pty disappears for 50 ms

    thread = threading.Thread(target=pull_the_cable, daemon=True)
    thread.start()
    try:
        report = session.run(2.2)
        commands = _drive_commands(emulator, 0.0)
    finally:
        thread.join()
        session.close()
    assert report.link_losses >= 1  # (a stale stream on a loaded machine may count again)
    stop = _first_stop_after(commands, lost_at[0])
    assert stop - lost_at[0] <= 0.2, f"stop command {stop - lost_at[0]:.3f} s after the port loss"
    assert any(
        left > 0 for t, left, _ in commands if t > stop + 0.1
    )  # the link came back, so did driving
    assert report.reason == "duration"


def test_after_a_long_port_loss_the_robot_is_stopped_as_soon_as_the_port_returns():
    session = _session()
    emulator = session.emulator
    lost_at: list[float] = []
    back_at: list[float] = []

    def pull_the_cable() -> None:
        time.sleep(0.8)
        lost_at.append(time.monotonic())
        emulator.lose_port(0.6)
        deadline = time.monotonic() + 3.0
        while emulator.port_up and time.monotonic() < deadline:  # the pty goes ...
            time.sleep(0.001)
        while not emulator.port_up and time.monotonic() < deadline:  # ... and comes back
            time.sleep(0.001)
        back_at.append(time.monotonic())

    thread = threading.Thread(target=pull_the_cable, daemon=True)
    thread.start()
    try:
        session.run(2.2)
        commands = _drive_commands(emulator, 0.0)
    finally:
        thread.join()
        session.close()
    back = back_at[0]
    assert back - lost_at[0] >= 0.55
    # while the cable is out no host can reach the robot (it keeps its last command, as
    # the real one does); the stop comes with the reconnect
    stop = _first_stop_after(commands, lost_at[0])
    assert back - 0.01 <= stop <= back + 0.2, f"stop {stop - back:+.3f} s from the port's return"
    assert all(not (lost_at[0] + 0.02 < t < stop and left > 0) for t, left, _ in commands)


def test_a_port_that_never_returns_ends_the_run_with_the_robot_lost():
    session = _session(link_timeout=0.3)
    emulator = session.emulator
    threading.Timer(0.6, lambda: emulator.lose_port(30.0)).start()
    try:
        report = session.run(5.0)
    finally:
        session.close()  # must not hang or raise with the port gone
    assert report.reason == "robot-lost"
    assert report.duration < 2.5


def _scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "open_floor.toml"
    path.write_text(
        """
name = "open_floor"
duration = 30.0
params = "paper-exp2"

[robot]
mode = "constant"
velocity = [0.2, 0.0]
speed = 0.2
max_speed = 0.5

[[obstacles]]
kind = "circle"
center = [6.0, 2.5]
radius = 0.3
""",
        encoding="utf-8",
    )
    return path


def test_ctrl_c_stops_the_robot_and_leaves_it_in_passive(tmp_path):
    scene = _scene_file(tmp_path)
    perception = tmp_path / "perception.toml"
    perception.write_text("threads = 1\n", encoding="utf-8")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wallguard",
            "live",
            "--sensor",
            f"synthetic:{scene}",
            "--robot",
            "emulator",
            "--width",
            "160",
            "--height",
            "120",
            "--rate",
            "20",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert process.stderr is not None
        line = process.stderr.readline()
        while line and "Ctrl-C stops the robot" not in line:
            line = process.stderr.readline()
        assert line, "the live command did not start"
        time.sleep(1.0)
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    summary = json.loads(out)
    assert summary["end"] == "interrupted"
    assert summary["robot_mode_at_exit"] == "PASSIVE"
    assert summary["frames"] >= 5
    assert "robot stopped" in err
