"""``wallguard process``: a rendered corridor sequence offline, against the ground truth;
atomic outputs, --resume, and the rerun recording of a resumed run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from datasets.geometry import nearest_point_xy
from datasets.sensor_models import SensorPreset, load_preset
from datasets.synthetic import write_sequence
from interfaces.scene import BoxObstacle, RobotSpec, Scene
from interfaces.state import RobotState
from wallguard import outputs as out_files
from wallguard import rerun_log
from wallguard.cli import main
from wallguard.runtime.frame_sources import scaled_sensor
from wallguard.runtime.loop import base_to_world

#: A corridor 1.8 m wide with a crate in it, 0.4 m square, slightly off the centre line.
CORRIDOR = Scene(
    robot=RobotSpec(mode="goal", goal=(3.0, 0.0), speed=0.3, max_speed=0.5),
    obstacles=(
        BoxObstacle((2.0, 0.95), (6.0, 0.1), height=1.0, name="wall_left"),
        BoxObstacle((2.0, -0.95), (6.0, 0.1), height=1.0, name="wall_right"),
        BoxObstacle((3.0, 0.1), (0.4, 0.4), height=0.6, name="crate"),
    ),
    name="corridor_crate",
)
FRAMES = 91


@pytest.fixture(scope="module")
def one_thread(tmp_path_factory) -> Path:
    """Perception parameters with one thread for the compiled passes (predictable on a
    shared 2-core machine)."""
    path = tmp_path_factory.mktemp("params") / "perception.toml"
    path.write_text("threads = 1\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def corridor(tmp_path_factory, one_thread):
    """A RealSense-D435-like sequence at 160x120, 15 fps: the robot drives down the
    corridor at 0.3 m/s and stops 0.35 m short of the crate (its centre 0.52 m away)."""
    root = tmp_path_factory.mktemp("corridor")
    preset = load_preset("realsense-d435")
    preset = SensorPreset(scaled_sensor(preset.sensor, 160, 120), preset.noise)
    trajectory = [
        RobotState(t=k / 15, x=0.5 + 1.95 * k / (FRAMES - 1), y=0.0, theta=0.0, vx=0.3, vy=0.0)
        for k in range(FRAMES)
    ]
    sequence = write_sequence(root / "seq", CORRIDOR, preset, trajectory, seed=1)
    runs = {}
    for mode in ("pipeline", "truth"):
        target = root / f"out-{mode}"
        argv = [
            "process",
            str(sequence),
            "--out",
            str(target),
            "--perception",
            mode,
            "--params",
            "paper-exp1",
            "--perception-params",
            str(one_thread),
        ]
        if mode == "pipeline":
            argv += ["--rerun", str(root / "run.rrd")]
        assert main(argv) == 0
        runs[mode] = target
    return sequence, runs, root


def interrupted_at(monkeypatch, n_frames: int, argv: list[str]) -> int:
    """Run the CLI with a Ctrl-C arriving as frame ``n_frames`` is written; its exit status."""
    real_write = out_files.RunOutputs.write
    calls = {"n": 0}

    def write_then_interrupt(self, tick):
        calls["n"] += 1
        if calls["n"] == n_frames:
            raise KeyboardInterrupt
        real_write(self, tick)

    monkeypatch.setattr(out_files.RunOutputs, "write", write_then_interrupt)
    try:
        return main(argv)
    finally:
        monkeypatch.setattr(out_files.RunOutputs, "write", real_write)


def test_processing_writes_the_four_files_with_one_row_per_frame(corridor):
    _, runs, _ = corridor
    folder = runs["pipeline"]
    assert sorted(p.name for p in folder.iterdir()) == [
        "commands.csv",
        "latency.csv",
        "obstacles.jsonl",
        "summary.json",
    ]
    commands = out_files.read_csv(folder / "commands.csv")
    lat = out_files.read_csv(folder / "latency.csv")
    records = out_files.read_obstacles(folder / "obstacles.jsonl")
    assert len(commands["frame"]) == len(lat["frame"]) == len(records) == FRAMES
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["frames"] == FRAMES
    assert summary["robot_poses"] == "recorded"
    assert summary["nominal"] == "recorded"
    assert summary["latency_ms"]["perception_to_force"]["p50"] > 0


def test_the_crate_is_found_where_the_ground_truth_puts_it(corridor):
    _, runs, _ = corridor
    perceived = out_files.read_obstacles(runs["pipeline"] / "obstacles.jsonl")
    truth = out_files.read_obstacles(runs["truth"] / "obstacles.jsonl")
    errors = []
    for seen, exact in zip(perceived[3:], truth[3:]):  # tracks confirm after 3 frames
        for obstacle in exact["obstacles"]:  # the ground truth the camera sees
            candidates = np.array([o["nearest"] for o in seen["obstacles"]]).reshape(-1, 2)
            assert len(candidates), (
                f"frame {seen['frame']}: nothing perceived, truth has {obstacle['id']}"
            )
            errors.append(float(np.hypot(*(candidates - obstacle["nearest"]).T).min()))
    assert len(errors) > 60
    # within two 5 cm voxels of the exact nearest point, in nearly every frame
    assert np.percentile(errors, 95) <= 0.1
    assert np.median(errors) <= 0.05


def test_every_perceived_obstacle_lies_on_a_scene_obstacle(corridor):
    _, runs, _ = corridor
    for record in out_files.read_obstacles(runs["pipeline"] / "obstacles.jsonl"):
        pose = tuple(record["pose"])
        for o in record["obstacles"]:
            world = base_to_world(pose, o["nearest"])[0]
            gap = min(
                float(np.hypot(*(nearest_point_xy(s, world) - world))) for s in CORRIDOR.obstacles
            )
            assert gap <= 0.1, (
                f"frame {record['frame']}: obstacle {o['id']} {gap:.3f} m from any surface"
            )


def test_forces_and_corrected_velocities_agree_with_the_oracle(corridor):
    _, runs, _ = corridor
    ours = out_files.read_csv(runs["pipeline"] / "commands.csv")
    oracle = out_files.read_csv(runs["truth"] / "commands.csv")
    peak = float(np.abs(oracle["fx"]).max())
    assert peak > 0.3  # the crate pushes
    for column in ("fx", "fy"):
        assert np.abs(ours[column] - oracle[column]).max() <= 0.1 * peak + 0.02
    assert np.abs(ours["speed"] - oracle["speed"]).max() <= 0.02
    # the force acts in the same frames
    assert np.array_equal(ours["force"] > 0.05 * peak, oracle["force"] > 0.05 * peak)


def test_the_rerun_recording_holds_every_frame(corridor):
    _, _, root = corridor
    tables = rerun_log.read_back(root / "run.rrd")
    frames = [f for f in tables["/plots/force/x"].column("frame").to_pylist() if f is not None]
    assert frames == list(range(FRAMES))
    assert "/world/robot/camera/depth" in tables
    assert "/world/robot/points" in tables


def test_an_existing_complete_run_is_not_overwritten_without_asking(corridor, capsys):
    sequence, runs, _ = corridor
    before = (runs["truth"] / "commands.csv").read_bytes()
    assert (
        main(["process", str(sequence), "--out", str(runs["truth"]), "--perception", "truth"]) == 2
    )
    assert "already holds a complete run" in capsys.readouterr().err
    assert (runs["truth"] / "commands.csv").read_bytes() == before


def test_an_interrupted_run_leaves_nothing_that_looks_complete_and_resume_finishes_it(
    corridor, one_thread, tmp_path, monkeypatch
):
    sequence, runs, _ = corridor
    target = tmp_path / "out"
    argv = [
        "process",
        str(sequence),
        "--out",
        str(target),
        "--params",
        "paper-exp1",
        "--checkpoint-every",
        "10",
        "--rerun",
        str(tmp_path / "resumed.rrd"),
        "--perception-params",
        str(one_thread),
    ]
    # Ctrl-C between checkpoints (after frame 40); 130 is the CLI's exit status after Ctrl-C
    assert interrupted_at(monkeypatch, 47, argv) == 130
    assert [p.name for p in target.iterdir()] == [out_files.PARTIAL]  # nothing final
    assert not (tmp_path / "resumed.rrd").exists()
    # a plain rerun refuses to clobber the interrupted run
    assert main(argv) == 2
    assert main([*argv, "--resume"]) == 0
    summary = json.loads((target / "summary.json").read_text())
    assert summary["sessions"] == 2
    # the resumed run is the uninterrupted one, frame for frame
    reference = runs["pipeline"]
    assert (target / "obstacles.jsonl").read_text() == (reference / "obstacles.jsonl").read_text()
    ours = out_files.read_csv(target / "commands.csv")
    theirs = out_files.read_csv(reference / "commands.csv")
    for column in ("frame", "x", "fx", "fy", "vx", "vy", "left", "right"):
        assert np.array_equal(ours[column], theirs[column]), column
    assert len(out_files.read_csv(target / "latency.csv")["frame"]) == FRAMES
    # and its rerun recording has every frame exactly once, in one recording
    tables = rerun_log.read_back(tmp_path / "resumed.rrd")
    frames = [f for f in tables["/plots/force/x"].column("frame").to_pylist() if f is not None]
    assert frames == list(range(FRAMES))


def test_resume_with_different_settings_is_refused_naming_them(
    corridor, tmp_path, monkeypatch, capsys
):
    sequence, _, _ = corridor
    target = tmp_path / "out"
    argv = ["process", str(sequence), "--out", str(target), "--checkpoint-every", "10"]
    assert interrupted_at(monkeypatch, 25, argv) == 130
    assert (
        main(["process", str(sequence), "--out", str(target), "--resume", "--params", "paper-exp1"])
        == 2
    )
    assert "params" in capsys.readouterr().err


def test_a_corrupt_checkpoint_is_reported_naming_the_file(corridor, tmp_path, monkeypatch, capsys):
    sequence, _, _ = corridor
    target = tmp_path / "out"
    argv = ["process", str(sequence), "--out", str(target), "--checkpoint-every", "10"]
    assert interrupted_at(monkeypatch, 25, argv) == 130
    (target / out_files.PARTIAL / "checkpoint.pkl").write_bytes(b"\x80\x04garbage")
    assert main(["process", str(sequence), "--out", str(target), "--resume"]) == 2
    assert "checkpoint.pkl" in capsys.readouterr().err


def test_a_missing_source_is_a_clear_error(tmp_path, capsys):
    assert main(["process", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_decoding_ahead_in_threads_gives_byte_for_byte_the_same_outputs(corridor, tmp_path):
    from datasets.tum import TumSequence
    from wallguard.cli import build_parser
    from wallguard.commands.process import process

    sequence, runs, _ = corridor
    made = {}
    for threads in (0, 3):
        out = tmp_path / f"decode-{threads}"
        argv = ["process", str(sequence), "--out", str(out), "--params", "paper-exp1"]
        args = build_parser().parse_args(argv)
        summary, _ = process(args, TumSequence(sequence, decode_threads=threads))
        assert summary["frames"] == FRAMES
        made[threads] = out
    for name in ("obstacles.jsonl", "commands.csv"):
        assert (made[0] / name).read_bytes() == (made[3] / name).read_bytes(), name
        # and the same as the command's own run, with the reader's default threads
        assert (made[3] / name).read_bytes() == (runs["pipeline"] / name).read_bytes(), name


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_overwrite_killed_before_the_swap_leaves_the_old_run_whole_and_the_next_run_replaces_it(
    corridor, tmp_path, monkeypatch
):
    import shutil

    sequence, runs, _ = corridor
    target = tmp_path / "out"
    shutil.copytree(runs["truth"], target)
    (target / "notes.txt").write_text("the operator's notes\n")
    old = _snapshot(target)
    argv = ["process", str(sequence), "--out", str(target), "--perception", "truth"]
    argv += ["--params", "paper-exp2", "--overwrite"]  # the first run had paper-exp1

    def killed(staged, out):
        raise KeyboardInterrupt  # the process dies with the new folder staged beside

    monkeypatch.setattr(out_files, "swap_folders", killed)
    assert main(argv) == 130
    monkeypatch.undo()
    # a reader still sees the old run, every file of it, and nothing of the new one
    assert {k: v for k, v in _snapshot(target).items()} == old
    assert out_files.staged_path(target).is_dir()
    assert main(argv) == 0
    new = _snapshot(target)
    assert set(new) == set(old)
    assert new["notes.txt"] == old["notes.txt"]  # what else the folder held is kept
    assert new["commands.csv"] != old["commands.csv"]  # paper-exp2 now, exp1 before
    assert json.loads(new["summary.json"])["params"] == "paper-exp2"
    assert not out_files.staged_path(target).exists()
    assert not (target / out_files.PARTIAL).exists()


@pytest.mark.parametrize("how", ["exchange", "two renames", "killed between the renames"])
def test_a_folder_swap_shows_the_old_or_the_new_folder_and_a_half_done_one_is_finished(
    tmp_path, monkeypatch, how
):
    out = tmp_path / "run"
    out.mkdir()
    for name in (*out_files.FILES, out_files.SUMMARY):
        (out / name).write_text(f"old {name}\n")
    (out / "extra").mkdir()
    (out / "extra" / "plot.png").write_bytes(b"png")
    partial = out / out_files.PARTIAL
    partial.mkdir()
    for name in (*out_files.FILES, out_files.SUMMARY):
        (partial / name).write_text(f"new {name}\n")
    if how != "exchange":
        monkeypatch.setattr(out_files, "exchange_paths", lambda a, b: False)
    staged = out_files.stage_folder(out, [partial / n for n in (*out_files.FILES, "summary.json")])
    assert (out / "summary.json").read_text() == "old summary.json\n"  # untouched so far
    if how == "killed between the renames":
        out.rename(out_files.retired_path(out))  # where a kill leaves the fallback
        out_files.recover_swap(out)  # what the next run does first
    else:
        out_files.swap_folders(staged, out)
    for name in (*out_files.FILES, out_files.SUMMARY):
        assert (out / name).read_text() == f"new {name}\n"
    assert (out / "extra" / "plot.png").read_bytes() == b"png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing left beside
    assert not (out / out_files.PARTIAL).exists()


def test_the_atomic_exchange_is_available_here_or_the_two_renames_are_used(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    if out_files.exchange_paths(a, b):
        assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"
    else:  # the system has no renameat2: nothing moved
        assert (a / "x").read_text() == "a" and (b / "x").read_text() == "b"


def test_the_run_steps_alone_bad_options_and_the_frames_left_to_do(tmp_path):
    from wallguard.cli import build_parser
    from wallguard.commands.process import Prepared, check_options, frames_to_do
    from wallguard.outputs import OutputError

    parse = build_parser().parse_args
    with pytest.raises(OutputError, match="--limit"):
        check_options(parse(["process", "seq", "--out", str(tmp_path), "--limit", "0"]))
    with pytest.raises(OutputError, match="--checkpoint-every"):
        check_options(parse(["process", "seq", "--out", str(tmp_path), "--checkpoint-every", "-1"]))
    # a recording of 10 frames, 5 done by an earlier session, at most 8 in all: 3 to do
    recording = list(range(10))
    prepared = Prepared(None, "id", None, None, recording, 0, iter(recording[1:]), "seq")
    args = parse(["process", "seq", "--out", str(tmp_path), "--limit", "8"])
    stream, total = frames_to_do(args, prepared, done=5)
    assert (list(stream), total) == ([5, 6, 7], 8)
