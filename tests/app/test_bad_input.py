"""Bad input tried as an adversarial user would: every case is a one-line error naming the
option, file or field (exit status 2) before any work starts, never a traceback, a
run that does not end, or a lost output."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wallguard.cli import EXIT_BROKEN_PIPE, _input_checker, main

TINY_SCENE = """
name = "tiny"
duration = 0.5
dt = 0.05
[robot]
speed = 0.3
goal = [2.0, 0.0]
[[obstacles]]
kind = "circle"
center = [1.5, 0.0]
radius = 0.2
"""


@pytest.fixture
def tiny_scene(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SCENE)
    return path


def _option_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The stderr of a command line that argparse refuses (exit status 2)."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("option", "value", "expected"),
    [
        (
            "--fps",
            "1e9",
            "argument --fps: the value (frames/s) must be a finite number > 0 and <= 1000, got '1e9'",
        ),
        ("--fps", "nan", "argument --fps: the value (frames/s) must be a finite number > 0"),
        (
            "--duration",
            "1e9",
            "argument --duration: the value (s) must be a finite number > 0 and <= 3600, got '1e9'",
        ),
        (
            "--seed",
            "-1",
            "argument --seed: the value must be a whole number >= 0 and <= 4294967295, got -1",
        ),
        ("--seed", "1.5", "argument --seed: the value must be a whole number"),
    ],
)
def test_render_refuses_a_rate_duration_or_seed_beyond_its_bounds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, value: str, expected: str
) -> None:
    out = tmp_path / "seq"
    err = _option_error(["render", "office", "--out", str(out), option, value], capsys)
    assert err == f"wallguard render: error: {expected}" or err.startswith(
        f"wallguard render: error: {expected}"
    )
    assert not out.exists()


def test_a_trajectory_spanning_1e9_seconds_is_refused_naming_the_file(
    tmp_path: Path, tiny_scene: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trajectory = tmp_path / "far.csv"
    trajectory.write_text("t,x,y,theta\n0.0,0.0,0.0,0.0\n1e9,1.0,0.0,0.0\n")
    out = tmp_path / "seq"
    rc = main(["render", str(tiny_scene), "--out", str(out), "--trajectory", str(trajectory)])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith(f"wallguard render: error: {trajectory}: the trajectory's span")
    assert "3e+10 frames; at most 1,000,000" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("line", "field"),
    [
        ("duration = 1e12", "field 'duration' must be a finite number > 0 and <= 3600"),
        ("dt = 1e-9", "field 'dt' must be a finite number >= 0.0001 and <= 1"),
    ],
)
def test_a_scene_that_would_run_for_ever_is_refused_naming_the_file_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, field: str
) -> None:
    scene = tmp_path / "forever.toml"
    scene.write_text(line + "\n" + TINY_SCENE.replace("duration = 0.5\ndt = 0.05\n", ""))
    out = tmp_path / "run"
    assert main(["sim", str(scene), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"wallguard sim: error: {scene}: {field}")
    assert not out.exists()


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        (",", "must be one or more numbers separated by commas, got ','"),
        ("1,,2", "has an empty item between commas: '1,,2'"),
        ("1,-2", "item 2: the value must be a finite number > 0 and <= 1000, got '-2'"),
        ("1,inf", "item 2: the value must be a finite number > 0 and <= 1000, got 'inf'"),
    ],
)
def test_paper_be_sweep_without_usable_values_is_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], values: str, expected: str
) -> None:
    err = _option_error(
        ["paper", "be-sweep", "--out", str(tmp_path / "sweep"), f"--values={values}"], capsys
    )
    assert err == f"wallguard paper: error: argument --values: {expected}"


@pytest.mark.parametrize(
    "argv",
    [
        ["sim", "paper_exp2", "--out"],
        ["paper", "exp2", "--out"],
        ["render", "office", "--out"],
    ],
)
def test_out_naming_an_existing_file_is_refused_and_the_file_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    existing = tmp_path / "notes.txt"
    existing.write_text("keep me\n")
    err = _option_error([*argv, str(existing)], capsys)
    assert err.endswith(
        f"argument --out: {str(existing)!r} is an existing file, not a folder; "
        "name a folder to write into"
    )
    under = _option_error([*argv, str(existing / "run")], capsys)
    assert f"lies under {str(existing)!r}, which is a file" in under
    assert existing.read_text() == "keep me\n"


@pytest.mark.parametrize(
    ("resolution", "expected"),
    [
        ("100000x240", "the width must be 8..4096 pixels, got 100000 in '100000x240'"),
        ("320x0", "the height must be 8..4096 pixels, got 0 in '320x0'"),
        ("big", "must be WIDTHxHEIGHT in pixels (e.g. 320x240), got 'big'"),
    ],
)
def test_sim_refuses_a_render_resolution_beyond_its_bounds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], resolution: str, expected: str
) -> None:
    argv = ["sim", "paper_exp2", "--out", str(tmp_path / "r"), "--perception", "depth"]
    err = _option_error([*argv, "--resolution", resolution], capsys)
    assert err == f"wallguard sim: error: argument --resolution: {expected}"


def test_a_synthetic_camera_of_100000_pixels_or_a_negative_seed_is_refused(
    tiny_scene: Path,
) -> None:
    from datasets.scene import load_scene
    from wallguard.runtime.frame_sources import SceneCamera, SourceError

    scene = load_scene(tiny_scene)
    with pytest.raises(
        SourceError,
        match=r"synthetic camera: width \(pixels\) must be a whole number >= 8 and <= 4096, got 100000",
    ):
        SceneCamera(scene, "realsense-d435", width=100000)
    with pytest.raises(SourceError, match=r"synthetic camera: seed must be a whole number >= 0"):
        SceneCamera(scene, "realsense-d435", width=80, height=60, seed=-1)


def test_piping_into_a_reader_that_has_gone_exits_quietly(tmp_path: Path, tiny_scene: Path) -> None:
    # The reader end is closed before the command starts, so its first write to stdout
    # meets a broken pipe, as `wallguard sim ... | head -0` would.
    read_end, write_end = os.pipe()
    os.close(read_end)
    wallguard = [sys.executable, "-m", "wallguard"]
    try:
        done = subprocess.run(
            [*wallguard, "sim", str(tiny_scene), "--out", str(tmp_path / "run")],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
            check=False,
        )
    finally:
        os.close(write_end)
    assert done.returncode == EXIT_BROKEN_PIPE == 141
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr
    assert (tmp_path / "run" / "summary.json").is_file()  # the work itself was done


@dataclasses.dataclass(frozen=True)
class _Gain:
    """A parameter whose check computes with its value (as a layer's force law would)."""

    decay: float

    def __post_init__(self) -> None:
        math.exp(self.decay)  # OverflowError for a decay of 1e300


def test_an_overflow_under_an_input_check_is_an_input_error_and_elsewhere_a_bug() -> None:
    with pytest.raises(OverflowError) as under_check:
        _Gain(1e300)
    assert _input_checker(under_check.value) == f"{__name__}.__post_init__"
    with pytest.raises(OverflowError) as in_the_run:
        math.exp(1e300)
    assert _input_checker(in_the_run.value) is None
