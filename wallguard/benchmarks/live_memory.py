"""``wallguard bench live-memory``: resident memory over a long emulated live run.

The run is ``wallguard live``'s: the synthetic depth camera rendered at the emulated
Create 2's true pose, the perception pipeline, the model, and the real driver on the
emulator's pty, summarised by ``commands.live.LiveSummary`` (running aggregates). The
robot drives ahead at 0.2 m/s in a short corridor until the wall ahead holds it, then
keeps perceiving the wall and the pillars beside it for the rest of the run.

The process's resident set size (``VmRSS`` of ``/proc/self/status``) is sampled every
``--sample-every`` seconds; the figure is its growth from the end of the warm-up
(``--warmup``, default the first minute: compiled kernels, allocator pools and caches
fill there) to the end, and the slope in MB per minute over that span. Target: growth
under 20 MB over a 10-minute run. ``--keep-ticks`` also keeps every tick as ``live``
once did, to show what that costs.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "live-memory",
        help="resident memory over a long emulated live run (growth after the warm-up)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "--duration", type=float, default=600.0, help="seconds of live run (default 600)"
    )
    parser.add_argument(
        "--warmup",
        type=float,
        help="seconds before the growth is measured (default: 60, or a tenth of a shorter run)",
    )
    parser.add_argument(
        "--sample-every", type=float, default=1.0, help="seconds between RSS samples (default 1)"
    )
    parser.add_argument("--width", type=int, default=160, help="render width (default 160)")
    parser.add_argument("--height", type=int, default=120, help="render height (default 120)")
    parser.add_argument("--rate", type=float, default=15.0, help="frames per second (default 15)")
    parser.add_argument(
        "--keep-ticks", action="store_true", help="also keep every Tick (the old live command)"
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def rss_bytes(pid: int | str = "self") -> int:
    """Resident set size of a process, bytes (Linux ``/proc``)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    message = f"no VmRSS in /proc/{pid}/status"
    raise OSError(message)


def corridor_scene() -> Any:
    """A short corridor: a wall 2.2 m ahead of the robot, a pillar on each side."""
    from interfaces.scene import BoxObstacle, CircleObstacle, RobotSpec, Scene

    return Scene(
        robot=RobotSpec(mode="constant", velocity=(0.2, 0.0), speed=0.2, max_speed=0.5),
        obstacles=(
            BoxObstacle((2.6, 0.0), (0.2, 3.0)),
            CircleObstacle((1.2, 0.8), 0.15),
            CircleObstacle((1.6, -0.8), 0.15),
        ),
        duration=600.0,
        name="live_memory_corridor",
    )


def growth(samples: list[tuple[float, int]], warmup: float) -> dict[str, float]:
    """RSS figures from (seconds, bytes) samples: at the warm-up's end, at the end, the
    growth between (MB) and its least-squares slope (MB per minute)."""
    import numpy as np

    after = [(t, b) for t, b in samples if t >= warmup]
    if len(after) < 2:
        message = f"fewer than 2 RSS samples after the {warmup:g} s warm-up: run longer"
        raise ValueError(message)
    t = np.array([a[0] for a in after])
    mb = np.array([a[1] for a in after]) / 1e6
    slope = float(np.polyfit(t / 60.0, mb, 1)[0])
    return {
        "rss_at_warmup_mb": float(mb[0]),
        "rss_end_mb": float(mb[-1]),
        "rss_max_mb": float(mb.max()),
        "growth_mb": float(mb[-1] - mb[0]),
        "slope_mb_per_min": slope,
    }


def run(args: argparse.Namespace) -> int:
    from avoidance import resolve_params
    from interfaces.validation import check_number
    from perception.params import PerceptionParams
    from wallguard.commands.live import LiveSummary
    from wallguard.files import write_json_atomic
    from wallguard.runtime.loop import LoopParams
    from wallguard.runtime.session import (
        RobotBackendSpec,
        SensorSpec,
        Session,
        SessionError,
        SessionOptions,
    )
    from wallguard.runtime.signals import stop_on_signals

    duration = check_number(
        "--duration (s)", args.duration, low=1.0, high=86400.0, error=SessionError
    )
    every = check_number(
        "--sample-every (s)", args.sample_every, low=0.05, high=60.0, error=SessionError
    )
    warmup = args.warmup if args.warmup is not None else min(60.0, duration / 10.0)
    warmup = check_number("--warmup (s)", warmup, low=0.0, high=duration, error=SessionError)
    scene = corridor_scene()
    options = SessionOptions(
        params=resolve_params("paper-exp2"),
        nominal="forward:0.2",
        width=args.width,
        height=args.height,
        rate=args.rate,
        perception_params=PerceptionParams(threads=1),
        loop=LoopParams(stall_timeout=0.3, frame_period=1.0 / args.rate),
    )
    summary = LiveSummary(scene)
    kept: list[Any] = []

    def on_tick(tick: Any) -> None:
        summary(tick)
        if args.keep_ticks:
            kept.append(tick)

    samples: list[tuple[float, int]] = []
    done = threading.Event()
    with stop_on_signals():
        session = Session(
            SensorSpec("synthetic", scene.name), RobotBackendSpec("emulator"), options, scene=scene
        )
        t0 = time.monotonic()

        def sample() -> None:
            while not done.is_set():
                samples.append((time.monotonic() - t0, rss_bytes()))
                done.wait(every)

        sampler = threading.Thread(target=sample, name="rss-sampler", daemon=True)
        sampler.start()
        try:
            report = session.run(duration, on_tick=on_tick)
        finally:
            done.set()
            sampler.join(timeout=5.0)
            session.close()
    figures = growth(samples, warmup)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    result = {
        "duration_s": report.duration,
        "frames": summary.frames,
        "fps": summary.frames / report.duration if report.duration > 0 else 0.0,
        "end": report.reason,
        "warmup_s": warmup,
        "keep_ticks": bool(args.keep_ticks),
        "min_clearance_m": summary.min_clearance,
        **figures,
        "machine": platform.machine(),
        "python": platform.python_version(),
        "load_average": list(load),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    print(
        f"live memory over {report.duration:.0f} s ({summary.frames} frames, "
        f"{result['fps']:.1f} fps, {args.width}x{args.height}, end {report.reason}"
        f"{', keeping every tick' if args.keep_ticks else ''}):"
    )
    print(
        f"  RSS {figures['rss_at_warmup_mb']:.1f} MB after the {warmup:g} s warm-up, "
        f"{figures['rss_end_mb']:.1f} MB at the end (max {figures['rss_max_mb']:.1f}): "
        f"growth {figures['growth_mb']:+.1f} MB, slope {figures['slope_mb_per_min']:+.2f} MB/min "
        f"(target: growth < 20 MB over 10 min)"
    )
    print(f"  load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}", file=sys.stderr)
    if args.json is not None:
        write_json_atomic(args.json, result)
    return 0
