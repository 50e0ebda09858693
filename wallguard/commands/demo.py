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
            "Drives the shipped cluttered-room scene in simulation, renders what a RealSense D435 "
            "on the robot sees along that drive, processes the sequence offline (perception -> "
            "impedance model -> commands) with a rerun recording, and reproduces the paper's two "
            "simulation experiments. Everything lands in --out."
        ),
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from wallguard.cli import main

    out: Path = args.out
    scene = "cluttered_room"
    drive = out / f"{scene}_sim"
    sequence = out / f"{scene}_sequence"
    steps = [
        # a closed-loop drive through the room with exact obstacles, as the robot would go
        ["sim", scene, "--out", str(drive), "--robot", "diffdrive", "--plots"],
        # what a RealSense D435 on the robot sees along that drive
        [
            "render",
            scene,
            "--out",
            str(sequence),
            "--sensor",
            "realsense-d435",
            "--trajectory",
            str(drive / "trajectory.csv"),
            "--fps",
            "15",
            "--force",
        ],
        # the main job: the recorded sequence processed offline, frame by frame
        [
            "process",
            str(sequence),
            "--out",
            str(out / f"{scene}_processed"),
            "--rerun",
            str(out / f"{scene}_processed.rrd"),
            "--rerun-every",
            "5",
            "--overwrite",
        ],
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
