"""``wallguard bench process``: offline throughput of ``wallguard process`` on a rendered
sequence, PNG decoding overlapped with the loop or not.

The sequence (default: the one ``wallguard demo`` renders, the cluttered room seen by a
RealSense D435 at 640x480 along the simulated drive, 316 frames) is processed twice by
the real command (:func:`wallguard.commands.process.process`) into temporary folders:
once with every PNG decoded in the loop's thread when the frame is asked for
(``decode_threads = 0``), once with the sequence reader's default decoding threads
working ahead (:func:`datasets.tum.default_decode_threads`; OpenCV releases the GIL while
it decodes). Throughput is frames per second after start-up: (frames - 1) over the time
from the first frame's arrival to the last one's (``latency.csv``). The two runs'
``obstacles.jsonl`` and ``commands.csv`` must be identical byte for byte (the loop does
not depend on how its frames were read); ``same_outputs`` says whether they are.
A benchmark, never a timed test: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from wallguard.files import write_json_atomic

DEFAULT_SEQUENCE = Path("out/demo/cluttered_room_sequence")
#: The files that must not depend on how the frames were decoded.
COMPARED = ("obstacles.jsonl", "commands.csv")


def register(targets: Any) -> None:
    parser = targets.add_parser(
        "process",
        help="offline throughput of wallguard process, PNG decoding overlapped or not",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument(
        "sequence",
        nargs="?",
        type=Path,
        default=DEFAULT_SEQUENCE,
        help=f"a rendered sequence folder (default: {DEFAULT_SEQUENCE}, made by wallguard demo)",
    )
    parser.add_argument("--limit", type=int, help="process at most this many frames")
    parser.add_argument(
        "--decode-threads",
        type=int,
        help="decoding threads of the overlapped run (default: the reader's default)",
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="pairs of runs, alternating order (default 1)"
    )
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    parser.set_defaults(handler=run)


def throughput(folder: Path) -> dict[str, float]:
    """Frames per second after start-up of a finished run in ``folder``, from its
    ``latency.csv`` arrivals, and the median per-frame latencies."""
    import numpy as np

    from wallguard.outputs import read_csv

    lat = read_csv(folder / "latency.csv")
    arrival = lat["arrival"]
    n = int(arrival.size)
    span = float(arrival[-1] - arrival[0]) if n > 1 else float("nan")
    return {
        "frames": n,
        "frames_per_s": (n - 1) / span if n > 1 and span > 0 else float("nan"),
        "ms_per_frame": 1e3 * span / (n - 1) if n > 1 else float("nan"),
        "perception_p50_ms": float(np.median(lat["perception_ms"])),
        "arrival_to_command_p50_ms": float(np.median(lat["arrival_to_command_ms"])),
    }


def process_once(sequence: Path, out: Path, decode_threads: int, limit: int | None) -> float:
    """``wallguard process SEQUENCE --out OUT`` with a reader decoding as asked; returns
    the wall-clock seconds of the whole command."""
    from datasets.tum import TumSequence
    from wallguard.cli import build_parser
    from wallguard.commands.process import process

    argv = ["process", str(sequence), "--out", str(out), "--overwrite"]
    if limit is not None:
        argv += ["--limit", str(limit)]
    args = build_parser().parse_args(argv)
    reader = TumSequence(sequence, decode_threads=decode_threads)
    started = time.perf_counter()
    process(args, reader)
    return time.perf_counter() - started


def run(args: argparse.Namespace) -> int:
    from datasets.tum import TumSequence, default_decode_threads
    from interfaces.validation import check_integer
    from wallguard.outputs import OutputError

    sequence = Path(args.sequence)
    if not (sequence / "depth.txt").is_file():
        message = (
            f"{sequence}: not a rendered depth sequence (no depth.txt); make the demo's "
            "with `wallguard demo`, or render one with `wallguard render SCENE --out DIR`"
        )
        raise OutputError(message)
    repeat = check_integer("--repeat", args.repeat, low=1, high=100, error=OutputError)
    if args.limit is not None:
        check_integer("--limit (frames)", args.limit, low=2, error=OutputError)
    threads = default_decode_threads() if args.decode_threads is None else args.decode_threads
    check_integer("--decode-threads", threads, low=1, high=64, error=OutputError)
    n_frames = len(TumSequence(sequence, decode_threads=0))
    load_before = os.getloadavg()[0]
    runs: dict[str, list[dict[str, Any]]] = {"sequential": [], "overlapped": []}
    same = True
    with tempfile.TemporaryDirectory(prefix="wallguard-bench-process-") as tmp:
        for k in range(repeat):
            order = [("sequential", 0), ("overlapped", threads)]
            if k % 2:
                order.reverse()
            for name, decode in order:
                print(
                    f"run {k + 1}/{repeat}: {name} (decode threads {decode}) ...", file=sys.stderr
                )
                out = Path(tmp) / name
                wall = process_once(sequence, out, decode, args.limit)
                figures = throughput(out)
                figures["wall_s"] = wall
                runs[name].append(figures)
            for file in COMPARED:
                a = (Path(tmp) / "sequential" / file).read_bytes()
                b = (Path(tmp) / "overlapped" / file).read_bytes()
                same &= a == b
    load_after = os.getloadavg()[0]

    def best(name: str) -> dict[str, Any]:
        return max(runs[name], key=lambda r: r["frames_per_s"])

    seq, ovl = best("sequential"), best("overlapped")
    doc = {
        "benchmark": "process",
        "sequence": str(sequence),
        "sequence_frames": n_frames,
        "decode_threads": threads,
        "sequential": seq,
        "overlapped": ovl,
        "runs": runs,
        "speedup": ovl["frames_per_s"] / seq["frames_per_s"],
        "same_outputs": bool(same),
        "compared": list(COMPARED),
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average_1min_before_after": [load_before, load_after],
        },
        "note": "the best of --repeat runs each; wall-clock on a shared machine",
    }
    print(f"wallguard process on {sequence} ({seq['frames']} frames)")
    print(f"  {'':<34}{'frames/s':>10}{'ms/frame':>10}{'perception p50':>16}")
    for label, r in (("sequential decoding", seq), (f"overlapped ({threads} threads)", ovl)):
        print(
            f"  {label:<34}{r['frames_per_s']:>10.1f}{r['ms_per_frame']:>10.2f}"
            f"{r['perception_p50_ms']:>14.2f}ms"
        )
    print(
        f"  speed-up {doc['speedup']:.2f}x; outputs byte for byte the same: {'yes' if same else 'NO'}"
    )
    print(
        f"load average (1 min) {load_before:.2f} before, {load_after:.2f} after, on "
        f"{os.cpu_count()} CPUs",
        file=sys.stderr,
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.json, doc)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0 if same else 1
