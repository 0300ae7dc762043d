"""calibrate on images too small for the board and on absurd --board values: one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from graspd.errors import InputError
from graspd.vision.calibrate import calibrate_board, parse_board


@pytest.mark.parametrize(("h", "w"), [(1, 1), (1, 50), (50, 1), (2, 400), (27, 400)])
def test_an_image_too_small_for_the_board_is_a_clear_error(h: int, w: int) -> None:
    with pytest.raises(InputError, match=f"a {w}x{h} image cannot show a board of 8x6"):
        calibrate_board(np.full((h, w), 128, np.uint8), 8, 6, 10.0)


def test_a_blank_image_large_enough_finds_no_board() -> None:
    with pytest.raises(InputError, match="no chessboard with 8x6 inner corners found"):
        calibrate_board(np.full((36, 28), 128, np.uint8), 8, 6, 10.0)


@pytest.mark.parametrize("spec", ["9" * 5000 + "x6", "8x" + "1" * 4301, "1000000x6"])
def test_an_absurd_board_is_refused_in_one_short_line(spec: str) -> None:
    with pytest.raises(InputError) as err:
        parse_board(spec)
    assert len(str(err.value)) < 120 and "\n" not in str(err.value)
