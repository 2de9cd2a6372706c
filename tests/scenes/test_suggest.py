"""The one "did you mean" hint: the closest name, nothing when none is close."""

from scenes.suggest import did_you_mean


def test_names_the_closest_allowed_name() -> None:
    assert did_you_mean("scenario_b", ["scenario_a", "quick"]) == "; did you mean 'scenario_a'?"
    assert did_you_mean("F2B2", ["F2B", "B2F", "F2B2F"]) == "; did you mean 'F2B2F'?"


def test_nothing_when_no_name_is_close() -> None:
    assert did_you_mean("zzz", ["scenario_a", "quick"]) == ""
    assert did_you_mean("x", []) == ""


def test_non_string_values_and_names_are_compared_as_text() -> None:
    assert did_you_mean(0.31, [0.3, 7]) == "; did you mean '0.3'?"
