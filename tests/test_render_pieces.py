"""render._draw_segments: the pieces as one array draw cv2.line's pixels, piece by piece."""

import cv2
import numpy as np
import pytest

from nodes.output import render


@pytest.mark.parametrize("thickness", [1, 2, 3])
@pytest.mark.parametrize("n", [1, 2, 17, 600])
def test_pieces_in_one_array_are_cv2_line_per_piece(n, thickness):
    rng = np.random.default_rng(n * 10 + thickness)
    px = (np.cumsum(rng.integers(-3, 4, size=(n + 1, 2)), axis=0) + [48, 36]).astype(int)
    ok = rng.random(n + 1) > 0.2  # some points not drawable: their pieces are skipped
    px[~ok] = 0
    got = np.full((72, 96, 3), 40, np.uint8)
    render._draw_segments(got, px, ok, (0, 200, 255), thickness)
    want = np.full((72, 96, 3), 40, np.uint8)
    for k in range(n):
        if ok[k] and ok[k + 1]:
            cv2.line(want, tuple(map(int, px[k])), tuple(map(int, px[k + 1])), (0, 200, 255),
                     thickness, cv2.LINE_AA)
    assert got.tobytes() == want.tobytes()


def test_no_drawable_piece_draws_nothing():
    img = np.full((8, 8, 3), 40, np.uint8)
    render._draw_segments(img, np.zeros((3, 2), int), np.array([True, False, True]),
                          (0, 200, 255), 2)
    assert (img == 40).all()
