"""`wallguard process A B --each`: several recordings at once on one engine, each its own
run, the same files as one run of each."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from datasets.sensor_models import SensorPreset, load_preset
from datasets.synthetic import write_sequence
from interfaces.scene import BoxObstacle, RobotSpec, Scene
from interfaces.state import RobotState
from wallguard.cli import main
from wallguard.runtime.frame_sources import scaled_sensor

CRATE = Scene(
    robot=RobotSpec(mode="goal", goal=(2.0, 0.0), speed=0.3, max_speed=0.5),
    obstacles=(BoxObstacle((2.0, 0.0), (0.4, 0.4), height=0.6, name="crate"),),
    name="crate",
)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("recordings")
    preset = load_preset("realsense-d435")
    preset = SensorPreset(scaled_sensor(preset.sensor, 80, 60), preset.noise)
    out = []
    for name, start in (("near", 0.8), ("far", 0.2)):
        trajectory = [
            RobotState(t=k / 15, x=start + 0.02 * k, y=0.0, theta=0.0, vx=0.3, vy=0.0)
            for k in range(12)
        ]
        out.append(write_sequence(root / name, CRATE, preset, trajectory, seed=2))
    return out


def _files(folder: Path) -> dict[str, bytes]:
    return {n: (folder / n).read_bytes() for n in ("obstacles.jsonl", "commands.csv")}


def test_each_recording_gets_its_own_folder_with_the_files_a_single_run_writes(
    recordings: list[Path], tmp_path: Path
) -> None:
    base = ["--params", "paper-exp2", "--nominal", "forward:0.2"]
    assert (
        main(
            [
                "process",
                *map(str, recordings),
                "--out",
                str(tmp_path / "all"),
                "--each",
                "--workers",
                "1",
                *base,
            ]
        )
        == 0
    )
    for recording in recordings:
        alone = tmp_path / f"alone-{recording.name}"
        assert main(["process", str(recording), "--out", str(alone), *base]) == 0
        assert _files(tmp_path / "all" / recording.name) == _files(alone)


def test_two_recordings_with_the_same_name_are_refused_before_anything_runs(
    recordings: list[Path], tmp_path: Path
) -> None:
    twin = tmp_path / "copy" / recordings[0].name
    shutil.copytree(recordings[0], twin)
    code = main(["process", str(recordings[0]), str(twin), "--out", str(tmp_path / "o"), "--each"])
    assert code == 2
    assert not (tmp_path / "o").exists()
