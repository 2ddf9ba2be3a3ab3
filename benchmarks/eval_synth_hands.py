"""The real hand detector on our synthetic recordings, against their ground truth.

    .venv/bin/python benchmarks/eval_synth_hands.py [ROOT ...] [--csv out/synth_hands.csv]

For every recording under the roots (default: the samples in ``recordings/``) the real
detector (:class:`perception.mediapipe_hands.StereoHands`, tracking as in ``perceive
--hands mediapipe``) runs over all frames; per view it counts the frames where the
ground truth has a hand in view (≥ 10 of its keypoints visible) and those where the
detector found a hand, and the median 2D error (px) of the detected keypoints against the
true projections of the same side; then the frames with a 3D hand after triangulation.
Our rendered hands are simple shapes (capsule fingers), not photographs: this measures
how far the real detector carries over to them. Prints a table and writes a CSV.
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

from replay.dataset import atomic_write_bytes  # noqa: E402


def evaluate(path: Path) -> dict[str, object]:
    """Detection counts and 2D errors of one recording."""
    from perception.hands import (
        filter_hands,
        handover_start_frame,
        holding_hand,
        triangulate_hands,
    )
    from perception.mediapipe_hands import HandModels, StereoHands
    from perception.recording import iter_frames, open_recording

    rec = open_recording(path)
    gt = rec.ground_truth(masks=False)
    assert gt is not None
    p = tuple(c.projection for c in rec.calibrations)
    stereo = StereoHands(HandModels(), p)  # type: ignore[arg-type]
    kps = []
    t = time.perf_counter()
    for _, a, b in iter_frames(rec):
        kps.append(stereo.step(a, b))
    wall = time.perf_counter() - t
    kp = np.stack(kps)  # (T, 2 views, 2 sides, 21, 3)
    n = len(kp)
    vis = gt.hands_visible[:n].sum(-1) >= 10  # (T, 2 views, 2 sides)
    found = np.isfinite(kp[..., 0]).any(-1)
    err = np.linalg.norm(kp[..., :2] - gt.hands_px[:n], axis=-1)  # (T, V, 2, 21)
    ok = found & vis
    med = float(np.nanmedian(err[ok])) if ok.any() else float("nan")
    # the same, against the nearer of the two true hands (is a miss a side swap?)
    swapped = np.linalg.norm(kp[..., :2] - gt.hands_px[:n][:, :, ::-1], axis=-1)
    near = np.minimum(np.nanmedian(err, axis=-1), np.nanmedian(swapped, axis=-1))
    found_any = found & vis.any(-1, keepdims=True)
    med_any = float(np.nanmedian(near[found_any])) if found_any.any() else float("nan")
    h3 = triangulate_hands(kp[:, 0], kp[:, 1], *p)
    # the handover start frame and the holding hand, from the true centroid with the true
    # hands (the rule itself) and with the detector's hands (triangulated, filtered)
    cen = gt.container_pose[:n, :3]
    starts = {}
    for key, hands in (("gt_hands", gt.hands_m[:n]), ("detector", filter_hands(h3))):
        holder = holding_hand(cen, hands)
        f0 = handover_start_frame(cen, holder)
        starts[f"start_{key}"] = f0
        starts[f"hand_{key}"] = ("left", "right")[holder[f0]] if f0 >= 0 else "-"
    row = rec.annotation or {}
    return {
        "recording": rec.recording_id, "frames": n,
        "gt_hand_frames_v1": int(vis[:, 0].any(-1).sum()),
        "gt_hand_frames_v2": int(vis[:, 1].any(-1).sum()),
        "found_frames_v1": int(found[:, 0].any(-1).sum()),
        "found_frames_v2": int(found[:, 1].any(-1).sum()),
        "side_hits": int(ok.sum()), "side_visible": int(vis.sum()),
        "median_err_px": round(med, 1), "median_err_nearer_hand_px": round(med_any, 1),
        "frames_3d": int(np.isfinite(h3[..., 0]).any(axis=(1, 2)).sum()),
        "start_annotated": row.get("handover_start_frame"),
        "hand_annotated": row.get("handover_hand"), **starts,
        "ms_per_pair": round(wall / max(n, 1) * 1000, 1),
        **{f"{k}": v for k, v in stereo.counts().items()},
    }  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("roots", nargs="*", type=Path)
    ap.add_argument("--csv", type=Path, default=ROOT / "out" / "synth_hands.csv")
    args = ap.parse_args()
    roots = args.roots or sorted(p for p in (ROOT / "recordings").iterdir()
                                 if (p / "annotations.csv").exists())  # fmt: skip
    rows = []
    for r in roots:
        row = evaluate(r)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(args.csv, buf.getvalue().encode())
    print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
