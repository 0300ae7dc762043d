"""The finger link model and the count scales against hand-computed values."""

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from graspd.kinematics import CountScale, LinkModel


def test_flat_finger_extension_is_the_sum_of_the_horizontal_link_projections() -> None:
    m = LinkModel()
    assert m.extension_mm(0.0) == pytest.approx(50 + 70 + 50 * math.cos(math.radians(42)))


def test_distal_vertical_puts_the_tip_under_the_proximal_joint_end() -> None:
    # inner t with t + t/3 + 42 = 90 -> t = 36 deg: the distal link points straight down.
    m = LinkModel()
    assert m.extension_mm(36.0) == pytest.approx(50 + 70 * math.cos(math.radians(36)))


@given(st.floats(0.0, 137.0))
def test_inner_deg_inverts_extension(t: float) -> None:
    m = LinkModel()
    assert m.inner_deg(m.extension_mm(t)) == pytest.approx(t, abs=1e-6)


def test_extension_falls_monotonically_over_the_invertible_range() -> None:
    m = LinkModel()
    xs = [m.extension_mm(t / 10) for t in range(int(m.monotone_max_deg * 10))]
    assert all(a > b for a, b in itertools.pairwise(xs))
    assert 130 < m.monotone_max_deg <= m.inner_max_deg


def test_unreachable_extension_is_a_value_error() -> None:
    m = LinkModel()
    with pytest.raises(ValueError, match="outside"):
        m.inner_deg(m.max_extension_mm + 1)


def test_link_lengths_are_parameters() -> None:
    m = LinkModel(knuckle_mm=40, proximal_mm=60, distal_mm=55, coupling=0.5, distal_offset_deg=0)
    assert m.extension_mm(0.0) == pytest.approx(155.0)
    t = math.radians(30)
    assert m.extension_mm(30.0) == pytest.approx(40 + 60 * math.cos(t) + 55 * math.cos(1.5 * t))


def test_count_scales_per_model() -> None:
    s262 = CountScale.bh262()
    assert (s262.finger_counts_per_deg, s262.spread_counts_per_deg) == (125.0, 17.5)
    assert s262.to_counts(4, 180.0) == 3150
    assert s262.to_deg(1, 17800) == pytest.approx(142.4)
    s280 = CountScale.bh280(4096)
    assert s280.finger_counts_per_deg == pytest.approx(4096 * 125 / 360)
    assert s280.spread_counts_per_deg == pytest.approx(4096 * 17.5 / 360)
    # CT 195000 is ~137 deg of the inner joint (reference section 3.1)
    assert s280.to_deg(2, 195000) == pytest.approx(137.1, abs=0.1)
    assert CountScale.for_model("bh8-280", 2048).finger_counts_per_deg == pytest.approx(
        2048 * 125 / 360)
    with pytest.raises(ValueError, match="unknown hand model 'bh8-999'"):
        CountScale.for_model("bh8-999")
