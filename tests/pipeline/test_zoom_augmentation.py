"""Scale jitter on the room background (pipeline.training.segmentation_data.scale_on_container)
and the one-patch recipe of the segmentation training (training_patch, ``--zoom``)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.training.segmentation_data import (
    PERSON,
    PatchRecipe,
    _area_labels,
    scale_on_container,
    training_patch,
)
from pipeline.training.train_segmentation import main

RED = (30, 30, 220)  # BGR


def _frame(top: int = 90, left: int = 150, height: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """A 180×320 'room' (green stripes: wall above, table below), a red container of
    ``height`` px, a white jug and a dark person region."""
    img = np.zeros((180, 320, 3), np.uint8)
    img[:, :, 1] = 120
    img[::6, :, 1] = 200  # texture: every 6th row lighter
    img[120:, :, 0] = 90  # the table
    lab = np.zeros((180, 320), np.uint8)
    lab[top:top + height, left:left + 16] = 1
    lab[40:100, 40:80] = 2
    lab[100:180, 250:320] = PERSON
    img[lab == 2] = (235, 235, 235)
    img[lab == PERSON] = (20, 60, 20)
    img[lab == 1] = RED
    return img, lab


def _rows(mask: np.ndarray) -> int:
    r = np.nonzero(mask.any(axis=1))[0]
    return int(r.max() - r.min() + 1) if r.size else 0


def test_scale_jitter_zooms_in_and_out_to_the_fill_range() -> None:
    img, lab = _frame(height=40)
    heights = []
    for seed in range(40):
        x, y = scale_on_container(img, lab, (96, 128), np.random.default_rng(seed), (0.2, 0.6))
        assert x.shape == (96, 128, 3) and y.shape == (96, 128) and x.dtype == np.uint8
        cont = y == 1
        if cont[0].any() or cont[-1].any():
            continue  # cut by the patch's edge
        heights.append(_rows(cont))
    h = np.array(heights)
    assert h.size >= 25
    assert h.min() >= 0.2 * 96 - 1.5 and h.max() <= 0.6 * 96 + 1.5
    assert (h < 34).sum() >= 5 and (h > 46).sum() >= 5  # out (smaller) and in (larger)


def test_scale_jitter_keeps_the_room_and_moves_labels_with_pixels() -> None:
    img, lab = _frame(top=5, left=300, height=30)  # at the frame's corner: mirrored room
    for seed in range(20):
        for fill in ((0.1, 0.15), (0.6, 0.9)):  # strong zoom out, zoom in
            x, y = scale_on_container(img, lab, (96, 128), np.random.default_rng(seed), fill)
            assert set(np.unique(y)) <= {0, 1, 2, PERSON}
            cont, bg = y == 1, y == 0
            assert cont.any() and bg.any()
            red = (x[..., 2].astype(int) - x[..., 1]) > 60
            # labels and pixels moved together (edges mix a little when shrinking)
            assert red[cont].mean() > 0.8 and red[bg].mean() < 0.05
            # the background is the room's: green and textured, no black border,
            # no plain field
            assert x[bg][:, 1].min() >= 60
            assert x[bg][:, 1].std() > 15


def test_scale_jitter_is_seeded() -> None:
    img, lab = _frame()
    a = scale_on_container(img, lab, (96, 128), np.random.default_rng(3), (0.1, 0.85))
    b = scale_on_container(img, lab, (96, 128), np.random.default_rng(3), (0.1, 0.85))
    c = scale_on_container(img, lab, (96, 128), np.random.default_rng(4), (0.1, 0.85))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_shrunk_labels_keep_thin_parts_as_training_labels_do() -> None:
    lab = np.zeros((40, 40), np.uint8)
    lab[10:30, 20] = 1  # a 1 px stem: a quarter of a 2×2 block at z = 0.5
    lab[0:2, 0:2] = PERSON
    out = _area_labels(lab, 0.5)
    assert out.shape == (20, 20)
    assert (out == 1).sum() == 10 and out[0, 0] == PERSON


def test_training_patch_without_zoom_keeps_the_committed_stream() -> None:
    """The stream of the committed weights' recipes: with ``zoom`` 0 a patch draws what it
    drew before the option existed (the fingerprint was taken, and the 25-step weights
    compared byte for byte, against the code before ``--zoom``)."""
    frames = [_frame(top=t, left=lf, height=hh) for t, lf, hh in
              ((90, 150, 30), (20, 10, 70), (140, 290, 12))]
    for recipe, want in ((PatchRecipe(augment=0.3), FINGERPRINT_AUG),
                         (PatchRecipe(augment=0.5, studio=0.3), FINGERPRINT_STUDIO)):
        rng = np.random.default_rng(0)
        n_cont = 0
        for k in range(30):
            img, lab = frames[k % 3]
            x, y = training_patch(img, lab, np.argwhere(lab == 1), (96, 128), rng, recipe)
            assert set(np.unique(y)) <= {0, 1, 2}
            n_cont += int((y == 1).sum())
        assert (int(rng.integers(2 ** 62)), n_cont) == want


FINGERPRINT_AUG = (3097193756019105439, 11393)
FINGERPRINT_STUDIO = (3078436261539715304, 18391)


def test_training_patch_zoom_varies_the_container_size_on_the_room() -> None:
    img, lab = _frame(height=30)
    rng = np.random.default_rng(1)
    recipe = PatchRecipe(augment=0.0, zoom=1.0, zoom_fill=(0.1, 0.85))
    heights = []
    for _ in range(30):
        x, y = training_patch(img, lab, np.argwhere(lab == 1), (96, 128), rng, recipe)
        assert set(np.unique(y)) <= {0, 1, 2}  # the person trains as background
        heights.append(_rows(y == 1))
        assert x[y == 0][:, 1].min() >= 15  # the room (and the person), not a plain field
    assert min(heights) < 20 and max(heights) > 50


@pytest.mark.parametrize("bad", [["--zoom", "1.5"], ["--zoom-fill", "0", "0.5"],
                                 ["--zoom-fill", "0.8", "0.2"]])
def test_bad_zoom_options_exit_2_with_one_line(bad: list[str],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*bad, "--n-mini", "0", "--dr-scenes", "0", "--val-synth-scenes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--zoom" in err[0]
