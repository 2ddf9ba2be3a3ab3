"""Procedural solids of revolution for the segmentation training
(pipeline.training.solids, ``--solids``, segmentation_data.with_solid)."""

from __future__ import annotations

import numpy as np
import pytest

from perception.single_view import silhouette_geometry
from pipeline.training.segmentation_data import PatchRecipe, training_patch, with_solid
from pipeline.training.solids import (
    KINDS,
    SolidConfig,
    _rotated,
    paste_jug,
    paste_negative,
    paste_solid,
    random_profile,
    solid_mask,
)
from pipeline.training.train_segmentation import main
from tests.pipeline.patch_checks import seeded_patches


def test_profiles_run_from_base_to_top_with_the_widest_one() -> None:
    kinds = set()
    for seed in range(60):
        z, r, kind = random_profile(np.random.default_rng(seed))
        kinds.add(kind)
        assert z[0] == 0 and z[-1] == 1 and np.all(np.diff(z) > 0)
        assert r.max() == pytest.approx(1.0) and r.min() > 0
        if kind == "bottle":
            assert r[-1] < 0.6  # a neck or cap on top, the body widest
        if kind == "stemmed":
            assert r[len(r) // 6] < 0.15  # the stem
    assert kinds == set(KINDS)


@pytest.mark.parametrize("sin_el", [0.0, 0.3, 0.5])
def test_a_cylinders_silhouette_is_the_orthographic_solid(sin_el: float) -> None:
    """A cylinder H × W seen at elevation θ: W wide and H·cos θ + W·sin θ tall, and the
    single-view geometry LoDE's evaluation uses gives its height back from the mask."""
    z = np.linspace(0, 1, 40)
    body, top = solid_mask(z, np.ones_like(z), (200, 160), (80.0, 170.0), 100.0, 60.0, sin_el)
    rows = np.nonzero(body.any(axis=1))[0]
    cols = np.nonzero(body.any(axis=0))[0]
    cos_el = np.sqrt(1 - sin_el**2)
    assert rows.size == pytest.approx(100 * cos_el + 60 * sin_el, abs=2.5)
    assert cols.size == pytest.approx(60, abs=2)
    assert top.any() == (sin_el > 0.05) and not (top & ~body).any()
    g = silhouette_geometry(body)
    if sin_el > 0:
        assert g.sin_elevation == pytest.approx(sin_el, abs=0.06)
    assert g.solid_height_px == pytest.approx(100, rel=0.05)


def _room() -> tuple[np.ndarray, np.ndarray]:
    img = np.zeros((96, 128, 3), np.uint8)
    img[:, :, 1] = 120
    img[::5] = (60, 160, 200)  # some texture for a clear solid to show through
    lab = np.zeros((96, 128), np.uint8)
    lab[20:40, 90:100] = 2  # a jug
    return img, lab


def test_a_pasted_solid_is_labelled_container_and_the_fingers_background() -> None:
    img, lab = _room()
    recipe = PatchRecipe(solids=1.0)
    patches = seeded_patches(lambda i, y, g: with_solid(i, y, g, recipe), img, lab, 3,
                             range(40))
    sizes = [int((y == 1).sum()) for _, y in patches]
    assert min(sizes) > 0 and max(sizes) > 1500 and min(sizes) < 600  # small and large
    assert all(not np.array_equal(x[y == 1], img[y == 1]) for x, y in patches)
    # fingers: skin-coloured strokes labelled background where the solid would be
    cfg = SolidConfig(p_fingers=1.0, p_clear=0.0, fill=(0.6, 0.8), aspect=(1.0, 1.5))
    f = img.astype(np.float32) / 255
    y = lab.copy()
    paste_solid(f, y, np.random.default_rng(0), cfg)
    y2 = lab.copy()
    paste_solid(img.astype(np.float32) / 255, y2,
                np.random.default_rng(0), SolidConfig(p_fingers=0.0, p_clear=0.0,
                                                      fill=(0.6, 0.8), aspect=(1.0, 1.5)))
    assert ((y2 == 1) & (y == 0)).sum() > 20


def test_without_solids_the_patch_stream_is_untouched() -> None:
    img, lab = _room()
    rng = np.random.default_rng(5)
    x, y = with_solid(img, lab, rng, PatchRecipe())
    assert x is img and y is lab
    assert rng.integers(2**62) == np.random.default_rng(5).integers(2**62)
    # and a whole patch with solids differs from one without, from the same seed
    pts = np.argwhere(lab == 2)
    a = training_patch(img, lab, pts[:0], (96, 128), np.random.default_rng(1),
                       PatchRecipe(augment=0.0, solids=1.0))
    b = training_patch(img, lab, pts[:0], (96, 128), np.random.default_rng(1),
                       PatchRecipe(augment=0.0))
    assert (a[1] == 1).any() and not (b[1] == 1).any()


def test_bad_solids_fraction_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--solids", "1.5", "--n-mini", "0", "--dr-scenes", "0",
                 "--val-synth-scenes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--solids" in err[0]


def test_a_pasted_jug_is_labelled_jug_and_comes_at_any_tilt() -> None:
    img, lab = _room()
    lab[:] = 0
    spans = []
    for seed in range(30):
        f, y = img.astype(np.float32) / 255, lab.copy()
        paste_jug(f, y, np.random.default_rng(seed), SolidConfig(p_fingers=0.0))
        assert set(np.unique(y)) <= {0, 2}
        jug = y == 2
        if jug.sum() < 50:
            continue
        body = f[jug]
        grey = body.max(axis=1) - body.min(axis=1) < 0.15  # white, shaded, or dark tape
        assert grey.mean() > 0.8
        rows, cols = np.nonzero(jug.any(axis=1))[0], np.nonzero(jug.any(axis=0))[0]
        spans.append(cols.size / rows.size)
    assert len(spans) >= 15
    assert min(spans) < 0.9 and max(spans) > 1.4  # upright and lying (pouring)


def test_negatives_are_background_in_front_of_what_they_cover() -> None:
    img = np.full((96, 128, 3), 0.5, np.float32)
    covered = 0
    for seed in range(20):
        f, y = img.copy(), np.ones((96, 128), np.uint8)  # all container behind
        paste_negative(f, y, np.random.default_rng(seed))
        drawn = np.abs(f - img).max(axis=2) > 1e-6
        assert set(np.unique(y)) <= {0, 1} and not (drawn & (y == 1)).any()
        covered += int((y == 0).sum())
    assert covered > 20 * 200


def test_tilted_drawings_come_out_turned() -> None:
    img = np.zeros((96, 128, 3), np.float32)
    lab = np.zeros((96, 128), np.uint8)

    def bar(i: np.ndarray, y: np.ndarray) -> None:  # upright, through the centre
        i[20:76, 60:68] = 1.0
        y[20:76, 60:68] = 1

    _rotated(img, lab, 90.0, bar)
    rows, cols = np.nonzero(lab.any(axis=1))[0], np.nonzero(lab.any(axis=0))[0]
    assert cols.size > 50 and rows.size < 12  # now lying
    assert np.array_equal(img[..., 0] > 0.5, lab == 1)


def test_clear_bands_and_dark_tints_draw_only_when_asked() -> None:
    """``p_clear_band`` puts a printed label on clear solids, ``p_dark_tint`` makes tinted
    ones dark; at 0 (the recipes before them) the generator gives the same patches."""
    img, lab = _room()
    f = img.astype(np.float32) / 255

    def draw(cfg: SolidConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
        x, y = f.copy(), lab.copy()
        paste_solid(x, y, np.random.default_rng(seed), cfg)
        return x, y

    shape = {"p_clear": 1.0, "p_fingers": 0.0, "fill": (0.6, 0.8), "aspect": (1.5, 2.5)}
    base = SolidConfig(**shape)  # type: ignore[arg-type]
    zero = SolidConfig(**shape, p_clear_band=0.0, p_dark_tint=0.0)  # type: ignore[arg-type]
    for seed in range(5):
        a, b = draw(base, seed), draw(zero, seed)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    banded = SolidConfig(**shape, p_clear_band=1.0)  # type: ignore[arg-type]
    changed = [not np.array_equal(draw(base, s)[0], draw(banded, s)[0]) for s in range(5)]
    assert all(changed)
    for s in range(5):  # the label is on the container: its pixels stay labelled container
        assert np.array_equal(draw(base, s)[1], draw(banded, s)[1])
    # dark glass: of tinted solids some come out far darker than the glass they replace
    dark = SolidConfig(**shape, p_dark_tint=1.0)  # type: ignore[arg-type]
    means = [(draw(base, s), draw(dark, s)) for s in range(40)]
    darker = [float(d[0][d[1] == 1].mean()) < 0.8 * float(b[0][b[1] == 1].mean())
              for b, d in means if (b[1] == 1).any()]
    assert any(darker) and not all(darker)  # only the tinted ones (30 %) are made dark
