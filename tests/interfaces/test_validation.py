"""The one number rule: finite, within its range, and an error that names the field."""

import math

import pytest

from interfaces.errors import ValidationError
from interfaces.validation import check_integer, check_number


def test_a_number_in_range_comes_back_as_a_float() -> None:
    assert check_number("x", 3, low=0.0, high=5.0) == 3.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, "1", None, [1.0]])
def test_non_finite_and_non_numbers_are_refused_naming_the_field(bad: object) -> None:
    with pytest.raises(
        ValidationError, match=r"sensor.toml: intrinsics.fx must be a finite number"
    ):
        check_number("sensor.toml: intrinsics.fx", bad)


def test_open_and_closed_bounds() -> None:
    assert check_number("q", 0.0, low=0.0) == 0.0
    with pytest.raises(ValidationError, match=r"> 0"):
        check_number("q", 0.0, low=0.0, low_open=True)
    with pytest.raises(ValidationError, match=r"<= 10"):
        check_number("q", 10.5, high=10.0)
    with pytest.raises(ValidationError, match=r"< 10"):
        check_number("q", 10.0, high=10.0, high_open=True)


def test_infinity_only_where_allowed() -> None:
    assert check_number("limit", math.inf, low=0.0, allow_inf=True) == math.inf
    with pytest.raises(ValidationError):
        check_number("limit", -math.inf, low=0.0, allow_inf=True)


def test_an_upper_bound_applies_to_finite_values_when_inf_means_off() -> None:
    assert check_number("range", math.inf, low=0.0, high=1000.0, allow_inf=True) == math.inf
    with pytest.raises(
        ValidationError,
        match=r"range must be a finite number >= 0 and <= 1000 \(or inf: off\), got 1000000000.0",
    ):
        check_number("range", 1e9, low=0.0, high=1000.0, allow_inf=True)


def test_integers() -> None:
    assert check_integer("n", 3.0, low=1) == 3
    with pytest.raises(ValidationError, match="whole number"):
        check_integer("n", 2.5, low=1)
    with pytest.raises(ValidationError, match=">= 1"):
        check_integer("n", 0, low=1)


def test_the_callers_error_class_is_raised() -> None:
    class ParameterError(ValueError):
        pass

    with pytest.raises(ParameterError):
        check_number("B_e", -1.0, low=0.0, error=ParameterError)
