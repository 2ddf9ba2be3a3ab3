"""Studio (product-photo) augmentation of segmentation patches
(pipeline.training.segmentation_data.studio_patch and its parts)."""

from __future__ import annotations

import numpy as np

from pipeline.training.segmentation_data import (
    PERSON,
    StudioConfig,
    draw_coin,
    studio_background,
    studio_patch,
    zoom_on_container,
)
from tests.pipeline.patch_checks import seeded_patches

QUIET = StudioConfig(p_see_through=0.0, p_white_container=0.0, p_shadow=0.0, p_coin=0.0,
                     noise_sigma=(0.0, 0.0), p_blur=0.0, p_jpeg=0.0)


def _patch() -> tuple[np.ndarray, np.ndarray]:
    img = np.full((96, 128, 3), 60, np.uint8)  # a dark, textured room
    img[::4] = 20
    lab = np.zeros((96, 128), np.uint8)
    lab[30:70, 50:70] = 1
    lab[20:60, 90:110] = 2
    lab[70:96, 0:40] = PERSON
    img[lab == 1] = (40, 40, 200)  # a red cup
    img[lab == 2] = (230, 230, 230)
    return img, lab


def test_studio_keeps_the_container_and_replaces_the_background() -> None:
    img, lab = _patch()
    x, y = studio_patch(img, lab, np.random.default_rng(0), QUIET)
    assert np.array_equal(y, np.where(lab == PERSON, 0, lab))  # person -> background
    bg = (lab == 0) | (lab == PERSON)
    assert x[bg].mean() > 170 and img[bg].mean() < 70  # a light field, not the room
    assert x[bg].std() < 15  # plain: no texture left
    cont = (lab == 1)
    # the container keeps its look (exposure within ±10 %)
    assert np.abs(x[cont].astype(float).mean(axis=0) - (40, 40, 200)).max() < 25


def test_studio_is_seeded_labels_only_0_1_2_and_coin_is_background() -> None:
    img, lab = _patch()
    for _, y in seeded_patches(studio_patch, img, lab, 5, range(10)):
        assert np.array_equal(y == 1, lab == 1)


def test_coin_is_drawn_clear_of_the_objects() -> None:
    img = np.ones((96, 128, 3), np.float32)
    keep = np.zeros((96, 128), bool)
    keep[20:80, 40:80] = True
    coin = draw_coin(img, keep, np.random.default_rng(1), 8.0)
    assert 150 < coin.sum() < 260  # a disc of radius 8
    assert not (coin & keep).any()
    assert img[coin].mean() < 0.9 and np.all(img[~coin] == 1)  # metal, drawn only there


def test_zoom_makes_the_container_fill_the_crop() -> None:
    frame = np.zeros((180, 320, 3), np.uint8)
    lab = np.zeros((180, 320), np.uint8)
    lab[100:120, 200:210] = 1  # a 20 px tall container far away
    frame[lab == 1] = 255
    for seed in range(5):
        x, y = zoom_on_container(frame, lab, (96, 128), np.random.default_rng(seed),
                                 (0.5, 0.8), 5.0)
        assert x.shape == (96, 128, 3) and y.shape == (96, 128)
        rows = np.nonzero((y == 1).any(axis=1))[0]
        assert 0.45 * 96 <= rows.size <= 0.85 * 96  # zoomed 2.3-4x
        assert np.median(x[y == 1]) > 200 and np.median(x[y == 0]) < 10  # moved together


def test_studio_background_is_plain_and_light() -> None:
    bg = studio_background(np.random.default_rng(2), 90, 160)
    assert bg.shape == (90, 160, 3) and bg.min() >= 0.6 and bg.max() <= 1
    assert bg.std() < 0.06
