"""The coin scale reference (perception.coin): a drawn dodecagon, and the real product
photos (skipped when ../shared/corsmal is absent)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.coin import GBP1_AREA_DIAMETER_MM, GBP1_POINT_TO_POINT_MM, find_coin

ROOT = Path(__file__).resolve().parents[2]
PRODUCTS = ROOT.parent / "shared" / "corsmal" / "real" / "products"


def dodecagon(center: tuple[float, float], circumradius: float) -> np.ndarray:
    a = np.deg2rad(15.0 + 30.0 * np.arange(12))
    return np.stack([center[0] + circumradius * np.cos(a),
                     center[1] + circumradius * np.sin(a)], axis=1)


def synthetic_coin_photo(seed: int, radius: float = 22.0) -> np.ndarray:
    """A grey-white background, a red cup-like trapezoid, and a bimetallic 12-sided coin
    (brass ring, silver centre) of circumradius ``radius`` px at (150, 210), with noise."""
    rng = np.random.default_rng(seed)
    k = 8  # drawn 8× larger, then area-averaged: edge pixels get their true coverage
    img = np.full((267 * k, 200 * k, 3), (228, 226, 222), np.uint8)
    cup = np.array([[20, 40], [120, 40], [105, 235], [35, 235]], np.float64) * k
    cv2.fillPoly(img, [np.round(cup).astype(np.int32)], (30, 30, 200))
    centre = (150.0 * k + (k - 1) / 2, 210.0 * k + (k - 1) / 2)  # pixel (150, 210)'s middle
    cv2.fillPoly(img, [np.round(dodecagon(centre, radius * k)).astype(np.int32)],
                 (60, 160, 200))
    cv2.fillPoly(img, [np.round(dodecagon(centre, 0.72 * radius * k)).astype(np.int32)],
                 (165, 170, 172))
    img = cv2.resize(img, (200, 267), interpolation=cv2.INTER_AREA)
    noise = rng.normal(0.0, 4.0, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def test_the_coin_constants() -> None:
    assert GBP1_POINT_TO_POINT_MM == 23.43
    # a regular dodecagon's area is 3 R²: the same area as a circle of 22.90 mm
    assert abs(GBP1_AREA_DIAMETER_MM - 22.90) < 0.01
    assert 23.43 * math.cos(math.radians(15)) < GBP1_AREA_DIAMETER_MM < 23.43


@pytest.mark.parametrize("seed", [0, 1])
def test_a_drawn_coin_is_found_beside_a_cup_and_measured_by_area(seed: int) -> None:
    img = synthetic_coin_photo(seed)
    coin = find_coin(img)
    assert coin is not None
    assert coin.center_px == pytest.approx((150.0, 210.0), abs=1.0)
    true_d = 2 * 22.0 * math.sqrt(3 / math.pi)  # the dodecagon's area diameter
    assert coin.diameter_px == pytest.approx(true_d, rel=0.03)
    assert coin.mm_per_px() == pytest.approx(GBP1_AREA_DIAMETER_MM / true_d, rel=0.03)
    assert not coin.mask[100, 70]  # the cup is not the coin


def test_no_circle_no_coin_and_determinism() -> None:
    assert find_coin(np.full((120, 160, 3), 230, np.uint8)) is None
    img = synthetic_coin_photo(3)
    a, b = find_coin(img), find_coin(img)
    assert a is not None and b is not None
    assert a.diameter_px == b.diameter_px and np.array_equal(a.mask, b.mask)


@pytest.mark.skipif(not PRODUCTS.is_dir(), reason="../shared/corsmal/real/products absent")
def test_the_coin_of_every_real_product_photo() -> None:
    """In each photo the coin stands at the container's lower right (seen by eye); the
    area-measured diameter agrees with the Hough circle's, its blob is round (as wide as
    high) and its centre is silver-grey inside a brass ring."""
    photos = sorted(PRODUCTS.glob("*.jpg"))
    assert len(photos) >= 7
    for path in photos:
        img = cv2.imread(str(path))
        coin = find_coin(img)
        assert coin is not None, path.name
        h, w = img.shape[:2]
        assert coin.center_px[0] > 0.7 * w and coin.center_px[1] > 0.7 * h, path.name
        assert 20 < coin.diameter_px < 60, path.name
        assert coin.diameter_px == pytest.approx(coin.hough_diameter_px, rel=0.08), path.name
        ys, xs = np.nonzero(coin.mask)
        assert np.ptp(xs) + 1 == pytest.approx(np.ptp(ys) + 1, abs=2), path.name
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV).astype(float)
        cx, cy, r = coin.center_px[0], coin.center_px[1], coin.diameter_px / 2
        yy, xx = np.mgrid[0:h, 0:w]
        d = np.hypot(xx - cx, yy - cy)
        centre, ring = hsv[d < 0.35 * r], hsv[(d > 0.8 * r) & (d < 0.95 * r)]
        assert np.median(ring[:, 1]) > np.median(centre[:, 1]) + 20, path.name  # brass
