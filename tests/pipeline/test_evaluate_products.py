"""Dimensions in mm from a side view with a coin (pipeline.evaluate_products) and the
product-photo mapping of benchmarks/eval_real_products.py (real parts skipped when
../shared/corsmal is absent)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.coin import find_coin
from pipeline.evaluate_products import (
    container_sizes_mm,
    extent_scores,
    product_scores,
    silhouette_extent_px,
)

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "corsmal"
PRODUCTS = SHARED / "real" / "products"
ANNOTATION = SHARED / "annotations" / "ccm_train_annotation.csv"


def bench_products() -> dict:
    spec = importlib.util.spec_from_file_location(
        "eval_real_products", ROOT / "benchmarks" / "eval_real_products.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.PRODUCTS


def test_a_cup_silhouette_top_and_bottom_widths() -> None:
    m = np.zeros((200, 200), bool)
    cv2.fillPoly(m.view(np.uint8), [np.array([[40, 20], [160, 20], [130, 179], [70, 179]],
                                             np.int32)], 1)
    h, top, bottom = silhouette_extent_px(m)
    assert h == 160 and top == 121
    assert 61 <= bottom <= 73  # the widest row of the bottom 15 %: 24 rows above the base
    s = product_scores(m, 0.5, (80.0, 60.5, 30.5))
    assert s["height_mm"] == 80.0 and s["err_h_pct"] == 0.0 and s["within"]
    assert s["ratio_h_mm"] == pytest.approx(80.0) and s["ratio_within"]
    small = product_scores(m, 0.4, (80.0, 60.5, 30.5))  # a coin too big: all 20 % short
    assert small["err_h_pct"] == pytest.approx(-20.0) and not small["within"]
    assert small["ratio_err_h_pct"] == pytest.approx(0.0)  # the ratio needs no scale


def test_an_empty_mask_and_no_known_size() -> None:
    s = product_scores(np.zeros((10, 10), bool), 0.5, (80.0, 60.0, 30.0))
    assert math.isnan(s["height_mm"]) and not s["within"] and not s["ratio_within"]
    assert "err_h_pct" not in extent_scores((100, 50, 40), 0.5, None)


@pytest.mark.skipif(not ANNOTATION.is_file(), reason="../shared/corsmal absent")
def test_known_sizes_from_the_official_annotation() -> None:
    sizes = container_sizes_mm(ANNOTATION)
    assert sizes["C1"] == (119.0, 98.0, 61.0)
    assert sizes["C6"] == (175.0, 49.0, 59.0)
    assert set(sizes) == {"C1", "C2", "C3", "C4", "C5", "C6", "CCM7", "CCM8", "CCM9"}


@pytest.mark.skipif(not (PRODUCTS.is_dir() and ANNOTATION.is_file()),
                    reason="../shared/corsmal absent")
def test_every_photo_is_mapped_and_the_view_allows_the_target_by_the_coin() -> None:
    """The benchmark's mapping covers every product photo; read by eye, the mapped
    containers' extents at the coin's scale are within 10 % of the annotation's sizes
    except the doubtful C2 (its height: the photo's cup is taller than CCM's C2)."""
    products = bench_products()
    sizes = container_sizes_mm(ANNOTATION)
    assert {p.stem for p in PRODUCTS.glob("*.jpg")} == set(products)
    for stem, (cid, eye_px, _why) in products.items():
        assert (cid is None) == (eye_px is None), stem
        if cid is None:
            continue
        coin = find_coin(cv2.imread(str(PRODUCTS / f"{stem}.jpg")))
        assert coin is not None, stem
        s = extent_scores(eye_px, coin.mm_per_px(), sizes[cid])
        assert s["within"] == (cid != "C2"), (stem, s["err_h_pct"], s["err_w_pct"])
