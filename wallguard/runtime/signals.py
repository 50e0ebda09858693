"""Every catchable signal that would end or suspend a robot run is handled as Ctrl-C is.

Closing the terminal (SIGHUP), ``kill`` (SIGTERM), an SSH drop, Ctrl-\\ (SIGQUIT) or
Ctrl-Z (SIGTSTP: a suspended process cannot stop its robot) would otherwise end the
process with the robot still executing its last drive command. Inside
:func:`stop_on_signals` each of them raises :class:`StopSignal` in the main thread, a
``KeyboardInterrupt``, so the very code that stops the robot on Ctrl-C runs: the loop
stops the wheels, the ``finally`` clauses close the robot (the Create 2 left in Passive)
and the command prints its summary. A second signal while that cleanup runs is counted,
never raised, so it cannot cut the cleanup short.

What no handler can catch (SIGKILL, an out-of-memory kill, SIGSTOP) is covered by the
Create 2 supervisor (``robot.create2.supervisor``), a process of its own that stops the
robot when the loop's heartbeat stops.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


def _catchable(names: tuple[str, ...]) -> tuple[signal.Signals, ...]:
    return tuple(getattr(signal, n) for n in names if hasattr(signal, n))


#: Signals whose default action ends (or suspends) the process and that a handler can
#: catch, and SIGINT (Ctrl-C: a second one then cannot cut the cleanup short). The
#: synchronous faults (SIGSEGV, SIGBUS, SIGFPE, SIGILL) cannot be handled in Python code.
STOP_SIGNALS: tuple[signal.Signals, ...] = _catchable(
    (
        "SIGINT",
        "SIGTERM",
        "SIGHUP",
        "SIGQUIT",
        "SIGTSTP",
        "SIGTTIN",
        "SIGTTOU",
        "SIGUSR1",
        "SIGUSR2",
        "SIGALRM",
        "SIGVTALRM",
        "SIGPROF",
        "SIGXCPU",
        "SIGXFSZ",
        "SIGPWR",
        "SIGIO",
    )
)


class StopSignal(KeyboardInterrupt):
    """A termination signal arrived: stop the robot as for Ctrl-C.

    Attributes:
        signum: the signal's number; ``name`` its name (``"SIGTERM"``).
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.name = signal.Signals(signum).name
        super().__init__(f"{self.name} received: the robot is being stopped")

    @property
    def exit_status(self) -> int:
        """The shell's convention for a process ended by this signal: 128 + number."""
        return 128 + self.signum


class SignalState:
    """What :func:`stop_on_signals` saw: the signals received, in order."""

    def __init__(self) -> None:
        self.received: list[str] = []

    @property
    def first(self) -> str | None:
        return self.received[0] if self.received else None


@contextmanager
def stop_on_signals(
    signals: tuple[signal.Signals, ...] = STOP_SIGNALS,
) -> Iterator[SignalState]:
    """Within the block, the first of ``signals`` raises :class:`StopSignal`; later ones
    are only recorded. The previous handlers are restored on exit. Outside the main
    thread (where Python cannot install handlers) the block runs unprotected."""
    state = SignalState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        state.received.append(signal.Signals(signum).name)
        if len(state.received) == 1:
            raise StopSignal(signum)

    previous = {}
    try:
        for s in signals:
            previous[s] = signal.signal(s, handler)
        yield state
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


__all__ = ["STOP_SIGNALS", "SignalState", "StopSignal", "stop_on_signals"]
