"""Hand detection on the real CCM frames against our hand-made labels.

    .venv/bin/python benchmarks/eval_real_hands.py [--out out/eval_real_hands]
    .venv/bin/python benchmarks/eval_real_hands.py --grid ccm_s2.png 480 140 760 470 3 g.png

Per image of ``../shared/corsmal/real/frames/`` labelled in
``benchmarks/labels/real_hands.json``: the real detector
(:class:`perception.mediapipe_hands.HandTracker`, fresh per image) runs two steps on the
same image — the palm search, then one tracking step that re-crops from the landmarks,
as it does on the next frame of a video — and its hands are matched to the labels
(:func:`perception.hand_eval.match_hands`). Prints a table and writes
``hands.csv`` (one row per labelled hand, plus one per unmatched detection) and
``<image>.png`` overlays (labels green: box and keypoints; detections: skeleton, red =
called right, blue = called left) and ``overview.png`` into ``--out``.

``--grid`` writes a zoomed crop with a 10 px grid (how the labels were read).
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from perception.hand_eval import keypoint_errors_px, load_labels, match_hands  # noqa: E402
from replay.dataset import atomic_write_bytes  # noqa: E402
from replay.errors import InputError, cli_main  # noqa: E402
from replay.schema import HAND_SKELETON  # noqa: E402

FRAMES = ROOT.parent / "shared" / "corsmal" / "real" / "frames"
LABELS = ROOT / "benchmarks" / "labels" / "real_hands.json"


def grid_crop(name: str, x0: int, y0: int, x1: int, y1: int, zoom: int, out: Path) -> None:
    """A zoomed crop of a real frame with a 10 px grid (labels every 50 px)."""
    import cv2

    img = cv2.imread(str(FRAMES / name))
    c = cv2.resize(img[y0:y1, x0:x1], None, fx=zoom, fy=zoom, interpolation=cv2.INTER_CUBIC)
    for x in range((x0 // 10 + 1) * 10, x1, 10):
        gx, major = (x - x0) * zoom, x % 50 == 0
        cv2.line(c, (gx, 0), (gx, c.shape[0]), (0, 255, 255) if major else (0, 160, 0), 1)
        if major:
            cv2.putText(c, str(x), (gx + 2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255))
    for y in range((y0 // 10 + 1) * 10, y1, 10):
        gy, major = (y - y0) * zoom, y % 50 == 0
        cv2.line(c, (0, gy), (c.shape[1], gy), (0, 255, 255) if major else (0, 160, 0), 1)
        if major:
            cv2.putText(c, str(y), (2, gy - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255))
    atomic_write_bytes(out, cv2.imencode(".png", c)[1].tobytes())


def detect(models, img):  # type: ignore[no-untyped-def]
    """Hands of one still image: palm search, then one tracking step."""
    from perception.mediapipe_hands import HandTracker

    tr = HandTracker(models)
    tr.step(img)
    return tr.step(img), tr


def overlay(img, labels, hands):  # type: ignore[no-untyped-def]
    import cv2

    out = img.copy()
    for lab in labels:
        b = lab.box.astype(int)
        cv2.rectangle(out, (int(b[0]), int(b[1])), (int(b[2]), int(b[3])), (0, 200, 0), 2)
        cv2.putText(out, f"{lab.side} ({lab.visibility})", (int(b[0]), int(b[1]) - 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 200, 0), 1)  # fmt: skip
        for xy in lab.keypoints.values():
            cv2.circle(out, (int(xy[0]), int(xy[1])), 5, (0, 255, 0), 1)
    for h in hands:
        colour = (0, 0, 255) if h.p_right > 0.5 else (255, 80, 0)
        kp = h.keypoints_px
        for a, b in HAND_SKELETON:
            cv2.line(out, (int(kp[a, 0]), int(kp[a, 1])), (int(kp[b, 0]), int(kp[b, 1])),
                     colour, 1, cv2.LINE_AA)  # fmt: skip
        for p in kp:
            cv2.circle(out, (int(p[0]), int(p[1])), 2, colour, -1)
        cv2.putText(out, f"{'R' if h.p_right > 0.5 else 'L'} {h.presence:.2f}",
                    (int(kp[0, 0]), int(kp[0, 1]) + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    colour, 1)  # fmt: skip
    return out


@cli_main
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "eval_real_hands")
    ap.add_argument("--labels", type=Path, default=LABELS)
    ap.add_argument("--landmark-model", choices=("full", "lite"), default="full")
    ap.add_argument("--grid", nargs=7, metavar=("IMAGE", "X0", "Y0", "X1", "Y1", "ZOOM", "OUT"))
    args = ap.parse_args()
    if args.grid:
        g = args.grid
        grid_crop(g[0], *map(int, g[1:6]), Path(g[6]))
        return 0
    if not FRAMES.is_dir():
        raise InputError(f"{FRAMES}: real frames absent (../shared/corsmal)")
    import cv2

    from perception.mediapipe_hands import HandModels

    labels = load_labels(args.labels)
    models = HandModels(landmark_model=args.landmark_model)
    rows: list[dict[str, object]] = []
    tiles = []
    print(f"{'image':18s} {'side':5s} {'visibility':9s} found called  IoU  presence  "
          f"keypoint error px (mean / max, n)")  # fmt: skip
    for name, labs in labels.items():
        img = cv2.imread(str(FRAMES / name))
        if img is None:
            raise InputError(f"{FRAMES / name}: cannot read")
        t = time.perf_counter()
        hands, tr = detect(models, img)
        ms = (time.perf_counter() - t) * 1000
        match = match_hands(labs, [h.keypoints_px for h in hands])
        for lab, j in zip(labs, match, strict=True):
            row: dict[str, object] = {"image": name, "side": lab.side,
                                      "visibility": lab.visibility, "found": j >= 0}  # fmt: skip
            if j >= 0:
                from perception.hand_geometry import box_iou, landmark_box

                h = hands[j]
                errs = keypoint_errors_px(lab, h.keypoints_px)
                row.update(called="right" if h.p_right > 0.5 else "left",
                           side_ok=(h.p_right > 0.5) == (lab.side == "right"),
                           iou=round(float(box_iou(lab.box, landmark_box(h.keypoints_px))[0]), 3),
                           presence=round(h.presence, 3),
                           kp_err_mean_px=round(float(np.mean(list(errs.values()))), 1)
                           if errs else None,
                           kp_err_max_px=round(max(errs.values()), 1) if errs else None,
                           n_keypoints=len(errs),
                           kp_errors=" ".join(f"{k}:{v:.1f}" for k, v in errs.items()))  # fmt: skip
            row["ms"] = round(ms, 1)
            rows.append(row)
            err = (f"{row['kp_err_mean_px']} / {row['kp_err_max_px']} ({row['n_keypoints']})"
                   if row.get("n_keypoints") else "-")  # fmt: skip
            print(f"{name:18s} {lab.side:5s} {lab.visibility:9s} {'yes' if j >= 0 else 'NO ':5s} "
                  f"{row.get('called', '-'):6s} {row.get('iou', '-')!s:5s} "
                  f"{row.get('presence', '-')!s:8s}  {err}")  # fmt: skip
        for j, h in enumerate(hands):
            if j not in match:
                rows.append({"image": name, "side": "", "visibility": "false positive",
                             "found": False, "presence": round(h.presence, 3),
                             "called": "right" if h.p_right > 0.5 else "left"})  # fmt: skip
                print(f"{name:18s} false positive (presence {h.presence:.2f})")
        over = overlay(img, labs, hands)
        atomic_write_bytes(args.out / f"{Path(name).stem}.png",
                           cv2.imencode(".png", over)[1].tobytes())  # fmt: skip
        small = cv2.resize(over, (640, int(over.shape[0] * 640 / over.shape[1])))
        tile = np.zeros((480, 640, 3), np.uint8)
        tile[: min(480, small.shape[0])] = small[:480]
        tiles.append(tile)
    labelled = [r for r in rows if r["visibility"] != "false positive"]
    clear = [r for r in labelled if r["visibility"] == "clear"]
    errs = [float(r["kp_err_mean_px"]) for r in labelled if r.get("kp_err_mean_px") is not None]  # type: ignore[arg-type]
    print(f"found {sum(bool(r['found']) for r in labelled)}/{len(labelled)} labelled hands "
          f"({sum(bool(r['found']) for r in clear)}/{len(clear)} clearly visible), "
          f"side right {sum(bool(r.get('side_ok')) for r in labelled)}/"
          f"{sum(bool(r['found']) for r in labelled)} found, "
          f"false positives {len(rows) - len(labelled)}, "
          f"keypoint error mean {np.mean(errs) if errs else float('nan'):.1f} px over "
          f"{len(errs)} hands")  # fmt: skip
    keys = ["image", "side", "visibility", "found", "called", "side_ok", "iou", "presence",
            "kp_err_mean_px", "kp_err_max_px", "n_keypoints", "kp_errors", "ms"]  # fmt: skip
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(args.out / "hands.csv", buf.getvalue().encode())
    rows_img = [np.concatenate(tiles[i : i + 3], axis=1) for i in range(0, len(tiles), 3)
                if len(tiles[i : i + 3]) == 3]  # fmt: skip
    if rows_img:
        grid = np.concatenate(rows_img, axis=0)
        atomic_write_bytes(args.out / "overview.png", cv2.imencode(".png", grid)[1].tobytes())
    print(f"wrote {args.out}/hands.csv, overlays and overview.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
