"""The committed sample set in ``recordings/``: the demo recording and one per case.

Each sample is its own dataset root holding one recording, so commands that
take a RECORDING resolve the folder directly (``handover perceive
recordings/demo``). Regenerate with ``handover synth --samples recordings/``
(deterministic: fixed specs, sizes and seed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.synth.generate import RecordingSpec, generate_batch

SAMPLE_SIZE = (640, 360)
SAMPLE_FRAMES = 210  # 7 s at 30 Hz: the whole pour-and-hand-over script, fast to perceive
SAMPLE_SEED = 2026

SAMPLES: dict[str, RecordingSpec] = {
    "demo": RecordingSpec("C4", 1, "none", 0.0, case="clear_region", container_hand="left"),
    "clear_region": RecordingSpec(
        "C5", 2, "rice", 0.9, case="clear_region", container_hand="right"
    ),
    "disjoint_regions": RecordingSpec(
        "C6", 1, "water", 0.5, case="disjoint_regions", container_hand="left"
    ),
    "no_region": RecordingSpec("C3", 1, "pasta", 0.5, case="no_region", container_hand="left"),
    "jug_crossing": RecordingSpec(
        "C8", 1, "pasta", 0.9, case="jug_crossing", container_hand="left"
    ),
}
"""Folder name → what it holds. Cases are checked from the ground truth after rendering."""
SAMPLE_GT_LOGS = frozenset({"demo"})
"""Samples committed with their ground-truth ``.rrd``/``.mcap`` (the others: ``--gt-logs``)."""


def write_samples(
    out: Path,
    gt_logs: bool = False,
    progress: bool = True,
    size: tuple[int, int] | None = None,
    n_frames: int | None = None,
    workers: int = 1,
    codec: str = "h264",
) -> dict[str, dict[str, object]]:
    """Generate every sample under ``out/<name>/`` (videos in ``codec``); returns name →
    annotation row."""
    rows: dict[str, dict[str, object]] = {}
    for name, spec in SAMPLES.items():
        logs = gt_logs or name in SAMPLE_GT_LOGS
        got = generate_batch(
            Path(out) / name,
            [spec],
            size or SAMPLE_SIZE,
            n_frames or SAMPLE_FRAMES,
            SAMPLE_SEED,
            workers=workers,
            gt_logs=logs,
            progress=progress,
            codec=codec,
        )
        rows[name] = got[0]
        write_preview(Path(out) / name)
        if name != "demo" and got[0]["case"] != name:
            print(f"synth: warning: sample {name} shows {got[0]['case']}")
    return rows


def write_preview(root: Path, n_tiles: int = 5, scale: int = 3) -> Path:
    """``preview.png`` of a one-recording dataset root: ``n_tiles`` frames evenly spread,
    view 1 above view 2, each at 1/``scale`` size, with the true masks outlined
    (container green, jug magenta)."""
    import av
    from PIL import Image

    from replay.dataset import GroundTruth, atomic_write_bytes, resolve_recording
    from sim.synth.render import _edge

    rec = resolve_recording(root)
    gt = GroundTruth.load(rec.ground_truth)
    picks = np.linspace(0, gt.n_frames - 1, n_tiles + 2).round().astype(int)[1:-1]
    rows = []
    for v in (1, 2):
        with av.open(str(rec.video(v))) as box:
            frames = [f.to_ndarray(format="rgb24") for f in box.decode(video=0)]
        tiles = []
        for f in picks:
            img = frames[f].copy()
            img[_edge(gt.container_masks[f, v - 1])] = (40, 230, 60)
            img[_edge(gt.jug_masks[f, v - 1])] = (230, 40, 220)
            tiles.append(img[::scale, ::scale])
        rows.append(np.concatenate(tiles, axis=1))
    import io

    buf = io.BytesIO()
    Image.fromarray(np.concatenate(rows, axis=0)).save(buf, format="PNG", optimize=True)
    path = Path(root) / "preview.png"
    atomic_write_bytes(path, buf.getvalue())
    return path
