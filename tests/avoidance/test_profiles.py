"""Robot profiles: the shipped ones, the file format, and errors naming file and field."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomli_w

from avoidance import ProfileError, load_profile, profile_names
from avoidance.safety import profile_from_dict


def test_the_three_profiles_are_shipped():
    assert {"create2", "wheelchair", "paper"} <= set(profile_names())


def test_create2_is_the_papers_footprint_within_its_wheel_limits():
    p = load_profile("create2")
    assert p.footprint.shape == "circle" and p.footprint.radius == 0.17
    assert p.footprint.is_reference_circle(p.reference_radius)
    assert p.limits.max_speed == 0.5
    assert p.limits.comfort_acceleration <= p.limits.emergency_deceleration
    assert p.safety.enabled and not p.safety.yield_


def test_the_wheelchair_is_a_rectangle_turning_about_its_axle_behind_the_seat():
    p = load_profile("wheelchair")
    fp = p.footprint
    assert (fp.shape, fp.length, fp.width) == ("rectangle", 1.10, 0.66)
    np.testing.assert_allclose(fp.centre_base, [0.25, 0.0])
    assert p.limits.max_speed == 1.5
    assert (p.limits.comfort_acceleration, p.limits.comfort_jerk) == (1.0, 2.0)
    assert p.limits.emergency_deceleration == 2.0
    # it passes an ADA door (815 mm clear) and corridor (915 mm)
    assert fp.width < 0.815


def test_the_paper_profile_switches_the_layer_off_and_has_no_limits():
    p = load_profile("paper")
    assert not p.safety.enabled
    assert p.limits.max_speed == math.inf and not p.limits.finite


def test_a_profile_round_trips_through_its_file_structure():
    for name in profile_names():
        p = load_profile(name)
        again = profile_from_dict(p.to_dict(), where=p.source)
        assert again == p


def test_a_profile_is_read_from_a_file_and_named_after_it(tmp_path):
    data = load_profile("wheelchair").to_dict()
    data.pop("name")
    path = tmp_path / "narrow-chair.toml"
    data["footprint"]["width"] = 0.60
    path.write_bytes(tomli_w.dumps(data).encode())
    p = load_profile(path)
    assert p.name == "narrow-chair" and p.footprint.width == 0.60
    assert p.source == str(path)


def test_commands_are_clipped_to_the_profiles_speed_keeping_their_direction():
    p = load_profile("create2")
    np.testing.assert_allclose(p.clip_command([3.0, 4.0]), [0.3, 0.4])
    np.testing.assert_allclose(p.clip_command([0.1, 0.2]), [0.1, 0.2])
    # issue 10 §6: --nominal forward:1e9 is no longer a command to drive at 1e9 m/s
    np.testing.assert_allclose(p.clip_command([1e9, 0.0]), [0.5, 0.0])
    np.testing.assert_array_equal(p.clip_command([math.nan, 0.0]), [0.0, 0.0])


def write(tmp_path, text: str):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


GOOD_LIMITS = """
[limits]
max_speed = 1.0
max_angular_speed = 1.0
comfort_acceleration = 1.0
comfort_jerk = 2.0
emergency_deceleration = 2.0
angular_deceleration = 2.0
"""


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('[footprint]\nshape = "oval"\n' + GOOD_LIMITS, "shape must be 'circle' or 'rectangle'"),
        ('[footprint]\nshape = "rectangle"\nlength = 1.0\n' + GOOD_LIMITS, "needs ['width']"),
        (
            '[footprint]\nshape = "circle"\nradius = -0.2\n' + GOOD_LIMITS,
            "Footprint.radius (m) must be a finite number > 0",
        ),
        ('[footprint]\nshape = "circle"\nradius = 0.2\n', "[limits] is missing"),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n'
            + GOOD_LIMITS.replace("max_speed = 1.0", "max_speed = 50.0"),
            "limits.max_speed must be a finite number > 0 and <= 5, got 50.0",
        ),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n'
            + GOOD_LIMITS.replace("emergency_deceleration = 2.0", "emergency_deceleration = 0.5"),
            "emergency_deceleration must be >= limits.comfort_acceleration",
        ),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n'
            + GOOD_LIMITS.replace("comfort_jerk = 2.0", "comfort_jerk = inf"),
            "the safety layer needs finite limits",
        ),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n' + GOOD_LIMITS + "[safety]\nyield = 1\n",
            "safety.yield must be true or false",
        ),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n'
            + GOOD_LIMITS
            + "[safety]\nstop_margin = -0.1\n",
            "safety.stop_margin (m) must be a finite number >= 0",
        ),
        (
            '[footprint]\nshape = "circle"\nradius = 0.2\n' + GOOD_LIMITS + "[safety]\nbrake = 1\n",
            "[safety] has unknown field(s) ['brake']",
        ),
        (
            'wheels = 2\n[footprint]\nshape = "circle"\nradius = 0.2\n',
            "unknown field(s) ['wheels']",
        ),
        ("[footprint\n", "not valid TOML"),
    ],
)
def test_bad_profiles_get_errors_naming_the_file_and_field(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(ProfileError) as info:
        load_profile(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value)


def test_a_missing_profile_file_or_unknown_name_is_reported():
    with pytest.raises(FileNotFoundError):
        load_profile("/nonexistent/chair.toml")
    with pytest.raises(ProfileError, match="neither a robot profile"):
        load_profile("hovercraft")
