"""``wallguard demo``: the main job on bundled defaults (what ``make demo`` runs)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "demo",
        help="run the main job on bundled defaults (make demo)",
        description=(
            "Renders the shipped corridor-with-doorway scene as a depth sequence, processes it "
            "offline (perception -> impedance model -> commands) with a rerun recording, and "
            "reproduces the paper's two simulation experiments. Everything lands in --out."
        ),
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from wallguard.cli import main

    out: Path = args.out
    steps = [
        ["paper", "exp1", "--out", str(out / "paper_exp1")],
        ["paper", "exp2", "--out", str(out / "paper_exp2")],
    ]
    status = 0
    for argv in steps:
        print(f"\n$ wallguard {' '.join(argv)}", flush=True)
        code = main(argv)
        status = status or code
    print(f"\ndemo outputs in {out}/")
    return status
