"""``wallguard bench TARGET``: speed figures (medians and ratios), never timed tests.

The targets (one module each in :mod:`wallguard.benchmarks`) are registered when
``bench`` itself is parsed, not when the top-level parser is built: the benchmark
modules import numpy and the parts they time, which ``wallguard --help`` and every
other command do not need.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any


class _TargetsParser(argparse.ArgumentParser):
    """The ``bench`` parser: adds its targets on first use (parsing or help)."""

    _targets_loaded = False

    def _load_targets(self) -> None:
        if self._targets_loaded:
            return
        self._targets_loaded = True
        import importlib
        import pkgutil

        import wallguard.benchmarks

        # plain parsers for the targets: a _TargetsParser would add TARGET to each of them
        targets = self.add_subparsers(
            dest="target", metavar="TARGET", parser_class=argparse.ArgumentParser
        )
        modules = sorted(pkgutil.iter_modules(wallguard.benchmarks.__path__), key=lambda m: m.name)
        for info in modules:
            module = importlib.import_module(f"wallguard.benchmarks.{info.name}")
            module.register(targets)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self._load_targets()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._load_targets()
        return super().format_help()


def register(sub: Any) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and print its figures")
    parser.__class__ = _TargetsParser
    parser.set_defaults(handler=lambda args: _missing_target(parser, args))


def _missing_target(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    parser.print_help()
    return 2
