"""Domain randomisation of segmentation training patches (pipeline.training.segmentation_data)."""

from __future__ import annotations

import numpy as np

from pipeline.training.segmentation_data import PERSON, AugmentConfig, augment, room_background
from tests.pipeline.patch_checks import seeded_patches


def _patch() -> tuple[np.ndarray, np.ndarray]:
    img = np.full((96, 128, 3), 140, np.uint8)
    lab = np.zeros((96, 128), np.uint8)
    lab[30:70, 50:70] = 1
    lab[20:60, 80:110] = 2
    lab[60:96, 60:100][lab[60:96, 60:100] == 0] = PERSON
    img[lab == 2] = (160, 80, 40)  # a blue jug
    return img, lab


def test_augment_is_seeded_and_keeps_the_classes() -> None:
    img, lab = _patch()
    seeded_patches(augment, img, lab, 7, range(20))


def test_no_geometry_change_keeps_labels_and_recolours_the_jug() -> None:
    img, lab = _patch()
    cfg = AugmentConfig(p_zoom=0.0, p_jug_recolour=1.0, p_jug_white=1.0, p_background=1.0)
    x, y = augment(img, lab, np.random.default_rng(1), cfg)
    assert np.array_equal(y, np.where(lab == PERSON, 0, lab))
    jug = x[lab == 2].astype(float)
    assert np.median(jug.mean(axis=1)) > 120  # white paper (CCM's jug), not blue
    assert np.median(np.ptp(jug, axis=1)) < 60


def test_room_background_is_a_picture() -> None:
    bg = room_background(np.random.default_rng(0), 90, 160)
    assert bg.shape == (90, 160, 3) and bg.min() >= 0 and bg.max() <= 1
    assert bg.std() > 0.01


def test_see_through_shows_the_new_background_inside_the_container_only() -> None:
    img, lab = _patch()
    base = dict(p_zoom=0.0, p_jug_recolour=0.0, p_container_recolour=0.0, p_background=1.0,
                p_distractors=0.0, wb_gain=0.0, p_blur=0.0, p_motion_blur=0.0,
                noise_sigma=(0.0, 0.0), p_jpeg=0.0)
    plain, _ = augment(img, lab, np.random.default_rng(3), AugmentConfig(**base, p_see_through=0.0))
    clear, y = augment(img, lab, np.random.default_rng(3), AugmentConfig(**base, p_see_through=1.0))
    body = np.zeros_like(lab, bool)
    body[31:69, 51:69] = True  # inside the container, off its 1 px outline
    diff = np.abs(clear.astype(int) - plain.astype(int)).sum(axis=2)
    assert diff[body].mean() > 3  # the background shows through the body
    assert diff[lab == 2].max() == 0 and diff[lab == 0].max() == 0  # nothing else moves
    assert np.array_equal(y, np.where(lab == PERSON, 0, lab))
