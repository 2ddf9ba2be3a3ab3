"""The canvas a tight crop is segmented in (``perception.frame_masks.crop_canvas``)."""

from __future__ import annotations

import numpy as np

from perception.frame_masks import CROP_FILL, crop_canvas


def test_a_crop_is_placed_at_its_fill_and_shift_and_kept_inside() -> None:
    crop = np.full((130, 60, 3), 7, np.uint8)
    canvas, (x0, y0) = crop_canvas(crop)
    assert canvas.shape[:2] == (200, 356) and (x0, y0) == (148, 35)
    assert round(130 / canvas.shape[0], 2) == CROP_FILL
    assert np.array_equal(canvas[y0:y0 + 130, x0:x0 + 60], crop)
    small, (sx, sy) = crop_canvas(crop, fill=0.5)
    assert small.shape[:2] == (260, 462) and (sx, sy) == (201, 65)
    right, (rx, _) = crop_canvas(crop, shift=0.15)
    assert rx == 148 + round(0.15 * 356)
    edge, (ex, _) = crop_canvas(crop, shift=0.6)  # would leave the canvas: kept at its edge
    assert ex == 356 - 60 and np.array_equal(edge[35:165, ex:], crop)
