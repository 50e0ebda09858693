"""Impedance parameters: presets, TOML round trip, and clear errors for bad files."""

from __future__ import annotations

import pytest

from avoidance import (
    ImpedanceParams,
    Layer,
    ParameterError,
    RobotImpedance,
    load_params,
    params_from_dict,
    preset,
    preset_names,
    resolve_params,
)
from avoidance.params import RANGES


def test_the_papers_two_parameter_sets_are_presets():
    assert {"paper-exp1", "paper-exp2"} <= set(preset_names())
    exp1 = preset("paper-exp1")
    assert exp1.radii == (0.6,)
    assert exp1.layers[0].mass == (10.0, 10.0) and exp1.layers[0].damping == (5.0, 5.0)
    assert exp1.layers[0].stiffness == (10.0, 10.0)
    exp2 = preset("paper-exp2")
    assert exp2.radii == (0.6, 0.4)
    assert exp2.layers[1].mass == (16.8, 16.8) and exp2.layers[1].stiffness == (1000.0, 1000.0)
    assert exp2.robot.damping == (2.0, 2.0) and exp2.robot.mass == (0.0, 0.0)


def test_parameters_round_trip_through_their_file_structure(tmp_path):
    params = preset("paper-exp2")
    assert params_from_dict(params.to_dict()) == params


def test_scalars_mean_the_same_value_on_both_axes():
    params = params_from_dict(
        {"layers": [{"radius": 0.5, "stiffness": 3.0}], "robot": {"damping": 1.5}}
    )
    assert params.layers[0].stiffness == (3.0, 3.0) and params.robot.damping == (1.5, 1.5)


def write(tmp_path, text: str):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[[layers]]\nradius = 0.4\n[[layers]]\nradius = 0.6\n", "strictly decreasing"),
        (
            "[[layers]]\nradius = 0.6\nstiffness = -1.0\n",
            "layers[0]: Layer.stiffness[x] (N/m) must be a finite number >= 0",
        ),
        ("[[layers]]\nradius = 0.6\nmass = [1.0, 2.0, 3.0]\n", "Layer.mass must have 2 elements"),
        ("[[layers]]\nstiffness = 1.0\n", "layers[0]: missing field 'radius'"),
        ("[[layers]]\nradius = 0.6\nspring = 1.0\n", "unknown field(s) ['spring']"),
        (
            "[robot]\ndamping = 0.0\n[[layers]]\nradius = 0.6\n",
            "RobotImpedance.damping[x] (N s/m) must be a finite number >= 0.05",
        ),
        ("layers = []\n", "'layers' must be a non-empty array"),
        (
            'layering = "nested"\n[[layers]]\nradius = 0.6\n',
            "layering must be 'exclusive' or 'cumulative'",
        ),
        ("[[layers]\nradius = 0.6\n", "not valid TOML"),
    ],
)
def test_bad_parameter_files_get_errors_naming_the_file_and_field(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value)


def test_a_missing_parameter_file_or_unknown_preset_is_reported():
    with pytest.raises(FileNotFoundError):
        load_params("/nonexistent/params.toml")
    with pytest.raises(ParameterError, match="neither a parameter preset"):
        resolve_params("paper-exp9")


def test_layers_are_validated_on_construction():
    with pytest.raises(ParameterError, match=r"radius \(m\) must be a finite number > 0"):
        Layer(radius=0.0)
    with pytest.raises(ParameterError, match="at least one Layer"):
        ImpedanceParams(layers=())


# issue 10 §6: each of these silently switched avoidance off, crept into the obstacle or
# crashed the integrator; they are refused when the file is read
@pytest.mark.parametrize(
    ("robot", "layer", "expected"),
    [
        ("mass = 1e9", "", "RobotImpedance.mass[x] (kg) must be a finite number >= 0 and <= 200"),
        ("stiffness = 1e9", "", "RobotImpedance.stiffness[x] (N/m) must be a finite number"),
        ("damping = 1e20", "", "RobotImpedance.damping[x] (N s/m) must be a finite number"),
        ("damping = 1e200", "", "and <= 100, got 1e+200"),
        ("damping = 1e-300", "", ">= 0.05 and <= 100, got 1e-300"),
        ("", "mass = 1e9", "layers[0]: Layer.mass[x] (kg) must be a finite number >= 0"),
        ("", "stiffness = 1e300", "layers[0]: Layer.stiffness[x] (N/m) must be a finite number"),
        ("", "damping = 1e20", "layers[0]: Layer.damping[x] (N s/m) must be a finite number"),
        ("", "stiffness = nan", "got nan"),
        ("", "radius = 1e300", "Layer.radius (m) must be a finite number > 0 and <= 10"),
    ],
)
def test_parameters_outside_their_physical_range_are_refused_at_load_time(
    tmp_path, robot, layer, expected
):
    radius = "" if "radius" in layer else "radius = 0.6\n"
    text = f"[robot]\n{robot}\n[[layers]]\n{radius}{layer}\n"
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value)


def test_a_wall_too_stiff_for_its_damping_is_refused_with_the_rate_it_needs():
    # K / (B + B_e) = 1e5 / 2 1/s would need a step of 10 microseconds: it used to creep in
    with pytest.raises(ParameterError, match=r"layers\[0\] \(q = 0.4 m\): K / \(B \+ B_e\)"):
        params_from_dict({"layers": [{"radius": 0.4, "stiffness": 1e5}]})
    stiff_but_damped = params_from_dict(
        {"layers": [{"radius": 0.4, "stiffness": 1e5, "damping": 100.0}]}
    )
    assert stiff_but_damped.layers[0].stiffness == (1e5, 1e5)


def test_a_robot_inertia_that_would_take_minutes_to_respond_is_refused():
    with pytest.raises(ParameterError, match=r"M_e / B_e = 200.0 / 2.0 = 100 s"):
        RobotImpedance(mass=200.0, damping=2.0)
    assert RobotImpedance(mass=5.0, damping=2.0).mass == (5.0, 5.0)


def test_the_ranges_hold_the_papers_presets_and_name_their_units():
    for name in preset_names():
        params = preset(name)
        for layer in params.layers:
            for key in ("mass", "damping", "stiffness"):
                r = RANGES[f"Layer.{key}"]
                assert all(r.low <= v <= r.high for v in getattr(layer, key))
    assert RANGES["Layer.stiffness"].unit == "N/m" and RANGES["RobotImpedance.damping"].low > 0


def test_the_tuned_wheelchair_preset_loads_and_says_where_it_came_from():
    from pathlib import Path

    import avoidance

    tuned = preset("wheelchair-tuned")
    assert tuned.name == "wheelchair-tuned"
    text = (Path(avoidance.__file__).parent / "presets" / "wheelchair-tuned.toml").read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert any("wallguard tune default" in line for line in header)
    assert any(line.startswith("# seed: 0") for line in header)
    assert any(line.startswith("# trials: ") for line in header)
