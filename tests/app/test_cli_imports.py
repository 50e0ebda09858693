"""The command line imports only what a command uses: ``wallguard --help`` and each
command's ``--help`` load no numpy, no Open3D and none of the core packages that do the
work (perception, avoidance, datasets, robot). Checked through ``sys.modules`` of a fresh
interpreter, never timed (the time is a benchmark figure: ``time wallguard --help``)."""

from __future__ import annotations

import json
import subprocess
import sys

#: Modules the parsers must not load (each pulls numpy, numba, scipy or Open3D in).
HEAVY = ("numpy", "scipy", "numba", "open3d", "cv2", "perception", "avoidance", "datasets", "robot")

#: Each argv is parsed in the same fresh interpreter, one after the other; the modules
#: loaded after each are reported separately, so a failure names the command.
PROBE = """
import contextlib, io, json, sys
from wallguard.cli import main
loaded = {}
for argv in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(argv)
    loaded[" ".join(argv)] = sorted(m for m in sys.modules if m.split(".")[0] in HEAVY)
print(json.dumps(loaded))
"""

COMMANDS = (
    "demo",
    "drive",
    "emulate",
    "eval",
    "live",
    "paper",
    "perceive",
    "process",
    "render",
    "sim",
    "tune",
)


def _modules_after(argvs: list[list[str]]) -> dict[str, list[str]]:
    code = f"HEAVY = {HEAVY!r}\n{PROBE}"
    completed = subprocess.run(
        [sys.executable, "-c", code, json.dumps(argvs)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return dict(json.loads(completed.stdout.strip().splitlines()[-1]))


def test_wallguard_help_and_every_command_help_load_no_numpy_open3d_or_core_package() -> None:
    argvs = [["--help"], ["--version"], *([c, "--help"] for c in COMMANDS)]
    loaded = _modules_after(argvs)
    assert set(loaded) == {" ".join(a) for a in argvs}
    assert {argv: mods for argv, mods in loaded.items() if mods} == {}


def test_the_probe_sees_a_heavy_import_when_one_happens() -> None:
    # ``bench sim --help`` registers the benchmark targets, which import numpy: the
    # probe reports it, so the empty lists above are a measurement, not a blind spot.
    loaded = _modules_after([["--help"], ["bench", "sim", "--help"]])
    assert loaded["--help"] == []
    assert "numpy" in loaded["bench sim --help"]


def test_every_command_of_the_parser_is_probed() -> None:
    import pkgutil

    import wallguard.commands

    names = {m.name for m in pkgutil.iter_modules(wallguard.commands.__path__)}
    assert names - {"bench"} == set(COMMANDS)
