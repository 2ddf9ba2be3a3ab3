"""Perception accuracy against ground truth, over a dataset root or the sample set.

``ROOT`` is a dataset root (``ROOT/<container>/rgb/*_c1.mp4``) or a folder of
them (``recordings/`` holds one per sample); every recording with a
ground-truth file is perceived and compared:

* centroid error (mm): median over frames of |filtered centroid − true
  centroid| (and of the raw triangulated one);
* width / height error (%): LoDE's maximum width and height against the true
  shape's (from the ground-truth width profile);
* volume error (%): LoDE's volume against the true outer volume (and against
  the catalog capacity);
* hand keypoint error (mm): median over keypoints seen in the truth;
* filling accuracy: the final fused decision against the label the classifier
  is trained for (the filling class for transparent containers, *unknown* for
  opaque ones), overall and on transparent containers;
* mass error (g): |m̃ − m|;
* tracking failures: frames where a view lost the container, and
  re-initialisations.

Real CCM recordings (either layout, annotated by the official
``ccm_train_annotation.csv``, :mod:`replay.ccm`) have no per-frame ground
truth: they get the property metrics only (width, top width, height against
the annotated dimensions, capacity, filling, mass) with outcome
``properties_only``; centroid, hand and volume errors are n/a. A recording that
cannot be evaluated is listed with a named outcome and a warning line, and the
others go on: ``annotation_missing`` (no ground truth, no annotation row),
``missing_view``, ``unreadable``.

Writes ``evaluation.json``, ``evaluation.csv`` and ``evaluation.png`` (bar
chart) in the output folder and prints a table.

>>> summarise([])["n_recordings"]
0
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from replay.containers import CONTAINERS, filling_class, parse_ccm_name, volume_from_profile_ml
from replay.dataset import GroundTruth, atomic_write_bytes, list_recordings
from replay.errors import InputError

COLUMNS = (
    "recording_id", "container_id", "outcome", "centroid_error_mm", "centroid_raw_error_mm",
    "width_error_pct", "width_top_error_pct", "height_error_pct", "volume_error_pct",
    "capacity_error_pct",
    "hand_error_mm", "filling_true", "filling_pred", "filling_correct", "transparent",
    "mass_error_g", "lost_frames", "reinitialisations", "n_frames",
)  # fmt: skip


def find_targets(root: Path) -> list[tuple[str, Path]]:
    """(recording id, RECORDING argument) of every recording under ``root``, either layout:
    our/old ``<container>/rgb/*_c1.mp4`` roots (or a folder of them) and CCM's new
    ``<split>/view{1,2}/rgb/NNNNNN.mp4`` (a CCM root or a split folder)."""
    from replay.ccm import list_split_recordings, split_dirs

    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    found: list[tuple[str, Path]] = []
    for split in split_dirs(root):
        found += [(r.recording_id, r.split_dir / r.index) for r in list_split_recordings(split)]
    try:
        found += [(r.recording_id, r.root / r.container_id / r.stem)
                  for r in find_recordings(root)]  # fmt: skip
    except InputError:
        if not found:
            raise InputError(f"{root}: no recordings (expected <container>/rgb/*_c1.mp4 or "
                             "<split>/view1/rgb/NNNNNN.mp4)") from None
    return found


def find_recordings(root: Path) -> list[Any]:
    """Recordings under ``root``: itself a dataset root, or folders of dataset roots."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    found = list_recordings(root)
    if not found:
        for sub in sorted(p for p in root.iterdir() if p.is_dir()):
            found.extend(list_recordings(sub))
    if not found:
        raise InputError(f"{root}: no recordings (expected <container>/rgb/*_c1.mp4)")
    return found


def _pct(est: float, true: float) -> float:
    if not (math.isfinite(est) and math.isfinite(true)) or true == 0:
        return math.nan
    return 100.0 * abs(est - true) / true


def _median_norm_mm(a: np.ndarray, b: np.ndarray) -> float:
    d = np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d) * 1000) if d.size else math.nan


def skipped_row(rec_id: str, outcome: str) -> dict[str, Any]:
    """The row of a recording that could not be evaluated (every metric n/a)."""
    row: dict[str, Any] = {k: math.nan for k in COLUMNS}
    row.update(recording_id=rec_id, container_id="", outcome=outcome, filling_true="",
               filling_pred="", filling_correct=False, transparent=False, lost_frames=0,
               reinitialisations=0, n_frames=0)  # fmt: skip
    return row


def property_metrics(rec_id: str, container_id: str, est: Any,
                     annotation: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """The metrics of a recording without per-frame ground truth (a real CCM recording):
    dimensions, capacity, filling and mass against its annotation row; the rest n/a."""
    spec = CONTAINERS.get(container_id)
    row = annotation

    def val(key: str) -> float:
        v = row.get(key)
        return float(v) if isinstance(v, int | float) and math.isfinite(v) else math.nan

    top, bottom = val("width_top_m"), val("width_bottom_m")
    ftype, level = str(row.get("filling_type", "none")), val("filling_level")
    transparent = bool(spec.transparent) if spec else False
    truth = filling_class(ftype, level if math.isfinite(level) else 0.0) if transparent \
        else "unknown"
    extra = est.extra or {}
    mass = val("mass_kg")
    return {
        "recording_id": rec_id, "container_id": container_id, "outcome": "properties_only",
        "centroid_error_mm": math.nan, "centroid_raw_error_mm": math.nan,
        "width_error_pct": _pct(est.width_max_m, max(top, bottom)),
        "width_top_error_pct": _pct(est.width_top_m, top),
        "height_error_pct": _pct(est.height_m, val("height_m")),
        "volume_error_pct": math.nan,
        "capacity_error_pct": _pct(est.volume_ml, val("capacity_ml")),
        "hand_error_mm": math.nan,
        "filling_true": truth, "filling_pred": est.filling_class,
        "filling_correct": est.filling_class == truth, "transparent": transparent,
        "mass_error_g": abs(est.mass_kg - mass) * 1000 if math.isfinite(mass) else math.nan,
        "lost_frames": int(sum(extra.get("tracking_lost_frames", [0]))),
        "reinitialisations": int(sum(extra.get("tracking_reinitialisations", [0]))),
        "n_frames": int(est.n_frames),
    }  # fmt: skip


def recording_metrics(rec_id: str, container_id: str, est: Any, gt: GroundTruth,
                      annotation: dict[str, Any] | None) -> dict[str, Any]:  # fmt: skip
    """The metrics of one recording (see the module docstring)."""
    n = min(est.n_frames, gt.n_frames)
    true_c = gt.container_pose[:n, :3]
    prof = np.asarray(gt.width_profile_m)
    spec = CONTAINERS.get(container_id)
    true_w = float(2 * prof[:, 1].max()) if len(prof) else (spec.width_max_m if spec else math.nan)
    true_h = float(prof[-1, 0] - prof[0, 0]) if len(prof) else (spec.height_m if spec else math.nan)
    true_v = volume_from_profile_ml(prof[:, 0], prof[:, 1]) if len(prof) > 1 else math.nan
    row = annotation or {}
    try:
        name = parse_ccm_name(rec_id.split("/")[-1])
        ftype, level = name.filling_type, name.filling_level
    except ValueError:
        ftype, level = str(row.get("filling_type", "none")), float(row.get("filling_level", 0))
    transparent = bool(spec.transparent) if spec else False
    truth = filling_class(ftype, level) if transparent else "unknown"
    true_mass = row.get("mass_kg")
    if not isinstance(true_mass, int | float) and spec is not None:
        from replay.containers import total_mass_kg

        true_mass = total_mass_kg(spec, ftype, level)
    extra = est.extra or {}
    gt_hands = gt.hands_m[:n]
    return {
        "recording_id": rec_id,
        "container_id": container_id,
        "outcome": "evaluated",
        "centroid_error_mm": _median_norm_mm(est.centroid_m[:n], true_c),
        "centroid_raw_error_mm": _median_norm_mm(est.centroid_raw_m[:n], true_c),
        "width_error_pct": _pct(est.width_max_m, true_w),
        "width_top_error_pct": _pct(est.width_top_m, float(2 * prof[-1, 1]) if len(prof) else
                                    (spec.width_top_m if spec else math.nan)),
        "height_error_pct": _pct(est.height_m, true_h),
        "volume_error_pct": _pct(est.volume_ml, true_v),
        "capacity_error_pct": _pct(est.volume_ml, spec.capacity_ml if spec else math.nan),
        "hand_error_mm": _median_norm_mm(est.hands_m[:n], gt_hands),
        "filling_true": truth,
        "filling_pred": est.filling_class,
        "filling_correct": est.filling_class == truth,
        "transparent": transparent,
        "mass_error_g": abs(est.mass_kg - float(true_mass)) * 1000
        if isinstance(true_mass, int | float) else math.nan,
        "lost_frames": int(sum(extra.get("tracking_lost_frames", [0]))),
        "reinitialisations": int(sum(extra.get("tracking_reinitialisations", [0]))),
        "n_frames": n,
    }  # fmt: skip


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians / rates over recordings."""

    def med(key: str) -> float:
        v = np.array([r[key] for r in rows], float)
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size else math.nan

    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r.get("outcome", "evaluated")] = outcomes.get(r.get("outcome", "evaluated"), 0) + 1
    rows = [r for r in rows if r.get("outcome", "evaluated") in ("evaluated", "properties_only")]
    transparent = [r for r in rows if r["transparent"]]
    return {
        "n_recordings": len(rows),
        "outcomes": outcomes,
        "centroid_error_mm": med("centroid_error_mm"),
        "centroid_raw_error_mm": med("centroid_raw_error_mm"),
        "width_error_pct": med("width_error_pct"),
        "width_top_error_pct": med("width_top_error_pct"),
        "height_error_pct": med("height_error_pct"),
        "volume_error_pct": med("volume_error_pct"),
        "capacity_error_pct": med("capacity_error_pct"),
        "hand_error_mm": med("hand_error_mm"),
        "filling_accuracy": float(np.mean([r["filling_correct"] for r in rows]))
        if rows else math.nan,
        "filling_accuracy_transparent": float(np.mean([r["filling_correct"] for r in transparent]))
        if transparent else math.nan,
        "mass_error_g": med("mass_error_g"),
        "lost_frames": int(sum(r["lost_frames"] for r in rows)),
        "reinitialisations": int(sum(r["reinitialisations"] for r in rows)),
        "frames": int(sum(r["n_frames"] for r in rows)),
    }  # fmt: skip


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return v.item()
    return v


def table(rows: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    """A plain-text table: one line per recording, then the summary."""
    head = f"{'recording':34s} {'cen mm':>7s} {'w %':>6s} {'h %':>6s} {'V %':>6s} " \
           f"{'hand mm':>7s} {'filling':>17s} {'mass g':>7s} {'lost':>5s}"  # fmt: skip
    lines = [head, "-" * len(head)]

    def f(x: Any, p: int = 1) -> str:
        return (
            "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{p}f}"
        )

    for r in rows:
        if r.get("outcome") not in (None, "evaluated", "properties_only"):
            lines.append(f"{r['recording_id'][:34]:34s} {r['outcome']}")
            continue
        fill = f"{r['filling_pred']}{'' if r['filling_correct'] else '≠' + r['filling_true']}"
        lines.append(
            f"{r['recording_id'][:34]:34s} {f(r['centroid_error_mm']):>7s} "
            f"{f(r['width_error_pct']):>6s} {f(r['height_error_pct']):>6s} "
            f"{f(r['volume_error_pct']):>6s} {f(r['hand_error_mm']):>7s} {fill[:17]:>17s} "
            f"{f(r['mass_error_g'], 0):>7s} {r['lost_frames']:>5d}"
        )
    s = summary
    lines += ["-" * len(head), (
        f"median over {s['n_recordings']}: centroid {f(s['centroid_error_mm'])} mm "
        f"(raw {f(s['centroid_raw_error_mm'])}), width {f(s['width_error_pct'])} %, "
        f"top width {f(s['width_top_error_pct'])} %, "
        f"height {f(s['height_error_pct'])} %, volume {f(s['volume_error_pct'])} %, "
        f"hands {f(s['hand_error_mm'])} mm, filling acc {f(s['filling_accuracy'], 2)} "
        f"(transparent {f(s['filling_accuracy_transparent'], 2)}), "
        f"mass {f(s['mass_error_g'], 0)} g, "
        f"lost frames {s['lost_frames']}/{s['frames']}, re-inits {s['reinitialisations']}"
    )]  # fmt: skip
    return "\n".join(lines)


def bar_chart_png(summary: dict[str, Any], title: str) -> bytes:
    """PNG bar chart of the summary metrics against their targets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    items = [
        ("centroid mm", summary["centroid_error_mm"], 15.0),
        ("width %", summary["width_error_pct"], 10.0),
        ("height %", summary["height_error_pct"], 10.0),
        ("volume %", summary["volume_error_pct"], None),
        ("hands mm", summary["hand_error_mm"], None),
        ("filling acc %", 100 * summary["filling_accuracy"], None),
        ("transparent acc %", 100 * summary["filling_accuracy_transparent"], 70.0),
        ("mass g", summary["mass_error_g"], None),
    ]
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=100)
    vals = [v if math.isfinite(v) else 0.0 for _, v, _ in items]
    ax.bar(range(len(items)), vals, color="#4c78a8")
    for i, (_, v, target) in enumerate(items):
        if target is not None:
            ax.plot([i - 0.4, i + 0.4], [target, target], color="#e45756", lw=2)
        ax.text(i, vals[i], "n/a" if not math.isfinite(v) else f"{v:.1f}", ha="center",
                va="bottom", fontsize=8)  # fmt: skip
    ax.set_xticks(range(len(items)), [n for n, _, _ in items], rotation=20, fontsize=8)
    ax.set_title(title + "  (red: target)", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def evaluate_root(
    root: Path, out: Path, config: Any, limit: int | None = None, progress: bool = True,
    log: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Perceive every recording under ``root`` and compare with the ground truth (per-frame
    for synthetic recordings, the annotation's properties for real ones)."""
    import sys

    from perception.perceive_log import perceive_to_dir
    from perception.recording import open_recording

    targets = find_targets(root)
    targets = targets[:limit] if limit else targets
    rows: list[dict[str, Any]] = []
    for rec_id, arg in targets:
        try:
            rec = open_recording(arg)
        except InputError as exc:
            outcome = "missing_view" if "video not found" in str(exc) else "unreadable"
            print(f"warning: {rec_id}: {outcome}: {exc}", file=sys.stderr)
            rows.append(skipped_row(rec_id, outcome))
            continue
        gt = rec.ground_truth(masks=False)
        if gt is None and rec.annotation is None:
            print(f"warning: {rec_id}: annotation_missing: no ground truth and no annotation "
                  "row; not evaluated", file=sys.stderr)  # fmt: skip
            rows.append(skipped_row(rec_id, "annotation_missing"))
            continue
        sub = Path(out) / rec.recording_id.replace("/", "_")
        res, _ = perceive_to_dir(arg, sub, config, formats=("rrd", "mcap") if log else (),
                                 progress=progress)  # fmt: skip
        cid = rec.container_id or str((rec.annotation or {}).get("container_id", ""))
        if gt is not None:
            rows.append(recording_metrics(rec.recording_id, cid, res.estimates, gt,
                                          rec.annotation))  # fmt: skip
        else:
            assert rec.annotation is not None
            rows.append(property_metrics(rec.recording_id, cid, res.estimates, rec.annotation))
    if not any(r["outcome"] in ("evaluated", "properties_only") for r in rows):
        raise InputError(f"{root}: no recording could be evaluated (no ground truth or "
                         "annotation row, or unreadable: see the warnings above)")  # fmt: skip
    summary = summarise(rows)
    doc = {"root": str(root), "masks": config.masks, "summary": summary,
           "recordings": [{k: _clean(v) for k, v in r.items()} for r in rows]}  # fmt: skip
    out = Path(out)
    atomic_write_bytes(out / "evaluation.json",
                       (json.dumps({k: _clean(v) if not isinstance(v, dict | list) else v
                                    for k, v in doc.items()}, indent=1, default=_clean) + "\n"
                        ).encode())  # fmt: skip
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _clean(r[k]) for k in COLUMNS})
    atomic_write_bytes(out / "evaluation.csv", buf.getvalue().encode())
    atomic_write_bytes(out / "evaluation.png",
                       bar_chart_png(summary, f"{root} (masks: {config.masks})"))  # fmt: skip
    print(table(rows, summary))
    print(f"wrote {out}/evaluation.json, .csv, .png")
    return doc
