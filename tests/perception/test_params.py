"""Perception parameters: validation, TOML loading, round trips."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.errors import ParameterError
from perception.params import GroundParams, PerceptionParams, TrackingParams


def test_defaults_are_the_documented_ones() -> None:
    p = PerceptionParams()
    assert (p.voxel_size, p.min_height, p.max_height, p.connectivity) == (0.05, 0.05, 2.0, 8)
    assert (p.tracking.confirm_frames, p.tracking.max_misses) == (3, 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"voxel_size": 0.0}, r"voxel_size must be a finite number >= 0.001 and <= 2, got 0.0"),
        ({"voxel_size": float("nan")}, r"voxel_size must be a finite number"),
        ({"min_height": 0.5, "max_height": 0.2}, r"max_height must exceed min_height"),
        ({"stride": 0}, r"stride must be a whole number >= 1 and <= 64, got 0"),
        ({"stride": 1.5}, r"stride must be an integer >= 1 and <= 64, got 1.5"),
        ({"connectivity": 6}, r"connectivity must be 4 or 8"),
        ({"min_cell_points": 0}, r"min_cell_points must be a whole number >= 1, got 0"),
        ({"threads": -1}, r"threads must be a whole number >= 0 and <= 256, got -1"),
        ({"ground": {"seed": 1}}, r"ground must be a GroundParams"),
    ],
)
def test_bad_parameters_name_the_field_and_the_rule(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        PerceptionParams(**kwargs)


def test_nested_parameters_are_validated_too() -> None:
    with pytest.raises(
        ParameterError, match=r"TrackingParams.gate must be a finite number > 0, got 0.0"
    ):
        TrackingParams(gate=0.0)
    with pytest.raises(
        ParameterError,
        match=r"GroundParams.max_tilt must be a finite number > 0 and <= 1.5708, got 2.0",
    ):
        GroundParams(max_tilt=2.0)
    with pytest.raises(ParameterError, match=r"max_sensor_height must exceed min_sensor_height"):
        GroundParams(min_sensor_height=1.0, max_sensor_height=0.5)


def test_a_parameter_file_round_trips(tmp_path: Path) -> None:
    p = PerceptionParams(
        voxel_size=0.04, tracking=TrackingParams(confirm_frames=2), ground=GroundParams(seed=7)
    )
    path = tmp_path / "perception.toml"
    lines = []
    data = p.to_dict()
    lines += [f"{k} = {v!r}" for k, v in data.items() if not isinstance(v, dict)]
    for table in ("ground", "tracking"):
        lines.append(f"[{table}]")
        lines += [f"{k} = {v!r}" for k, v in data[table].items()]
    path.write_text("\n".join(lines) + "\n")
    assert PerceptionParams.load(path) == p


def test_parameter_file_errors_name_the_file_and_the_field(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("voxel_size = 0.05\nvoxle = 3\n")
    with pytest.raises(ParameterError, match=r"p.toml: unknown field\(s\) \['voxle'\]"):
        PerceptionParams.load(path)
    path.write_text("[tracking]\ngate = -1.0\n")
    with pytest.raises(
        ParameterError,
        match=r"p.toml \[tracking\]: TrackingParams.gate must be a finite number > 0",
    ):
        PerceptionParams.load(path)
    path.write_text("min_height = 'low'\n")
    with pytest.raises(
        ParameterError, match=r"p.toml: PerceptionParams.min_height must be a finite number"
    ):
        PerceptionParams.load(path)
    path.write_text("voxel_size = \n")
    with pytest.raises(ParameterError, match=r"not valid TOML"):
        PerceptionParams.load(path)
    with pytest.raises(FileNotFoundError, match="not found"):
        PerceptionParams.load(tmp_path / "missing.toml")


scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=3)
)


@given(
    st.dictionaries(
        st.sampled_from(
            ["voxel_size", "min_height", "stride", "connectivity", "ground", "tracking", "x"]
        ),
        st.one_of(
            scalars, st.dictionaries(st.sampled_from(["gate", "seed", "iterations", "y"]), scalars)
        ),
    )
)
@settings(max_examples=150, deadline=None)
def test_any_table_gives_parameters_or_a_parameter_error(data: dict) -> None:
    try:
        PerceptionParams.from_dict(data)
    except ParameterError:
        pass
