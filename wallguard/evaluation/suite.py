"""Suites: the scenarios an evaluation runs, with a train/test split of seeds.

A suite is either

* a **TOML file** naming scenario families with parameter ranges and seed counts::

      name = "default"
      profile = "wheelchair"        # the safety layer's robot profile (wallguard controller)
      model = "pointmass"           # the simulated base: "pointmass" or "diffdrive"
      wallguard_params = "paper-exp2"  # the impedance set under the wallguard controller
      dt = 0.05                     # control period, seconds
      train_seeds = 6               # seeds per family for tuning (0, 1, ...)
      test_seeds = 3                # held-out seeds (1000000, 1000001, ...), never tuned on

      [robot]                       # footprint radius, nominal and top speed, goal tolerance
      radius = 0.33
      speed = 0.8
      max_speed = 1.5
      goal_tolerance = 0.2

      [[families]]
      name = "doorway"              # the label in the tables
      kind = "doorway"              # a generator of wallguard.evaluation.families.KINDS
      door = [0.8, 1.2]             # a range is drawn per seed; a number is fixed
      test_seeds = 4                # per-family override of the counts

* or a **folder of scene files** (``*.toml``/``*.json``): scenes in a ``train/``
  subfolder form the train split, all others (``test/`` or the top level) the test split;
  each scene is one scenario with seed 0 (the noisy operator's seed), its family the
  name of the folder it lies in.

Generated scenes are written as scene files (``scenes/FAMILY/ID.toml`` under the
evaluation's output folder), so any run can be repeated alone with ``wallguard sim``.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

import datasets
from interfaces.errors import ValidationError
from interfaces.toml_files import read_toml
from interfaces.validation import check_integer, check_number
from wallguard.evaluation.families import KINDS, RobotDefaults, dropoffs_supported, generate

Split = Literal["train", "test", "all"]
#: The first test seed: train seeds count up from 0 and never reach it.
TEST_SEED_BASE = 1_000_000
SPLITS = ("train", "test", "all")

_TOP = {
    "name",
    "profile",
    "model",
    "wallguard_params",
    "dt",
    "train_seeds",
    "test_seeds",
    "robot",
    "families",
}
_ROBOT = {"radius", "speed", "max_speed", "goal_tolerance"}
_FAMILY_RESERVED = {"name", "kind", "train_seeds", "test_seeds"}


class SuiteError(ValidationError):
    """A suite file or folder that cannot be used."""


@dataclass(frozen=True, slots=True)
class Family:
    """A scenario family: a generator ``kind`` with its parameters and seed counts."""

    name: str
    kind: str
    params: dict[str, Any]
    train_seeds: int
    test_seeds: int

    def seeds(self, split: Split) -> list[tuple[str, int]]:
        """(split, seed) pairs of ``split``."""
        train = [("train", s) for s in range(self.train_seeds)]
        test = [("test", TEST_SEED_BASE + s) for s in range(self.test_seeds)]
        return train if split == "train" else test if split == "test" else train + test


@dataclass(frozen=True, slots=True)
class Scenario:
    """One scenario: a scene file and where it came from.

    Attributes:
        id: unique in the suite, usable in file names (``doorway-s1000000``).
        family: the family's name (or the scene file's folder).
        kind: the generator (``file`` for a folder suite).
        seed: the family seed (also the noisy operator's seed).
        split: ``train`` or ``test``.
        scene_file: absolute path of the scene file.
    """

    id: str
    family: str
    kind: str
    seed: int
    split: str
    scene_file: str


@dataclass(frozen=True, slots=True)
class Suite:
    """A loaded suite (see the module docstring).

    Attributes:
        name, profile, model, wallguard_params, dt: as in the file.
        robot: the suite's robot.
        families: the families of a TOML suite (empty for a folder).
        folder_scenes: (split, family, path) of a folder suite's scene files.
        source: the file or folder it was read from.
    """

    name: str
    profile: str = "create2"
    model: str = "pointmass"
    wallguard_params: str = "paper-exp2"
    dt: float = 0.05
    robot: RobotDefaults = field(default_factory=RobotDefaults)
    families: tuple[Family, ...] = ()
    folder_scenes: tuple[tuple[str, str, str], ...] = ()
    source: str = ""

    def scenarios(self, split: Split, out_dir: Path) -> list[Scenario]:
        """The scenarios of ``split``; generated scenes are written under ``out_dir/scenes``."""
        if split not in SPLITS:
            message = f"split must be one of {SPLITS}, got {split!r}"
            raise SuiteError(message)
        if not self.families:
            return [
                Scenario(_folder_id(path), family, "file", 0, part, path)
                for part, family, path in self.folder_scenes
                if split in ("all", part)
            ]
        out = []
        for family in self.runnable_families():
            for part, seed in family.seeds(split):
                out.append(self._materialise(family, part, seed, out_dir))
        return out

    def runnable_families(self) -> list[Family]:
        """The families this tree can generate (``dropoff`` needs ``Scene.dropoffs``)."""
        return [f for f in self.families if f.kind != "dropoff" or dropoffs_supported()]

    def skipped_families(self) -> list[str]:
        """Names of the families left out because this tree cannot generate them."""
        runnable = {f.name for f in self.runnable_families()}
        return [f.name for f in self.families if f.name not in runnable]

    def _materialise(self, family: Family, split: str, seed: int, out_dir: Path) -> Scenario:
        import tomli_w

        from datasets.scene import load_scene, scene_to_dict
        from wallguard.evaluation.simulate import scene_path
        from wallguard.files import write_atomic

        scenario_id = f"{family.name}-s{seed}"
        where = f"{self.source} family {family.name!r} seed {seed}"
        crc = zlib.crc32(family.name.encode("utf-8"))
        scene = None
        for attempt in range(20):  # a layout without a free way is drawn again
            rng = np.random.default_rng([crc, seed, attempt])
            scene = generate(family.kind, rng, family.params, self.robot, self.dt, where=where)
            r = scene.robot
            parked = r.goal is not None and abs(r.goal[0] - r.x) + abs(r.goal[1] - r.y) < 1e-9
            if parked or scene_path(scene) is not None:
                break
        else:
            message = f"{where}: no layout with a free path in 20 draws; loosen the family's ranges"
            raise SuiteError(message)
        assert scene is not None
        scene = replace(scene, name=scenario_id, params=self.wallguard_params)
        path = out_dir / "scenes" / family.name / f"{scenario_id}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        header = (
            f"# suite {self.name!r}, family {family.name!r} ({family.kind}), {split} seed {seed}\n"
            f"# rerun alone: wallguard sim {path} --out DIR\n"
        )
        text = header + tomli_w.dumps(scene_to_dict(scene))
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            write_atomic(path, text)
        load_scene(path)  # the file reads back as a valid scene
        return Scenario(scenario_id, family.name, family.kind, seed, split, str(path.resolve()))


def _folder_id(path: str) -> str:
    p = Path(path)
    return f"{p.parent.name}-{p.stem}"


def _read_robot(where: str, table: Any) -> RobotDefaults:
    if not isinstance(table, dict):
        message = f"{where}: [robot] must be a table, got {table!r}"
        raise SuiteError(message)
    unknown = set(table) - _ROBOT
    if unknown:
        message = f"{where} [robot]: unknown field(s) {sorted(unknown)}; expected some of {sorted(_ROBOT)}"
        raise SuiteError(message)
    base = RobotDefaults()
    values = {}
    for key in _ROBOT:
        values[key] = check_number(
            f"{where} [robot] {key}",
            table.get(key, getattr(base, key)),
            low=0.0,
            low_open=key != "speed",
            high=20.0,
            error=SuiteError,
        )
    return RobotDefaults(**values)


def _read_family(where: str, table: Any, train: int, test: int) -> Family:
    if not isinstance(table, dict):
        message = f"{where}: must be a table, got {table!r}"
        raise SuiteError(message)
    kind = table.get("kind")
    if kind not in KINDS:
        message = f"{where}: field 'kind' must be one of {sorted(KINDS)}, got {kind!r}"
        raise SuiteError(message)
    name = table.get("name", kind)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ "):
        message = f"{where}: field 'name' must be a word usable in file names, got {name!r}"
        raise SuiteError(message)
    params: dict[str, Any] = {}
    for key, value in table.items():
        if key in _FAMILY_RESERVED:
            continue
        if isinstance(value, list):
            if len(value) != 2:
                message = (
                    f"{where}: field {key!r} must be a number or a [low, high] range, got {value!r}"
                )
                raise SuiteError(message)
            low = check_number(f"{where} {key}[0]", value[0], error=SuiteError)
            check_number(f"{where} {key}[1]", value[1], low=low, error=SuiteError)
        else:
            check_number(f"{where} {key}", value, error=SuiteError)
        params[key] = value
    return Family(
        name=name,
        kind=kind,
        params=params,
        train_seeds=check_integer(
            f"{where} train_seeds",
            table.get("train_seeds", train),
            low=0,
            high=100_000,
            error=SuiteError,
        ),
        test_seeds=check_integer(
            f"{where} test_seeds",
            table.get("test_seeds", test),
            low=0,
            high=100_000,
            error=SuiteError,
        ),
    )


def load_suite(path: str | Path) -> Suite:
    """Read a suite TOML file, or list a folder of scene files (see the module docstring)."""
    p = Path(path)
    if p.is_dir():
        return _folder_suite(p)
    if not p.is_file():
        message = f"suite not found: {str(p)!r} (a suite TOML file or a folder of scene files)"
        raise FileNotFoundError(message)
    where = str(p)
    data = read_toml(p, SuiteError)
    unknown = set(data) - _TOP
    if unknown:
        message = f"{where}: unknown field(s) {sorted(unknown)}; expected some of {sorted(_TOP)}"
        raise SuiteError(message)
    for key in ("name", "profile", "model", "wallguard_params"):
        if key in data and not (isinstance(data[key], str) and data[key]):
            message = f"{where}: field {key!r} must be a non-empty string, got {data[key]!r}"
            raise SuiteError(message)
    model = data.get("model", "pointmass")
    if model not in ("pointmass", "diffdrive"):
        message = f"{where}: field 'model' must be 'pointmass' or 'diffdrive', got {model!r}"
        raise SuiteError(message)
    train = check_integer(
        f"{where}: train_seeds", data.get("train_seeds", 6), low=0, high=100_000, error=SuiteError
    )
    test = check_integer(
        f"{where}: test_seeds", data.get("test_seeds", 3), low=0, high=100_000, error=SuiteError
    )
    raw = data.get("families")
    if not isinstance(raw, list) or not raw:
        message = f"{where}: 'families' must be a non-empty array of tables ([[families]])"
        raise SuiteError(message)
    families = tuple(
        _read_family(f"{where} families[{i}]", t, train, test) for i, t in enumerate(raw)
    )
    names = [f.name for f in families]
    if len(set(names)) != len(names):
        message = f"{where}: family names must be unique, got {names}"
        raise SuiteError(message)
    return Suite(
        name=data.get("name", p.stem),
        profile=data.get("profile", "create2"),
        model=model,
        wallguard_params=data.get("wallguard_params", "paper-exp2"),
        dt=check_number(
            f"{where}: dt", data.get("dt", 0.05), low=0.001, high=1.0, error=SuiteError
        ),
        robot=_read_robot(where, data.get("robot", {})),
        families=families,
        source=where,
    )


def _folder_suite(folder: Path) -> Suite:
    files = sorted(q for q in folder.rglob("*") if q.suffix in (".toml", ".json") and q.is_file())
    if not files:
        message = f"{folder}: no scene files (*.toml, *.json) in this folder"
        raise SuiteError(message)
    scenes = []
    for q in files:
        rel = q.relative_to(folder)
        split = "train" if rel.parts[0] == "train" else "test"
        family = q.parent.name if q.parent != folder else folder.name
        scenes.append((split, family, str(q.resolve())))
    ids = [_folder_id(s[2]) for s in scenes]
    if len(set(ids)) != len(ids):
        message = f"{folder}: two scene files give the same scenario id (folder-stem); rename one"
        raise SuiteError(message)
    return Suite(name=folder.name, folder_scenes=tuple(scenes), source=str(folder))


#: The suite shipped with WallGuard.
DEFAULT_SUITE = Path(datasets.__file__).resolve().parent / "suites" / "default.toml"


def resolve_suite(spec: str) -> Path:
    """A suite path as given, or ``default`` for the shipped one."""
    if spec == "default":
        return DEFAULT_SUITE
    return Path(spec)


__all__ = [
    "DEFAULT_SUITE",
    "SPLITS",
    "TEST_SEED_BASE",
    "Family",
    "Scenario",
    "Suite",
    "SuiteError",
    "load_suite",
    "resolve_suite",
]
