"""`wallguard live` fails safe, tried as an adversarial user would, on the emulated Create 2
through the real driver: signals, an outright kill, a lost robot, bounded memory, and
several sensors."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from avoidance import resolve_params
from interfaces.scene import CircleObstacle, RobotSpec, Scene
from perception.params import PerceptionParams
from robot.create2 import Create2Emulator, OIMode
from wallguard.commands.live import LiveSummary
from wallguard.runtime.loop import LoopParams
from wallguard.runtime.multisensor import seen_sectors, sees
from wallguard.runtime.robot_backends import emulator_drive_log, first_stop_after
from wallguard.runtime.session import (
    RobotBackendSpec,
    SensorSpec,
    Session,
    SessionError,
    SessionOptions,
    closed_loop_summary,
)

REPO = Path(__file__).resolve().parents[2]

SCENE = """
name = "open_floor"
duration = 60.0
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
"""

#: A camera looking backwards: the D435's geometry turned half a turn about z.
REAR_CAMERA = """
kind = "depth"
name = "rear-d435"
depth_scale = 1000.0
min_range = 0.2
max_range = 6.0
ground = "known"

[intrinsics]
width = 640
height = 480
fx = 390.431
fy = 390.431
cx = 331.388
cy = 242.187

[mount]
x = -0.12
y = 0.0
z = 0.30
roll = 0.0
pitch = 0.30
yaw = 3.141592653589793
"""


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


class LiveProcess:
    """`wallguard live` in a process of its own; its stderr lines are collected."""

    def __init__(self, *argv: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "wallguard", "live", *argv],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.lines: list[str] = []
        self.out = ""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._out_reader = threading.Thread(target=self._read_out, daemon=True)
        self._out_reader.start()

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.lines.append(line)

    def _read_out(self) -> None:
        assert self.process.stdout is not None
        self.out = self.process.stdout.read()

    def wait_for(self, text: str, timeout: float = 60.0) -> str:
        assert _wait(lambda: any(text in line for line in self.lines), timeout), "".join(self.lines)
        return next(line for line in self.lines if text in line)

    def finish(self, timeout: float = 30.0) -> int:
        code = self.process.wait(timeout=timeout)
        self._reader.join(timeout=5.0)
        self._out_reader.join(timeout=5.0)
        return code

    @property
    def err(self) -> str:
        return "".join(self.lines)

    def supervisor_pid(self) -> int | None:
        for line in self.lines:
            if "supervisor process" in line:
                return int(line.split("supervisor process")[1].split()[0])
        return None

    def end(self) -> None:
        """Kill it (and its supervisor) if a failed test left them running."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        pid = self.supervisor_pid()
        if pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def _common(tmp_path: Path) -> list[str]:
    scene = tmp_path / "open_floor.toml"
    scene.write_text(SCENE, encoding="utf-8")
    perception = tmp_path / "perception.toml"
    perception.write_text("threads = 1\n", encoding="utf-8")
    return [
        "--sensor",
        f"synthetic:{scene}",
        "--width",
        "96",
        "--height",
        "72",
        "--rate",
        "15",
        "--stall-timeout",
        "0.3",
        "--perception-params",
        str(perception),
    ]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_or_sighup_to_live_stops_the_robot_and_leaves_it_in_passive(tmp_path, signum):
    live = LiveProcess(*_common(tmp_path), "--robot", "emulator")
    try:
        live.wait_for("Ctrl-C stops the robot")
        time.sleep(2.0)
        live.process.send_signal(signum)
        code = live.finish()
    finally:
        live.end()
    assert code == 128 + signum, live.err
    summary = json.loads(live.out)
    assert summary["end"] == "interrupted"
    assert summary["signal"] == signal.Signals(signum).name
    assert summary["robot_mode_at_exit"] == "PASSIVE"
    assert f"{signal.Signals(signum).name} received; robot stopped, left in PASSIVE" in live.err


@pytest.fixture
def emulator(tmp_path):
    """A Create 2 emulator in this (the test's) process, outliving the loop's process."""
    emu = Create2Emulator(link=tmp_path / "create2").start()
    yield emu
    emu.close()


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP])
def test_killing_the_loop_process_leaves_the_robot_stopped_and_in_passive(
    tmp_path, emulator, signum
):
    live = LiveProcess(*_common(tmp_path), "--robot", f"create2:{emulator.port}")
    try:
        live.wait_for("supervisor process")
        assert _wait(lambda: emulator.commanded[0] > 0.05, timeout=60.0), live.err  # driving
        killed_at = time.monotonic()
        live.process.send_signal(signum)
        code = live.finish()
        assert _wait(lambda: emulator.commanded == (0.0, 0.0) and emulator.mode == OIMode.PASSIVE)
        stop = first_stop_after(emulator_drive_log(emulator), killed_at)
        pid = live.supervisor_pid()
        assert pid is not None
        # the supervisor ends by itself once the robot is safe
        assert _wait(lambda: not Path(f"/proc/{pid}").exists() or _zombie(pid), timeout=10.0)
    finally:
        live.end()
    assert code == -signum if signum == signal.SIGKILL else code == 128 + signum
    assert stop is not None
    # a safety bound with ample margin (the measured stop times are in docs/live.md)
    assert stop - killed_at < 1.0, f"the stop reached the robot {stop - killed_at:.3f} s after"
    print(f"{signal.Signals(signum).name}: stop {1000 * (stop - killed_at):.1f} ms after")


def _zombie(pid: int) -> bool:
    with contextlib.suppress(OSError):
        return " Z " in Path(f"/proc/{pid}/stat").read_text()
    return True


def test_a_lost_robot_is_a_non_zero_exit_with_a_warning_that_it_may_still_be_moving(tmp_path):
    live = LiveProcess(
        *_common(tmp_path),
        "--robot",
        "emulator",
        "--lose-port-at",
        "1.5",
        "--lose-port-for",
        "60",
        "--link-timeout",
        "0.3",
        "--duration",
        "30",
    )
    try:
        code = live.finish(timeout=90)
    finally:
        live.end()
    assert code == 3, live.err
    summary = json.loads(live.out)
    assert summary["end"] == "robot-lost"
    assert "a real robot may still be" in live.err and "moving" in live.err
    assert summary["last_command_mps"][0] > 0.0  # what it was last told, in the warning too


OPEN_FLOOR = Scene(
    robot=RobotSpec(mode="constant", velocity=(0.2, 0.0), speed=0.2, max_speed=0.5),
    obstacles=(CircleObstacle((1.2, 0.0), 0.2),),
    duration=8.0,
    name="open_floor",
)


def test_the_running_summary_equals_the_summary_of_every_tick():
    options = SessionOptions(
        params=resolve_params("paper-exp2"),
        nominal="forward:0.3",
        perception="oracle",
        rate=20.0,
        loop=LoopParams(frame_period=0.05),
        virtual_time=True,
    )
    ticks = []
    running = LiveSummary(OPEN_FLOOR)

    def on_tick(tick) -> None:
        ticks.append(tick)
        running(tick)

    with Session(
        SensorSpec("synthetic", "open_floor"), RobotBackendSpec("sim"), options, scene=OPEN_FLOOR
    ) as session:
        report = session.run(8.0, on_tick=on_tick)
    expected = closed_loop_summary(OPEN_FLOOR, ticks, report)
    got = running.figures(report.reason)
    assert {"min_clearance_m", "stopped", "max_jerk_mps3", "path_length_m"} <= got.keys()
    from wallguard.sim import guard_summary

    guard, expected_guard = got.pop("guard"), guard_summary(ticks)  # the loop's guard acted
    assert guard["reasons"] == expected_guard.pop("reasons")
    assert {k: v for k, v in guard.items() if k != "reasons"} == pytest.approx(expected_guard)
    for key, value in got.items():
        assert key in expected, key
        if isinstance(value, float):
            assert value == pytest.approx(expected[key], rel=1e-9, abs=1e-12), key
        else:
            assert value == expected[key], key
    assert running.frames == len(ticks) > 50
    assert got["stopped"]  # it stopped in front of the post, and the summaries agree on when


def test_sensor_specifications_take_their_own_sensor_file():
    spec = SensorSpec.parse("seq:/data/run 3@rear.toml")
    assert (spec.kind, spec.argument, spec.sensor_file) == ("seq", "/data/run 3", "rear.toml")
    assert SensorSpec.parse("synthetic:office").sensor_file == ""
    assert SensorSpec.parse("synthetic:office@kinect").sensor_file == "kinect"
    with pytest.raises(SessionError, match="nothing after '@'"):
        SensorSpec.parse("bag:x.bag@")


def test_a_forward_camera_and_a_rear_camera_see_front_and_back_together(tmp_path):
    rear = tmp_path / "rear.toml"
    rear.write_text(REAR_CAMERA, encoding="utf-8")
    options = SessionOptions(
        params=resolve_params("paper-exp2"),
        nominal="forward:0.0",
        width=96,
        height=72,
        rate=10.0,
        perception_params=PerceptionParams(threads=1),
        loop=LoopParams(stall_timeout=0.5, frame_period=0.1),
    )
    names = set()
    session = Session(
        [SensorSpec("synthetic", "open_floor"), SensorSpec("synthetic", "open_floor", str(rear))],
        RobotBackendSpec("sim"),
        options,
        scene=OPEN_FLOOR,
    )
    try:
        session.run(1.5, on_tick=lambda tick: names.add(tick.frame.sensor.name))
        sectors = session.seen_sectors
    finally:
        session.close()
    assert len(names) == 2  # frames of both sensors went through the loop
    assert sectors is not None and sectors.shape == (2, 2)
    assert sees(sectors, 0.0) and sees(sectors, math.pi) and sees(sectors, -3.0)
    assert not sees(sectors, math.pi / 2)  # neither camera looks sideways
    # one D435: +-39.3 degrees about its axis
    front = seen_sectors([session.sensors[0]])
    assert front is not None
    assert math.degrees(front[0, 1]) == pytest.approx(39.3, abs=0.2)


def _in_a_terminal(slave_name: str):
    """preexec_fn: a session of its own with the pty as its controlling terminal."""

    def become() -> None:
        os.setsid()
        fd = os.open(slave_name, os.O_RDWR)  # the first tty a session leader opens is its own
        for target in (0, 1, 2):
            if target != 1:
                os.dup2(fd, target)

    return become


def test_keys_in_a_terminal_that_is_lost_stop_the_robot_and_the_summary_is_kept(tmp_path):
    master, slave = os.openpty()
    slave_name = os.ttyname(slave)
    os.close(slave)
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wallguard",
            "live",
            *_common(tmp_path),
            "--robot",
            "emulator",
            "--nominal",
            "keys:0.5",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
        preexec_fn=_in_a_terminal(slave_name),  # no threads run in the child yet
    )
    screen = bytearray()
    try:
        deadline = time.monotonic() + 60.0
        while b"Ctrl-C stops the robot" not in screen and time.monotonic() < deadline:
            with contextlib.suppress(OSError):
                import select

                if select.select([master], [], [], 0.1)[0]:
                    screen += os.read(master, 4096)
        assert b"Ctrl-C stops the robot" in screen, screen.decode(errors="replace")
        for _ in range(40):  # a held up arrow: the terminal repeats it
            os.write(master, b"\x1b[A")
            time.sleep(0.05)
        os.close(master)  # the terminal is gone (a window closed, an SSH link dropped)
        master = -1
        out, _ = process.communicate(timeout=30)
    finally:
        if master >= 0:
            os.close(master)
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    summary = json.loads(out)  # the summary is not lost
    assert summary["robot_mode_at_exit"] == "PASSIVE"
    assert summary["frames"] >= 3
    # the terminal's hangup (SIGHUP) or the key reader's watchdog ended it, never a crash
    assert process.returncode in (0, 128 + signal.SIGHUP), summary
    assert summary.get("signal") == "SIGHUP" or "terminal" in summary.get("operator_fault", "")


def test_a_signal_exits_128_plus_its_number_and_a_lost_robot_exits_3_with_a_warning():
    from wallguard.commands.live import EXIT_ROBOT_LOST, exit_status
    from wallguard.runtime.signals import StopSignal

    status, lines = exit_status({"robot_mode_at_exit": "PASSIVE"}, StopSignal(signal.SIGTERM))
    assert status == 143
    assert lines == ["wallguard live: SIGTERM received; robot stopped, left in PASSIVE"]
    status, lines = exit_status({"end": "robot-lost", "last_command_mps": [0.15, 0.15]}, None)
    assert status == EXIT_ROBOT_LOST == 3
    assert "+0.15 / +0.15 m/s" in lines[1] and "may still be moving" in lines[1]
    assert exit_status({"end": "duration"}, None) == (0, [])


@pytest.mark.parametrize(
    ("option", "value", "named"),
    [
        ("--rate", "1e9", "--rate"),
        ("--speed-limit", "nan", "--speed-limit"),
        ("--link-timeout", "-1", "--link-timeout"),
        ("--width", "100000", "--width"),
        ("--lose-port-for", "inf", "--lose-port-for"),
    ],
)
def test_bad_numbers_are_refused_before_anything_starts(option, value, named, capsys):
    from wallguard.cli import main

    rc = main(["live", "--sensor", "synthetic:office", "--robot", "sim", option, value])
    assert rc == 2
    assert named in capsys.readouterr().err


def test_the_live_memory_benchmark_runs_briefly_and_reports_the_growth(tmp_path, capsys):
    from wallguard.cli import main

    out = tmp_path / "live_memory.json"
    argv = ["bench", "live-memory", "--duration", "4", "--warmup", "1", "--sample-every", "0.25"]
    assert main([*argv, "--width", "64", "--height", "48", "--json", str(out)]) == 0
    figures = json.loads(out.read_text(encoding="utf-8"))
    assert figures["frames"] > 0 and figures["end"] == "duration"
    assert math.isfinite(figures["growth_mb"]) and figures["rss_end_mb"] > 50.0
    assert "growth" in capsys.readouterr().out
