"""Every settings file loader refuses a file that is not UTF-8 TOML the same way: its own
error class, the file named first, and the byte or line that is wrong."""

from __future__ import annotations

import pytest

from avoidance.errors import ParameterError as AvoidanceParameterError
from avoidance.params import load_params
from avoidance.safety.errors import ProfileError
from avoidance.safety.profile import load_profile
from datasets.sensor_models import SensorPresetError, load_preset
from interfaces.sensor import SensorDescription, SensorFileError
from perception.errors import ParameterError as PerceptionParameterError
from perception.params import PerceptionParams
from wallguard.evaluation.suite import SuiteError, load_suite

LOADERS = [
    pytest.param(load_params, AvoidanceParameterError, id="impedance-params"),
    pytest.param(load_profile, ProfileError, id="robot-profile"),
    pytest.param(PerceptionParams.load, PerceptionParameterError, id="perception-params"),
    pytest.param(SensorDescription.load, SensorFileError, id="sensor-description"),
    pytest.param(load_preset, SensorPresetError, id="sensor-preset"),
    pytest.param(load_suite, SuiteError, id="suite"),
]


@pytest.mark.parametrize(("load", "error"), LOADERS)
def test_a_file_that_is_not_utf8_is_refused_naming_the_file_and_the_byte(tmp_path, load, error):
    path = tmp_path / "settings.toml"
    path.write_bytes(b'name = "caf\xe9"\n')  # Latin-1, as an old editor saves it
    with pytest.raises(error, match=r"settings\.toml: not UTF-8 text \(byte 11: "):
        load(path)


@pytest.mark.parametrize(("load", "error"), LOADERS)
def test_a_file_that_is_not_toml_is_refused_naming_the_file_and_the_line(tmp_path, load, error):
    path = tmp_path / "settings.toml"
    path.write_text('name = "x"\nmass = = 1\n', encoding="utf-8")
    with pytest.raises(error, match=r"settings\.toml: not valid TOML: .*line 2"):
        load(path)
