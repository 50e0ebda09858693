"""``wallguard bench TARGET``: speed figures (medians and ratios), never timed tests."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from typing import Any

import wallguard.benchmarks


def register(sub: Any) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and print its figures")
    targets = parser.add_subparsers(dest="target", metavar="TARGET")
    for info in sorted(pkgutil.iter_modules(wallguard.benchmarks.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"wallguard.benchmarks.{info.name}")
        module.register(targets)
    parser.set_defaults(handler=lambda args: _missing_target(parser, args))


def _missing_target(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    parser.print_help()
    return 2
