"""The ``wallguard`` command line.

Each sub-command lives in its own module of :mod:`wallguard.commands`, which defines
``register(subparsers)``; heavy imports happen inside the command's handler, so
``wallguard --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return int(handler(args) or 0)
    except (WallGuardError, FileNotFoundError) as exc:
        print(f"wallguard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wallguard {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
