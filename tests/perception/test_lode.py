"""LoDE on silhouettes of known shapes of revolution, in real and synthetic cameras.

Real data: the CORSMAL reconstructions (width profiles of C1-C6) rendered into
the real CCM calibrations c1/c2 (skipped when ../shared/corsmal is absent).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.lode import LodeConfig, estimate, look_at
from perception.silhouette import render_revolution_mask
from perception.triangulation import triangulate
from replay.calibration import CameraCalibration, from_extrinsics, load_calibration
from replay.containers import volume_from_profile_ml

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal"
HAVE_REAL = (SHARED / "calibration" / "c1_calib.pickle").exists() and (
    SHARED / "containers" / "C1" / "width_profile.txt"
).exists()
K = np.array([[923.6, 0.0, 640.0], [0.0, 923.6, 360.0], [0.0, 0.0, 1.0]])


def _box_centroid(masks: list[np.ndarray], cams: list[CameraCalibration]) -> np.ndarray:
    uv = []
    for m in masks:
        ys, xs = np.nonzero(m)
        uv.append([(xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2])
    return triangulate(cams[0].projection, cams[1].projection, np.array(uv[0]), np.array(uv[1]))


def _run(profile: np.ndarray, center: np.ndarray, cams: list[CameraCalibration]):  # type: ignore[no-untyped-def]
    masks = [render_revolution_mask(profile, center, c) for c in cams]
    cen = _box_centroid(masks, cams)
    return estimate(masks[0], masks[1], cams[0].projection, cams[1].projection, cen)


@pytest.mark.skipif(not HAVE_REAL, reason="real CORSMAL data absent")
@pytest.mark.parametrize("container", ["C1", "C2", "C3", "C4", "C5", "C6"])
def test_lode_recovers_real_width_profiles_in_real_cameras(container: str) -> None:
    cams = [load_calibration(SHARED / "calibration" / f"c{i}_calib.pickle") for i in (1, 2)]
    prof = np.loadtxt(
        SHARED / "containers" / container / "width_profile.txt", delimiter=",", comments="#"
    )[:, 1:]
    # the real profile is consistent with the real cloud it came with
    cloud = np.loadtxt(next((SHARED / "containers" / container).glob("*_pc_f0.csv")), delimiter=",")
    assert abs(np.hypot(cloud[:, 0], cloud[:, 1]).max() - prof[:, 1].max()) < 0.003
    center = np.array([0.0, 0.0, -prof[0, 0]])  # standing on the board
    res = _run(prof, center, cams)
    true_h = prof[-1, 0] - prof[0, 0]
    assert res.ok
    assert abs(res.height_m - true_h) / true_h < 0.05
    assert abs(res.width_max_m - 2 * prof[:, 1].max()) / (2 * prof[:, 1].max()) < 0.05
    # radius profile, compared at the same world heights: within ~ a pixel (1.8 mm here)
    zw = res.profile_m[:, 0] + res.center_m[2]
    r_true = np.interp(zw, prof[:, 0] + center[2], prof[:, 1], left=np.nan, right=np.nan)
    assert np.nanmean(np.abs(res.profile_m[:, 1] - r_true)) < 0.001
    vol_true = volume_from_profile_ml(prof[:, 0], prof[:, 1])
    assert abs(res.volume_ml - vol_true) / vol_true < 0.10


def _stereo_pair() -> list[CameraCalibration]:
    cams = []
    for az in (-0.6, 0.5):
        eye = np.array([0.9 * np.sin(az), -0.9 * np.cos(az), 0.35])
        cams.append(from_extrinsics(K, *look_at(eye, np.array([0.0, 0.0, 0.06]))))
    return cams


@pytest.mark.parametrize(
    "name,profile",
    [
        ("cylinder", np.array([[-0.06, 0.035], [0.06, 0.035]])),
        ("cup", np.array([[-0.06, 0.03], [0.06, 0.049]])),
        ("flute", np.array([[-0.085, 0.028], [-0.08, 0.028], [-0.079, 0.004], [0.0, 0.004],
                            [0.001, 0.02], [0.085, 0.025]])),
    ],
)  # fmt: skip
def test_lode_on_synthetic_shapes_within_ten_percent(name: str, profile: np.ndarray) -> None:
    cams = _stereo_pair()
    center = np.array([0.01, -0.02, -profile[0, 0] + 0.0])
    res = _run(profile, center, cams)
    h = profile[-1, 0] - profile[0, 0]
    w = 2 * profile[:, 1].max()
    assert abs(res.height_m - h) / h < 0.10, name
    assert abs(res.width_max_m - w) / w < 0.10, name
    assert abs(res.width_top_m - 2 * profile[-1, 1]) / (2 * profile[-1, 1]) < 0.10, name
    v = volume_from_profile_ml(profile[:, 0], profile[:, 1])
    # two views cannot carve the concavity above a foot (a visual-hull limit): 20 % there
    assert abs(res.volume_ml - v) / v < (0.20 if name == "flute" else 0.10), name
    np.testing.assert_allclose(res.center_m, center, atol=0.005)
    # the cloud is centred on the container, z up
    assert abs(res.points_m[:, 2].mean()) < 0.02 and res.points_m.shape[1] == 3


def test_lode_is_deterministic_and_fails_cleanly_without_masks() -> None:
    cams = _stereo_pair()
    prof = np.array([[-0.05, 0.03], [0.05, 0.04]])
    a = _run(prof, np.array([0, 0, 0.05]), cams)
    b = _run(prof, np.array([0, 0, 0.05]), cams)
    np.testing.assert_array_equal(a.profile_m, b.profile_m)
    empty = np.zeros((720, 1280), bool)
    res = estimate(empty, empty, cams[0].projection, cams[1].projection, np.zeros(3))
    assert not res.ok and np.isnan(res.width_max_m) and res.points_m.shape == (0, 3)
    res = estimate(empty, empty, cams[0].projection, cams[1].projection, np.full(3, np.nan))
    assert not res.ok
    assert LodeConfig().dz_m == 0.002


@pytest.mark.parametrize("cid", ["C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8"])
def test_lode_on_the_true_container_shapes(cid: str) -> None:
    """The synthetic recordings' true shapes (replay.container_shape), projected into two
    CCM-like cameras 1 m away: widths, height and volume within 10 %."""
    from replay.container_shape import container_shape, width_profile_m

    shape = container_shape(cid)
    prof = width_profile_m(shape, 120)
    cams = []
    for az in (-0.7, 0.6):
        eye = np.array([1.0 * np.sin(az), -1.0 * np.cos(az), 0.45])
        cams.append(from_extrinsics(K, *look_at(eye, np.array([0.0, 0.0, 0.08]))))
    center = np.array([0.02, 0.01, shape.centroid_z_m])
    res = _run(prof, center, cams)
    h, w = shape.height_m, shape.width_max_m
    assert abs(res.height_m - h) / h < 0.10
    assert abs(res.width_max_m - w) / w < 0.10
    v = volume_from_profile_ml(prof[:, 0], prof[:, 1])
    # stemmed glasses: the two-view hull cannot carve above the foot (about +7-10 %)
    stemmed = cid in ("C5", "C6", "C8")
    assert abs(res.volume_ml - v) / v < (0.15 if stemmed else 0.10)
    np.testing.assert_allclose(res.center_m, center, atol=0.006)


def _hand_band(mask: np.ndarray, frac: tuple[float, float]) -> np.ndarray:
    """A 'hand' hiding the rows frac[0]..frac[1] of the mask's height, wider than it."""
    ys, xs = np.nonzero(mask)
    y0 = int(ys.min() + frac[0] * (ys.max() - ys.min()))
    y1 = int(ys.min() + frac[1] * (ys.max() - ys.min()))
    band = np.zeros_like(mask)
    band[y0:y1, max(xs.min() - 25, 0):xs.max() + 25] = True
    return band


def test_a_hand_across_the_middle_no_longer_cuts_the_container_in_two() -> None:
    """Occluder pixels cannot refute LoDE: with the hand band given, height, widths and
    volume come back as without a hand; without it, LoDE keeps only one side."""
    cams = _stereo_pair()
    profile = np.array([[-0.06, 0.03], [0.06, 0.045]])
    center = np.array([0.0, 0.0, 0.06])
    full = [render_revolution_mask(profile, center, c) for c in cams]
    hands = [_hand_band(m, (0.35, 0.6)) for m in full]
    seen = [m & ~h for m, h in zip(full, hands, strict=True)]
    cen = _box_centroid(full, cams)
    p1, p2 = cams[0].projection, cams[1].projection
    clear = estimate(full[0], full[1], p1, p2, cen)
    cut = estimate(seen[0], seen[1], p1, p2, cen)
    occl = estimate(seen[0], seen[1], p1, p2, cen, occluders=(hands[0], hands[1]))
    h = 0.12
    assert cut.height_m < 0.7 * h  # the hand splits the silhouette: one piece only
    assert abs(occl.height_m - h) / h < 0.05
    assert abs(occl.height_m - clear.height_m) <= 2 * LodeConfig().dz_m
    assert abs(occl.width_max_m - clear.width_max_m) < 0.003
    assert abs(occl.volume_ml - clear.volume_ml) / clear.volume_ml < 0.05
    # occluders that hide nothing change nothing
    none = np.zeros_like(full[0])
    same = estimate(full[0], full[1], p1, p2, cen, occluders=(none, none))
    np.testing.assert_array_equal(same.profile_m, clear.profile_m)


def test_an_end_behind_the_hand_is_not_measured() -> None:
    """A hand over the top of the cup: LoDE reports the part it saw, not the hand."""
    cams = _stereo_pair()
    profile = np.array([[-0.06, 0.03], [0.06, 0.045]])
    center = np.array([0.0, 0.0, 0.06])
    full = [render_revolution_mask(profile, center, c) for c in cams]
    hands = [_hand_band(m, (-0.5, 0.3)) for m in full]  # from above the rim down 30 %
    seen = [m & ~h for m, h in zip(full, hands, strict=True)]
    p1, p2 = cams[0].projection, cams[1].projection
    res = estimate(seen[0], seen[1], p1, p2, _box_centroid(full, cams),
                   occluders=(hands[0], hands[1]))  # fmt: skip
    assert res.ok and res.height_m < 0.12 * 0.85
