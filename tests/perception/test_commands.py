"""The perception subcommands through the real ``handover`` script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from perception.silhouette import render_revolution_mask
from replay.calibration import from_extrinsics, write_ccm_pickle
from tests.perception.conftest import PROFILE, H, K, W, cameras, centroids

HANDOVER = Path(sys.executable).with_name("handover")


def _run(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([HANDOVER, *map(str, args)], capture_output=True, text=True, timeout=120)


def test_lode_command_on_a_stereo_pair(tmp_path: Path) -> None:
    for i, (r, t) in enumerate(cameras(), start=1):
        write_ccm_pickle(tmp_path / f"c{i}.pickle", K, r, t)
        m = render_revolution_mask(PROFILE, centroids()[0], from_extrinsics(K, r, t, W, H))
        img = np.full((H, W, 3), 40, np.uint8)
        img[m] = 200
        cv2.imwrite(str(tmp_path / f"i{i}.png"), img)
        cv2.imwrite(str(tmp_path / f"m{i}.png"), m.astype(np.uint8) * 255)
    args = [tmp_path / "i1.png", tmp_path / "i2.png", "--calib1", tmp_path / "c1.pickle",
            "--calib2", tmp_path / "c2.pickle", "--mask1", tmp_path / "m1.png",
            "--mask2", tmp_path / "m2.png"]  # fmt: skip
    out = _run("lode", *args, "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert abs(doc["dimensions"]["width_max_mm"] - 98) < 10
    assert abs(doc["dimensions"]["height_mm"] - 119) < 12
    text = _run("lode", *args)
    assert "height" in text.stdout and "mL" in text.stdout
    bad = _run("lode", *args[:6], "--mask1", tmp_path / "m1.png")
    assert bad.returncode == 2 and "--mask1/--mask2: give both" in bad.stderr
    # a hand band across the middle: cut out of the masks, given as occluders instead
    for i in (1, 2):
        m = cv2.imread(str(tmp_path / f"m{i}.png"), cv2.IMREAD_GRAYSCALE) > 127
        ys = np.flatnonzero(m.any(axis=1))
        band = np.zeros_like(m)
        band[ys[0] + (ys[-1] - ys[0]) * 2 // 5:ys[0] + (ys[-1] - ys[0]) * 3 // 5] = True
        cv2.imwrite(str(tmp_path / f"cut{i}.png"), (m & ~band).astype(np.uint8) * 255)
        cv2.imwrite(str(tmp_path / f"hand{i}.png"), band.astype(np.uint8) * 255)
    cut = [*args[:6], "--mask1", tmp_path / "cut1.png", "--mask2", tmp_path / "cut2.png"]
    halved = json.loads(_run("lode", *cut, "--json").stdout)["dimensions"]["height_mm"]
    whole = json.loads(_run("lode", *cut, "--occluder1", tmp_path / "hand1.png",
                            "--occluder2", tmp_path / "hand2.png", "--json").stdout)
    assert halved < 0.7 * 119 and abs(whole["dimensions"]["height_mm"] - 119) < 12


def test_import_estimates_command(tmp_path: Path) -> None:
    from replay.estimates import Estimates

    Estimates.empty("C1/s0_fi3_fu2_b0_l0", 3, source="vision").save(tmp_path / "e.npz")
    out = _run("import-estimates", "oracle", "--estimates", tmp_path / "e.npz",
               "--out", tmp_path / "o.npz")  # fmt: skip
    assert out.returncode == 0, out.stderr
    est = Estimates.load(tmp_path / "o.npz")
    assert est.source == "oracle" and est.filling_class == "water90"
    missing = _run("import-estimates", tmp_path / "none.csv", "--estimates", tmp_path / "e.npz",
                   "--out", tmp_path / "x.npz")  # fmt: skip
    assert missing.returncode == 2 and "none.csv: CSV not found" in missing.stderr


def test_lode_on_views_of_different_sizes(tmp_path: Path) -> None:
    """Two cameras need not film at one size: the demo recording's frame 100, view 2 at half
    size with its calibration halved, gives the same container as at full size; view 2 at
    half size with the full-size calibration is refused in one line."""
    demo = Path(__file__).resolve().parents[2] / "recordings" / "demo" / "C4"
    stem = "s0_fi0_fu0_b0_l0"
    for v in (1, 2):
        cap = cv2.VideoCapture(str(demo / "rgb" / f"{stem}_c{v}.mp4"))
        cap.set(cv2.CAP_PROP_POS_FRAMES, 100)
        ok, frame = cap.read()
        assert ok
        cv2.imwrite(str(tmp_path / f"v{v}.png"), frame)
    half = cv2.resize(frame, (frame.shape[1] // 2, frame.shape[0] // 2),
                      interpolation=cv2.INTER_AREA)  # fmt: skip
    cv2.imwrite(str(tmp_path / "v2_half.png"), half)
    doc = json.loads((demo / "calib" / f"{stem}_c2_calib.json").read_text())
    k = doc["k"]
    k[0][0], k[1][1] = k[0][0] / 2, k[1][1] / 2
    k[0][2], k[1][2] = (k[0][2] + 0.5) / 2 - 0.5, (k[1][2] + 0.5) / 2 - 0.5  # pixel centres
    doc["width_px"], doc["height_px"] = doc["width_px"] // 2, doc["height_px"] // 2
    (tmp_path / "c2_half.json").write_text(json.dumps(doc))
    calib1 = demo / "calib" / f"{stem}_c1_calib.json"
    full = _run("lode", tmp_path / "v1.png", tmp_path / "v2.png", "--calib1", calib1,
                "--calib2", demo / "calib" / f"{stem}_c2_calib.json", "--json")  # fmt: skip
    mixed = _run("lode", tmp_path / "v1.png", tmp_path / "v2_half.png", "--calib1", calib1,
                 "--calib2", tmp_path / "c2_half.json", "--json")  # fmt: skip
    assert full.returncode == 0 and mixed.returncode == 0, full.stderr + mixed.stderr
    a, b = (json.loads(r.stdout)["dimensions"] for r in (full, mixed))
    for key in ("width_max_mm", "height_mm"):
        assert abs(a[key] - b[key]) <= 0.05 * a[key], (key, a[key], b[key])
    wrong = _run("lode", tmp_path / "v1.png", tmp_path / "v2_half.png", "--calib1", calib1,
                 "--calib2", demo / "calib" / f"{stem}_c2_calib.json")  # fmt: skip
    assert wrong.returncode == 2 and wrong.stderr.count("\n") == 1
    assert "is for 640x360 images, image2 is 320x180" in wrong.stderr


def test_the_light_cli_names_the_refinements_of_the_code() -> None:
    from perception import commands
    from perception.container_masks import REAL_FOOTAGE_REFINE
    from perception.refine import REFINEMENTS

    assert commands.REFINE_CHOICES == REFINEMENTS
    assert commands.LODE_REFINE == REAL_FOOTAGE_REFINE
