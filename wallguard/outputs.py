"""The output files of ``wallguard process`` (and ``wallguard live --out``), written so that
an interrupted run never leaves files that look complete, and ``--resume`` continues.

Layout of ``OUT/`` while a run is in progress::

    OUT/.partial/run.json          what is being processed (source, parameters, options)
    OUT/.partial/obstacles.jsonl   one JSON line per frame so far
    OUT/.partial/commands.csv      one row per frame so far
    OUT/.partial/latency.csv       one row per frame so far
    OUT/.partial/checkpoint.pkl    the loop's state after frame N and the three files'
                                   sizes at that point (written atomically)
    OUT/.partial/rerun-K.rrd       the rerun recording of session K (with --rerun)

On completion ``summary.json`` is written into ``.partial`` (its presence in ``OUT``
means "complete", and it says so: ``"complete": true``), and the whole folder is replaced
at once: the new ``OUT`` is assembled beside it as ``.OUT.new/`` (hard links to the
finished files, and to whatever else ``OUT`` held besides an earlier run's files), then
swapped with ``OUT`` in one atomic exchange of the two names (Linux ``renameat2``
``RENAME_EXCHANGE``; elsewhere two renames, ``OUT`` -> ``.OUT.old`` and ``.OUT.new`` ->
``OUT``), and the old folder removed. A reader sees the old run or the new one, never a
mix. A swap killed half-way is finished (or its leftovers removed) the next time ``OUT``
is opened (:func:`recover_swap`). ``--resume`` truncates the three files to the
checkpoint's sizes, restores the loop's state and skips the frames already done.

File formats (SI units; frames: ``world`` is the odometry frame, ``base`` the robot's):

``obstacles.jsonl``: ``{"frame", "timestamp", "pose": [x, y, theta], "obstacles": [{"id",
"nearest": [x, y] (base), "nearest_world": [x, y], "centroid": [x, y, z] (base), "extent":
[dx, dy, dz], "height", "n_points", "velocity": [vx, vy] (base), "velocity_world",
"distance" (|nearest|, m), "layer" (0 = outermost wall, -1 outside), "remembered" (out of the
sensor's view, reported from perception's memory)}], "detections": [...]}``:
``obstacles`` are the confirmed tracks the model used; ``detections`` (perception runs
only) this frame's clusters before tracking, in the same form as ``Obstacle.to_json``.

``commands.csv``: :data:`COMMAND_COLUMNS` (+ ``f<i>_x, f<i>_y`` per layer): the pose, the
nominal and corrected velocities (world, m/s), the force F_o (world, N), the wheel
speeds written (m/s), whether the speed limit cut in, and the loop state.

``latency.csv``: :data:`wallguard.runtime.stamps.CSV_COLUMNS`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import pickle
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from interfaces.errors import WallGuardError
from wallguard.files import write_atomic
from wallguard.runtime import stamps as latency
from wallguard.runtime.loop import Tick

PARTIAL = ".partial"
FILES = ("obstacles.jsonl", "commands.csv", "latency.csv")
SUMMARY = "summary.json"

COMMAND_COLUMNS: tuple[str, ...] = (
    "frame",
    "timestamp",
    "t",
    "dt",
    "x",
    "y",
    "theta",
    "nominal_vx",
    "nominal_vy",
    "vx",
    "vy",
    "speed",
    "fx",
    "fy",
    "force",
    "left",
    "right",
    "saturated",
    "n_obstacles",
    "nearest_m",
    "state",
    "model_vx",
    "model_vy",
    "emergency",
)


class OutputError(WallGuardError):
    """The output directory cannot be written or resumed."""


def _fmt(value: float) -> str:
    return f"{value:.6g}" if math.isfinite(value) else ("nan" if math.isnan(value) else str(value))


def obstacle_record(tick: Tick) -> dict[str, Any]:
    """The ``obstacles.jsonl`` line of a tick."""
    obstacles = []
    for k, o in enumerate(tick.obstacles):
        entry = o.to_json()
        entry["nearest_world"] = [float(v) for v in tick.obstacles_world[k]]
        entry["velocity_world"] = [float(v) for v in tick.velocities_world[k]]
        entry["distance"] = float(math.hypot(*o.nearest))
        entry["layer"] = int(tick.layers[k]) if k < len(tick.layers) else -1
        entry["remembered"] = o.id in tick.perceived.remembered
        obstacles.append(entry)
    record: dict[str, Any] = {
        "frame": tick.index,
        "timestamp": tick.timestamp,
        "pose": [float(v) for v in tick.pose],
        "obstacles": obstacles,
    }
    detections = getattr(tick.perceived.raw, "detections", None)
    if detections is not None:
        record["detections"] = [d.to_json() for d in detections]
    return record


def command_columns(n_layers: int) -> tuple[str, ...]:
    """``commands.csv`` header for a model of ``n_layers`` layers."""
    per_layer = tuple(f"f{i + 1}_{axis}" for i in range(n_layers) for axis in ("x", "y"))
    return COMMAND_COLUMNS + per_layer


def command_row(tick: Tick) -> list[str]:
    """The ``commands.csv`` row of a tick."""
    distances = [math.hypot(*o.nearest) for o in tick.obstacles]
    nearest = min(distances) if distances else math.inf
    # the model's velocity before the safety layer (the same as vx, vy without one)
    model = tick.model_velocity if tick.model_velocity is not None else tick.velocity
    values = [
        str(tick.index),
        f"{tick.timestamp:.6f}",
        f"{tick.t:.6f}",
        f"{tick.dt:.6f}",
        *(_fmt(v) for v in tick.pose),
        _fmt(float(tick.nominal[0])),
        _fmt(float(tick.nominal[1])),
        _fmt(float(tick.velocity[0])),
        _fmt(float(tick.velocity[1])),
        _fmt(tick.speed),
        _fmt(float(tick.force[0])),
        _fmt(float(tick.force[1])),
        _fmt(float(np.hypot(*tick.force))),
        _fmt(tick.wheels[0]),
        _fmt(tick.wheels[1]),
        "1" if tick.saturated else "0",
        str(len(tick.obstacles)),
        _fmt(nearest),
        tick.state,
        _fmt(float(model[0])),
        _fmt(float(model[1])),
        "1" if tick.emergency else "0",
    ]
    values += [_fmt(float(v)) for v in tick.layer_forces.reshape(-1)]
    return values


def _line(row: list[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(row)
    return buffer.getvalue()


@dataclass(frozen=True, slots=True)
class Checkpoint:
    """The resumable state after ``frames`` frames (see the module docstring)."""

    frames: int
    sizes: dict[str, int]
    loop_state: bytes
    sessions: int
    rerun_sizes: dict[str, int]


class RunOutputs:
    """Writes one run's files into ``out_dir/.partial`` and publishes them on :meth:`finish`.

    Args:
        out_dir: the output directory (created).
        identity: what is processed (source, parameters, options); a resume must match.
        n_layers: layers of the model (the per-layer force columns).
        resume: continue an interrupted run instead of starting one.
        overwrite: replace a complete run already in ``out_dir``.
    """

    def __init__(
        self,
        out_dir: str | Path,
        identity: dict[str, Any],
        n_layers: int,
        *,
        resume: bool = False,
        overwrite: bool = False,
    ) -> None:
        self.out = Path(out_dir)
        self.partial = self.out / PARTIAL
        self.identity = identity
        self.n_layers = n_layers
        self.checkpoint: Checkpoint | None = None
        self.origin: float | None = None
        recover_swap(self.out)
        if self.out.exists() and not self.out.is_dir():
            message = f"--out {str(self.out)!r} exists and is not a directory"
            raise OutputError(message)
        complete = (self.out / SUMMARY).exists()
        if resume:
            if complete and not self.partial.exists():
                message = f"{self.out}: the run is already complete (summary.json exists); nothing to resume"
                raise OutputError(message)
            self._open_resume()
        else:
            if complete and not overwrite:
                message = (
                    f"{self.out} already holds a complete run (summary.json); "
                    "use --overwrite to replace it, or another --out"
                )
                raise OutputError(message)
            if self.partial.exists():
                if not overwrite:
                    message = (
                        f"{self.out} holds an interrupted run ({PARTIAL}/): continue it with "
                        "--resume, or start over with --overwrite"
                    )
                    raise OutputError(message)
                shutil.rmtree(self.partial)
            self._open_new()

    # -- opening -------------------------------------------------------------------------

    def _open_new(self) -> None:
        self.partial.mkdir(parents=True, exist_ok=True)
        write_atomic(
            self.partial / "run.json", (json.dumps(self.identity, indent=2) + "\n").encode()
        )
        self._handles = {
            name: (self.partial / name).open("w", encoding="utf-8", newline="") for name in FILES
        }
        self._handles["commands.csv"].write(_line(list(command_columns(self.n_layers))))
        self._handles["latency.csv"].write(_line(list(latency.CSV_COLUMNS)))
        self.sessions = 1

    def _open_resume(self) -> None:
        run_file = self.partial / "run.json"
        if not run_file.exists():
            # nothing was started here: --resume starts the run (as ``wget -c`` would)
            self._open_new()
            return
        try:
            identity = json.loads(run_file.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            message = f"{run_file}: not valid JSON ({exc}); start over with --overwrite"
            raise OutputError(message) from exc
        different = sorted(
            k for k in set(identity) | set(self.identity) if identity.get(k) != self.identity.get(k)
        )
        if different:
            details = ", ".join(
                f"{k}: {identity.get(k)!r} then, {self.identity.get(k)!r} now" for k in different
            )
            message = f"{self.out}: --resume with different settings ({details}); start over with --overwrite"
            raise OutputError(message)
        cp_file = self.partial / "checkpoint.pkl"
        checkpoint: Checkpoint | None = None
        if cp_file.exists():
            try:
                checkpoint = pickle.loads(cp_file.read_bytes())
            except Exception as exc:
                message = f"{cp_file}: unreadable checkpoint ({exc}); start over with --overwrite"
                raise OutputError(message) from exc
            if not isinstance(checkpoint, Checkpoint):
                message = f"{cp_file}: not a WallGuard checkpoint; start over with --overwrite"
                raise OutputError(message)
        if checkpoint is None:
            # interrupted before the first checkpoint: start over inside .partial
            shutil.rmtree(self.partial)
            self._open_new()
            return
        for name in FILES:
            path = self.partial / name
            size = checkpoint.sizes[name]
            if not path.exists() or path.stat().st_size < size:
                message = f"{path}: shorter than its checkpoint ({size} bytes); start over with --overwrite"
                raise OutputError(message)
            os.truncate(path, size)
        for name, size in checkpoint.rerun_sizes.items():
            path = self.partial / name
            if path.exists() and path.stat().st_size >= size:
                os.truncate(path, size)
        self._handles = {
            name: (self.partial / name).open("a", encoding="utf-8", newline="") for name in FILES
        }
        self.checkpoint = checkpoint
        self.sessions = checkpoint.sessions + 1

    # -- writing -------------------------------------------------------------------------

    @property
    def frames_done(self) -> int:
        """Frames already written by earlier sessions (0 for a new run)."""
        return self.checkpoint.frames if self.checkpoint is not None else 0

    def rerun_part(self) -> Path:
        """This session's rerun part file."""
        return self.partial / f"rerun-{self.sessions}.rrd"

    def write(self, tick: Tick) -> None:
        """Append one tick to the three files (a loop sink)."""
        if self.origin is None:
            self.origin = tick.times.arrival
        self._handles["obstacles.jsonl"].write(
            json.dumps(obstacle_record(tick), allow_nan=True) + "\n"
        )
        self._handles["commands.csv"].write(_line(command_row(tick)))
        self._handles["latency.csv"].write(_line(latency.csv_row(tick.times, self.origin)))

    def save_checkpoint(self, frames: int, loop_state: dict[str, Any], rerun: Any = None) -> None:
        """Make the first ``frames`` frames durable, with the loop's state to continue from."""
        sizes = {}
        for name, handle in self._handles.items():
            handle.flush()
            os.fsync(handle.fileno())
            sizes[name] = handle.tell()
        rerun_sizes = dict(self.checkpoint.rerun_sizes) if self.checkpoint is not None else {}
        if rerun is not None:
            rerun.flush()
            part = self.rerun_part()
            if part.exists():
                rerun_sizes[part.name] = part.stat().st_size
        checkpoint = Checkpoint(
            frames=frames,
            sizes=sizes,
            loop_state=pickle.dumps(loop_state),
            sessions=self.sessions,
            rerun_sizes=rerun_sizes,
        )
        write_atomic(self.partial / "checkpoint.pkl", pickle.dumps(checkpoint))
        self.checkpoint = checkpoint

    def loop_state(self) -> dict[str, Any] | None:
        """The loop state to restore (None for a new run)."""
        return pickle.loads(self.checkpoint.loop_state) if self.checkpoint is not None else None

    def close(self) -> None:
        for handle in self._handles.values():
            if not handle.closed:
                handle.flush()
                handle.close()

    def rerun_parts(self) -> list[Path]:
        """The rerun part files of all sessions, in order."""
        parts = sorted(self.partial.glob("rerun-*.rrd"), key=lambda p: int(p.stem.split("-")[1]))
        return [p for p in parts if p.stat().st_size > 0]

    def finish(
        self,
        summary: dict[str, Any],
        rerun_target: Path | None = None,
        recording_id: str | None = None,
    ) -> dict[str, Path]:
        """Publish the files (see the module docstring); returns their final paths."""
        self.close()
        if rerun_target is not None:
            merge_rerun_parts(self.rerun_parts(), rerun_target, recording_id)
        summary = {"complete": True, **summary}
        write_atomic(
            self.partial / SUMMARY, (json.dumps(summary, indent=2, allow_nan=True) + "\n").encode()
        )
        staged = stage_folder(self.out, [self.partial / name for name in (*FILES, SUMMARY)])
        swap_folders(staged, self.out)
        return {name: self.out / name for name in (*FILES, SUMMARY)}


# -- replacing an output folder at once ---------------------------------------------------


def staged_path(out: Path) -> Path:
    """Where the new ``out`` is assembled: ``.NAME.new`` beside it."""
    return out.parent / f".{out.name}.new"


def retired_path(out: Path) -> Path:
    """Where the old ``out`` goes in a two-rename swap: ``.NAME.old`` beside it."""
    return out.parent / f".{out.name}.old"


def stage_folder(out: Path, files: list[Path]) -> Path:
    """Assemble the new ``out`` beside it (:func:`staged_path`): hard links to ``files``
    and to every entry of ``out`` that is neither an earlier run's file nor ``.partial``
    (folders linked file by file). Nothing in ``out`` changes."""
    staged = staged_path(out)
    if staged.exists():
        shutil.rmtree(staged)
    staged.mkdir()
    replaced = {PARTIAL, *FILES, SUMMARY}
    for entry in sorted(out.iterdir()):
        if entry.name in replaced:
            continue
        target = staged / entry.name
        if entry.is_dir() and not entry.is_symlink():
            shutil.copytree(entry, target, symlinks=True, copy_function=os.link)
        else:
            os.link(entry, target, follow_symlinks=False)
    for file in files:
        os.link(file, staged / file.name)
    _fsync_dir(staged)
    return staged


def swap_folders(staged: Path, out: Path) -> None:
    """Put the assembled folder ``staged`` in place of ``out`` and remove the old one:
    one atomic exchange of the two names where the system has it, else ``out`` ->
    :func:`retired_path` and ``staged`` -> ``out`` (in between, ``out`` is absent, never
    mixed; :func:`recover_swap` completes it)."""
    if exchange_paths(staged, out):
        shutil.rmtree(staged)  # it is the old folder now
    else:
        retired = retired_path(out)
        if retired.exists():
            shutil.rmtree(retired)
        out.rename(retired)
        staged.rename(out)
        shutil.rmtree(retired)
    _fsync_dir(out.parent)


def recover_swap(out: Path) -> None:
    """Finish a folder swap killed between its two renames (``out`` absent, the new
    folder complete beside it), and remove what a killed swap left beside ``out``."""
    staged, retired = staged_path(out), retired_path(out)
    if not out.exists() and staged.is_dir() and retired.is_dir():
        staged.rename(out)
    for leftover in (staged, retired):
        if leftover.exists():
            shutil.rmtree(leftover)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def exchange_paths(a: Path, b: Path) -> bool:
    """Exchange two existing paths in one atomic step (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``); False where the system or file system cannot."""
    import ctypes
    import errno
    import sys

    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    result = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, f"cannot exchange {a} and {b}: {os.strerror(code)}")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def merge_rerun_parts(parts: list[Path], target: Path, recording_id: str | None) -> None:
    """Write the parts' chunks, in order, into one ``.rrd`` at ``target`` (atomically)."""
    from rerun.chunk import RrdReader

    from wallguard import rerun_log

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    rec = rerun_log.to_file(tmp, recording_id)
    for part in parts:
        with warnings.catch_warnings():
            # a part cut at a checkpoint has no footer; its chunks stream all the same
            warnings.filterwarnings("ignore", message=".*no footer.*")
            rec.send_chunks(RrdReader(str(part)).stream())
    rec.flush()
    rec.disconnect()
    tmp.replace(target)


# -- reading the files back (summaries, tests) ------------------------------------------


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A ``commands.csv`` or ``latency.csv`` as columns: numbers as float64 arrays, the
    rest (``state``) as string arrays."""
    p = Path(path)
    with p.open(encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        try:
            header = next(reader)
        except StopIteration:
            message = f"{p}: empty file (expected a header line)"
            raise OutputError(message) from None
        rows = list(reader)
    columns: dict[str, np.ndarray] = {}
    for k, name in enumerate(header):
        values = [row[k] for row in rows]
        try:
            columns[name] = np.array([float(v) for v in values], dtype=np.float64)
        except ValueError:
            columns[name] = np.array(values, dtype=str)
    return columns


def read_obstacles(path: str | Path) -> list[dict[str, Any]]:
    """``obstacles.jsonl`` as a list of per-frame records."""
    p = Path(path)
    out = []
    with p.open(encoding="utf-8") as handle:
        for number, line in enumerate(handle, start=1):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                message = f"{p}, line {number}: not valid JSON ({exc})"
                raise OutputError(message) from exc
    return out


def summarise_files(directory: str | Path, n_layers: int) -> dict[str, Any]:
    """Figures of a run computed from its (partial or final) files."""
    d = Path(directory)
    commands = read_csv(d / "commands.csv")
    lat = read_csv(d / "latency.csv")
    n = len(commands["frame"])
    out: dict[str, Any] = {"frames": n}
    if n == 0:
        return out
    force = commands["force"]
    speed = commands["speed"]
    nearest = commands["nearest_m"]
    finite = nearest[np.isfinite(nearest)]
    out.update(
        {
            "duration_s": float(commands["t"][-1] - commands["t"][0]),
            "frames_with_obstacles": int((commands["n_obstacles"] > 0).sum()),
            "max_obstacles_per_frame": int(commands["n_obstacles"].max()),
            "min_obstacle_distance_m": float(finite.min()) if finite.size else None,
            "max_force_n": float(force.max()),
            "mean_force_n": float(force.mean()),
            "frames_with_force": int((force > 0).sum()),
            "max_speed_mps": float(speed.max()),
            "mean_speed_mps": float(speed.mean()),
            "saturated_frames": int(commands["saturated"].sum()),
            "emergency_frames": int(commands["emergency"].sum()),
            "latency_ms": {
                name: latency.percentiles(lat[f"{name}_ms"]) for name in latency.DURATIONS
            },
        }
    )
    # comfort, emergencies and intent, as every run's summary has them
    from avoidance.safety import safety_summary

    t = commands["t"]
    keep = np.concatenate([[True], np.diff(t) > 0])  # repeated stamps left out
    out.update(
        safety_summary(
            t[keep],
            np.column_stack([commands["nominal_vx"], commands["nominal_vy"]])[keep],
            np.column_stack([commands["vx"], commands["vy"]])[keep],
            commands["emergency"][keep] > 0,
        )
    )
    return out


__all__ = [
    "COMMAND_COLUMNS",
    "FILES",
    "PARTIAL",
    "SUMMARY",
    "Checkpoint",
    "OutputError",
    "RunOutputs",
    "command_columns",
    "command_row",
    "exchange_paths",
    "merge_rerun_parts",
    "obstacle_record",
    "read_csv",
    "read_obstacles",
    "recover_swap",
    "retired_path",
    "stage_folder",
    "staged_path",
    "summarise_files",
    "swap_folders",
]
