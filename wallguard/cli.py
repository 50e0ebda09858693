"""The ``wallguard`` command line.

Each sub-command lives in its own module of :mod:`wallguard.commands`, which defines
``register(subparsers)``; heavy imports happen inside the command's handler, so
``wallguard --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

import wallguard
import wallguard.commands
from interfaces.errors import WallGuardError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wallguard",
        description="Obstacle avoidance with a multi-layered non-contact impedance model.",
    )
    parser.add_argument("--version", action="version", version=f"wallguard {wallguard.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(wallguard.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"wallguard.commands.{info.name}")
        module.register(sub)
    return parser


#: Exit status after the reader of stdout went away (``| head``): 128 + SIGPIPE, what a
#: shell reports for a tool killed by the signal, as ``cat`` or ``grep`` would be.
EXIT_BROKEN_PIPE = 128 + 13

#: Functions that check or load what the user gave (files, options, parameters): an
#: ``OverflowError`` or ``MemoryError`` raised under one of them is caused by an input
#: beyond what the checks bound, and is reported as an input error; raised anywhere else
#: it is a bug, and keeps its traceback.
INPUT_CHECKERS = frozenset(
    {
        "__post_init__",
        "from_dict",
        "from_toml",
        "load",
        "load_scene",
        "scene_from_dict",
        "load_preset",
        "preset_from_dict",
        "resolve_params",
        "read_trajectory_csv",
        "check_number",
        "check_integer",
        "_check_args",
    }
)


def _input_checker(exc: BaseException) -> str | None:
    """The innermost input-checking function the exception passed through, or None."""
    found = None
    tb = exc.__traceback__
    while tb is not None:
        name = tb.tb_frame.f_code.co_name
        if name in INPUT_CHECKERS:
            found = f"{tb.tb_frame.f_globals.get('__name__', '?')}.{name}"
        tb = tb.tb_next
    return found


def _stdout_is_broken() -> bool:
    """True when stdout is a pipe whose reader has gone (``poll`` reports an error on
    its write end); a broken pipe elsewhere (a socket, a child process) is not this."""
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        events = poller.poll(0)
    except (OSError, ValueError, AttributeError):
        return False
    return any(mask & (select.POLLERR | select.POLLHUP) for _, mask in events)


def _quiet_broken_pipe() -> int:
    # Point stdout at /dev/null so that the interpreter's last flush at exit does not
    # raise (and print) a second BrokenPipeError.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status.

    Exit statuses: 0 done; 1 a command's own failure (a paper claim that fails, a
    safety stop); 2 bad input (a one-line ``wallguard CMD: error: ...`` on stderr, as
    argparse does for bad options); 130 interrupted; 141 stdout closed by its reader.
    """
    try:
        return _run(argv)
    except BrokenPipeError:
        if _stdout_is_broken():
            return _quiet_broken_pipe()
        raise


def _run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    command = f"wallguard {args.command}"
    try:
        status = int(handler(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handling below
        return status
    except BrokenPipeError:
        raise
    except (WallGuardError, FileNotFoundError) as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        # A path the user named cannot be written or read as asked.
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except (OverflowError, MemoryError) as exc:
        checker = _input_checker(exc)
        if checker is None:
            raise
        what = (
            "a number too large to compute with"
            if isinstance(exc, OverflowError)
            else "more memory than there is"
        )
        print(
            f"{command}: error: an input needs {what} ({type(exc).__name__}: {exc}, in {checker}); "
            "check the magnitudes in the files and options given",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
