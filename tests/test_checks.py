"""The value checks the config loader and the socket's parameters share."""

from __future__ import annotations

from graspd.checks import Bound, is_number, out_of_range


def test_a_bool_is_not_a_number() -> None:
    assert [is_number(v) for v in (1, 2.5, True, False, "1", None)] == [
        True, True, False, False, False, False]


def test_bounds_are_inclusive_and_optional() -> None:
    assert out_of_range(1, 1, 4) is None and out_of_range(4, 1, 4) is None
    assert out_of_range(0, 1, 4) is Bound.BELOW
    assert out_of_range(4.5, 1, 4) is Bound.ABOVE
    assert out_of_range(-1e9, None, 4) is None and out_of_range(1e9, 1, None) is None


def test_what_is_not_a_number_is_not_out_of_range() -> None:
    assert out_of_range(True, 2, 4) is None and out_of_range("x", 2, 4) is None
