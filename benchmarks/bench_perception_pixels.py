"""Time the pixel stages per 1280x720 stereo pair (segmentation, tracking, filling).

Frames: the first frames of a sample recording when one exists (real decoded
video), else frames rendered by the recording generator and upscaled. Reports
CPU milliseconds (process time, all threads) per stereo pair for each part,
the baseline being the downscale of both frames alone (the cheapest thing any
pipeline must do), and
the share of a 100 ms budget (10 pairs/s)::

    .venv/bin/python benchmarks/bench_perception_pixels.py [--threads 2] [--pairs 60]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def _now() -> float:
    """Process CPU time (all threads), s: steadier than wall time on a shared machine."""
    return time.process_time()


def _frames(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    from replay.dataset import list_recordings

    root = Path("recordings")
    recs = list_recordings(root / "demo") or list_recordings(root)
    if recs:
        from perception.recording import iter_frames, open_recording

        rec = open_recording(recs[0].video(1))
        print(f"frames: {rec.recording_id} ({rec.width_px}x{rec.height_px})")
        import cv2

        size = (1280, 720)
        print(f"  (resized to {size[0]}x{size[1]}, the CCM size)")
        return [(cv2.resize(a, size), cv2.resize(b, size)) for _, a, b in iter_frames(rec, 0, n)]
    import cv2

    from pipeline.training.synth_source import synth_frames

    x, _ = synth_frames(max(1, n // 4), seed=7, frames_per_scene=2, progress=False)
    big = [cv2.resize(f, (1280, 720)) for f in x]
    print("frames: generator renders upscaled to 1280x720")
    return [(big[i], big[i + 1]) for i in range(0, len(big) - 1, 2)]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (1 is best on a loaded 2-core machine)")
    parser.add_argument("--pairs", type=int, default=60)
    args = parser.parse_args(argv)
    import torch

    from perception.filling.model import square_crop
    from perception.pixels import PixelStage
    from perception.segmentation import downscale, scale_for

    torch.set_num_threads(args.threads)
    pairs = _frames(args.pairs)
    stage = PixelStage.load_default()
    stage.step(*pairs[0])  # warm-up
    stage.reset()
    t0 = _now()
    for a, b in pairs:
        k = scale_for(a.shape[1])
        downscale(a, k), downscale(b, k)
    t_down = (_now() - t0) / len(pairs)
    t0 = _now()
    segs = [stage.segmenter.segment_batch([a, b]) for a, b in pairs]
    t_seg = (_now() - t0) / len(pairs)
    t0 = _now()
    tracks = []
    for s in segs:
        tracks.append([t.update(None, segmentation=s[i]) for i, t in enumerate(stage.trackers)])
    t_track = (_now() - t0) / len(pairs)
    t0 = _now()
    for (a, b), tr in zip(pairs, tracks, strict=True):
        crops = [square_crop(f, r.box_px) for f, r in zip((a, b), tr, strict=True) if not r.lost]
        if crops and stage.classifier is not None:
            stage.classifier.predict(crops)
    t_fill = (_now() - t0) / len(pairs)
    stage.reset()
    t0, w0 = _now(), time.perf_counter()
    for a, b in pairs:
        stage.step(a, b)
    t_total = (_now() - t0) / len(pairs)
    w_total = (time.perf_counter() - w0) / len(pairs)
    print(f"pairs {len(pairs)}, torch threads {args.threads}")
    for name, t in (("downscale (baseline)", t_down), ("segment both views", t_seg),
                    ("track both views", t_track), ("crop + classify", t_fill),
                    ("PixelStage.step total", t_total)):
        print(f"  {name:26s} {1000 * t:7.1f} CPU ms/pair  {t / t_down:6.1f}x baseline  "
              f"{100 * t / 0.1:5.1f}% of 100 ms")
    print(f"  => {1 / t_total:.1f} pairs per CPU-second for the pixel stages alone "
          f"(wall {1000 * w_total:.1f} ms/pair on this shared machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
