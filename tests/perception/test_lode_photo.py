"""``handover lode PHOTO``: a container's sizes from one photo and one known length."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.hand_models import models_present
from perception.lode_photo import photo_dimensions, portrait
from replay.cli import main
from replay.containers import volume_from_profile_ml
from tests.perception.revolution_views import C1, view

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal" / "real"


def _cup_from_above(elevation_deg: float) -> np.ndarray:
    """C1's silhouette from 1 m at ``elevation_deg`` above the horizontal (1500 px focal)."""
    return view(C1, elevation_deg)


def test_one_known_length_gives_the_others() -> None:
    m = np.zeros((200, 120), bool)
    m[20:140, 30:70] = True  # a side view: 120 px high, 40 px wide
    by_w = photo_dimensions(m, width_mm=30.0)
    by_h = photo_dimensions(m, height_mm=90.0)
    by_px = photo_dimensions(m, mm_per_px=0.75)
    for d, scale in ((by_w, "width"), (by_h, "height"), (by_px, "coin")):
        assert d.scale == scale and d.mm_per_px == pytest.approx(0.75)
        assert (d.height_mm, d.width_max_mm, d.width_bottom_mm) == pytest.approx((90, 30, 30))
        assert d.volume_ml == pytest.approx(math.pi * 15**2 * 90 / 1000, rel=0.03)  # a drum
        assert d.sin_elevation == 0.0 and d.tilt_deg == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="exactly one"):
        photo_dimensions(m, width_mm=30.0, height_mm=90.0)
    empty = photo_dimensions(np.zeros((10, 10), bool), width_mm=30.0)
    assert math.isnan(empty.height_mm) and empty.scale == "width"


@pytest.mark.parametrize(("elevation_deg", "volume_rel"), [(0, 0.02), (20, 0.06), (40, 0.10)])
def test_a_cup_seen_from_above_keeps_its_height(elevation_deg: float, volume_rel: float) -> None:
    """Seen from above, the silhouette is taller than the cup (the rim's far half shows):
    the rim's arc corrects it to within 5 % of C1's 119 mm from its 98 mm width. The volume
    (C1's outer frustum, 801 mL) is within 2 % from the side; from above the geometry is
    orthographic and the camera 1 m away, so the base, farther than the rim, is drawn
    smaller than the rim's scale says: −4.7 % at 20°, −8.8 % at 40°."""
    d = photo_dimensions(_cup_from_above(elevation_deg), width_mm=98.0)
    assert d.height_mm == pytest.approx(119.0, rel=0.05)
    assert d.sin_elevation == pytest.approx(math.sin(math.radians(elevation_deg)), abs=0.1)
    assert d.volume_ml == pytest.approx(volume_from_profile_ml(C1[:, 0], C1[:, 1]),
                                        rel=volume_rel)


def test_a_photo_taller_than_wide_is_segmented_in_a_canvas() -> None:
    assert portrait(np.zeros((618, 347, 3), np.uint8))  # a real container's crop
    assert not portrait(np.zeros((720, 1280, 3), np.uint8))  # a CCM frame
    assert not portrait(np.zeros((300, 300, 3), np.uint8))


def _photo(tmp_path: Path) -> tuple[Path, Path]:
    """A grey photo of C1 from 20° above and its mask as PNGs."""
    mask = _cup_from_above(20)
    img = np.full((*mask.shape, 3), 200, np.uint8)
    img[mask] = (40, 40, 200)
    photo, mask_png = tmp_path / "cup.png", tmp_path / "cup_mask.png"
    cv2.imwrite(str(photo), img)
    cv2.imwrite(str(mask_png), mask.astype(np.uint8) * 255)
    return photo, mask_png


def test_the_command_on_a_photo_with_its_mask(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    photo, mask = _photo(tmp_path)
    overlay = tmp_path / "new" / "cup_sizes.png"
    assert main(["lode", str(photo), "--mask1", str(mask), "--known-width-mm", "98",
                 "--overlay", str(overlay), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["masks"] == "given" and doc["scale"] == "width"
    assert doc["dimensions"]["height_mm"] == pytest.approx(119.0, rel=0.05)
    assert doc["dimensions"]["width_max_mm"] == pytest.approx(98.0)
    shown = cv2.imread(str(overlay))
    assert shown is not None and shown.shape[:2] == cv2.imread(str(photo)).shape[:2]
    assert main(["lode", str(photo), "--mask1", str(mask), "--known-height-mm", "119"]) == 0
    line = capsys.readouterr().out
    assert line.startswith("height 119.0 mm, width max") and "scale from the height" in line
    assert "mL" in line


def test_a_container_cut_by_the_photo_s_edge_is_warned_of(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    photo, mask = _photo(tmp_path)
    m = cv2.imread(str(mask), cv2.IMREAD_GRAYSCALE)
    ys = np.nonzero(m.any(axis=1))[0]
    cut = tmp_path / "cut.png"
    cv2.imwrite(str(cut), m[ys[0] + 20:])  # the cup's top 20 rows off the photo
    cv2.imwrite(str(tmp_path / "cut_photo.png"), cv2.imread(str(photo))[ys[0] + 20:])
    assert main(["lode", str(tmp_path / "cut_photo.png"), "--mask1", str(cut),
                 "--known-width-mm", "98", "--json"]) == 0
    out = capsys.readouterr()
    assert "warning: the container touches the photo's top edge" in out.err
    assert json.loads(out.out)["warnings"] == [out.err.strip().removeprefix("warning: ")]
    assert main(["lode", str(photo), "--mask1", str(mask), "--known-width-mm", "98"]) == 0
    assert "warning" not in capsys.readouterr().err


@pytest.mark.parametrize(("extra", "says"), [
    ([], "give --known-width-mm, --known-height-mm or --coin"),
    (["--known-width-mm", "98", "--known-height-mm", "119"], "one known length"),
    (["--known-width-mm", "-3"], "not a length"),
    (["--known-width-mm", "98", "--calib1", "c.pickle"], "--calib1: for a stereo pair"),
    (["--coin"], "no coin found"),
    (["--coin", "--overlay", "{tmp}/new/sizes.png"], "no coin found"),  # new/ taken back
    (["--known-width-mm", "98", "--overlay", "{tmp}"], "names a folder"),
])  # fmt: skip
def test_a_photo_without_one_scale_is_one_line_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:  # fmt: skip
    photo, mask = _photo(tmp_path)
    before = sorted(tmp_path.iterdir())
    argv = ["lode", str(photo), "--mask1", str(mask), *[a.format(tmp=tmp_path) for a in extra]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1, err
    assert sorted(tmp_path.iterdir()) == before


def test_a_pair_refuses_the_photo_options(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    photo, _ = _photo(tmp_path)
    assert main(["lode", str(photo), str(photo), "--coin", "--crop"]) == 2
    assert "--coin --crop: for one photo" in capsys.readouterr().err
    assert main(["lode", str(photo), str(photo)]) == 2
    assert "needs --calib1 and --calib2" in capsys.readouterr().err


@pytest.mark.skipif(not REAL.is_dir() or not models_present(),
                    reason="../shared/corsmal/real or the hand model files absent")
@pytest.mark.parametrize(("photo", "scale", "true_mm"), [
    ("containers/object_23.jpeg", ["--known-width-mm", "95"], (119.0, 95.0)),  # red cup
    ("products/red_cup.jpg", ["--coin"], (119.0, 98.0)),  # C1 and a £1 coin (held out)
])  # fmt: skip
def test_real_photos_of_the_red_cup(photo: str, scale: list[str], true_mm: tuple[float, float],
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Segmented by the tabletop weights (nobody in view) and measured: within 10 % of the
    red cups' sizes (dimensions.csv; the CCM annotation for C1). Measured 116.7 mm, and
    113.3 × 90.5 mm with the coin (benchmarks/README.md, "One photo")."""
    assert main(["lode", str(REAL / photo), *scale, "--json"]) == 0  # portrait: a canvas
    doc = json.loads(capsys.readouterr().out)
    assert doc["masks"] == "segmented" and doc["segmentation_weights"] == (
        "segmentation_tabletop.pt") and doc["canvas"] is True
    d = doc["dimensions"]
    assert d["height_mm"] == pytest.approx(true_mm[0], rel=0.10)
    assert d["width_max_mm"] == pytest.approx(true_mm[1], rel=0.10)
