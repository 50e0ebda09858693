"""Shared fixtures of the robot tests: an emulated Create 2 on a pty, and helpers."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import serial

from robot.create2 import protocol as oi
from robot.create2.emulator import Create2Emulator, EmulatorConfig


def _wait_until(predicate: Callable[[], bool], timeout: float = 2.0, every: float = 0.005) -> bool:
    """Poll ``predicate`` until it holds or ``timeout`` seconds pass; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(every)
    return predicate()


def _wall_world(
    x_wall: float, radius: float = 0.17
) -> Callable[[float, float, float], tuple[np.ndarray, np.ndarray]]:
    """A straight wall along x = ``x_wall`` (the robot on the x < x_wall side)."""

    def world(x: float, y: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([x_wall - x - radius]), np.array([[x_wall, y]])

    return world


def _post_world(cx: float, cy: float, post_radius: float, radius: float = 0.17):
    """A round post of ``post_radius`` centred at (cx, cy)."""

    def world(x: float, y: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        d = math.hypot(x - cx, y - cy)
        ux, uy = ((x - cx) / d, (y - cy) / d) if d > 0 else (1.0, 0.0)
        return np.array([d - post_radius - radius]), np.array(
            [[cx + post_radius * ux, cy + post_radius * uy]]
        )

    return world


@pytest.fixture
def wait_until() -> Callable[..., bool]:
    """``wait_until(predicate, timeout=2.0)``: poll until it holds (no fixed sleeps)."""
    return _wait_until


@pytest.fixture
def wall_world():
    """Factory: ``wall_world(x_wall)`` -> an emulator world with a wall at x = x_wall."""
    return _wall_world


@pytest.fixture
def post_world():
    """Factory: ``post_world(cx, cy, r)`` -> an emulator world with a round post."""
    return _post_world


@pytest.fixture
def make_emulator(tmp_path) -> Iterator[Callable[..., Create2Emulator]]:
    """Factory of started emulators (closed at teardown), each with a link in tmp_path."""
    made: list[Create2Emulator] = []

    def make(config: EmulatorConfig | None = None, **kwargs) -> Create2Emulator:
        emu = Create2Emulator(
            config or EmulatorConfig(), link=tmp_path / f"create2-{len(made)}", **kwargs
        )
        made.append(emu)
        return emu.start()

    yield make
    for emu in made:
        emu.close()


@pytest.fixture
def emulator(make_emulator) -> Create2Emulator:
    """A started emulator with default settings."""
    return make_emulator()


class RawPort:
    """The host side of the pty through pyserial, for byte-level emulator tests."""

    def __init__(self, path: str) -> None:
        self.serial = serial.Serial(path, 115200, timeout=0.01)
        self.serial.reset_input_buffer()

    def send(self, data: bytes) -> None:
        self.serial.write(data)

    def read_for(self, seconds: float) -> bytes:
        out = bytearray()
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            out += self.serial.read(4096)
        return bytes(out)

    def read_exactly(self, count: int, timeout: float = 1.0) -> bytes:
        out = bytearray()
        deadline = time.monotonic() + timeout
        while len(out) < count and time.monotonic() < deadline:
            out += self.serial.read(count - len(out))
        return bytes(out)

    def frames(self, ids, seconds: float) -> list[oi.StreamFrame]:
        return oi.StreamFramer(ids).feed(self.read_for(seconds))

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):
            self.serial.close()


@pytest.fixture
def open_raw() -> Iterator[Callable[[str], RawPort]]:
    """Factory: ``open_raw(path)`` -> a :class:`RawPort` (closed at teardown)."""
    opened: list[RawPort] = []

    def make(path: str) -> RawPort:
        port = RawPort(path)
        opened.append(port)
        return port

    yield make
    for port in opened:
        port.close()


@pytest.fixture
def raw(emulator, open_raw) -> RawPort:
    """The default emulator's port, opened raw."""
    return open_raw(emulator.port)
