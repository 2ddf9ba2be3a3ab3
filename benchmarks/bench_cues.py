"""CPU cost of the appearance-independent cues (perception.cues) per stereo pair.

    .venv/bin/python benchmarks/bench_cues.py [RECORDING] [--pairs 60]

Segments the first ``--pairs`` pairs of a sample recording once (default
``recordings/demo``, 640×360 → 320×180 at the network), then times
:class:`perception.pixels.CueCombiner.apply` on them with each set of cues (process
time, one thread; the true 2D hand keypoints stand in for the detector). The epipolar
lookups are built once per recording: their cost is printed separately.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    """Run the timing (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording", nargs="?", default=str(ROOT / "recordings" / "demo"))
    ap.add_argument("--pairs", type=int, default=60)
    args = ap.parse_args()
    import torch

    from perception.cues import CueParams, StereoCue
    from perception.pixels import CueCombiner
    from perception.recording import iter_frames, open_recording
    from perception.segmentation import ContainerSegmenter

    torch.set_num_threads(1)
    rec = open_recording(args.recording)
    gt = rec.ground_truth()
    seg = ContainerSegmenter.load_default()
    projs = (rec.calibrations[0].projection, rec.calibrations[1].projection)
    pairs = []
    for f, a, b in iter_frames(rec, 0, args.pairs):
        hands = (gt.hands_px[f, 0], gt.hands_px[f, 1]) if gt is not None else (None, None)
        pairs.append((seg.segment_batch([a, b]), hands))
    shape = pairs[0][0][0].probs.shape[1:]
    t = time.process_time()
    StereoCue.build(projs, (int(shape[0]), int(shape[1])), pairs[0][0][0].scale, CueParams())
    build_ms = (time.process_time() - t) * 1000
    print(f"{rec.recording_id}: {len(pairs)} pairs, network {shape[1]}×{shape[0]}; epipolar "
          f"lookups built in {build_ms:.0f} ms CPU (once per recording)")
    for cues in (("hands",), ("table",), ("stereo",), ("hands", "stereo")):
        comb = CueCombiner(frozenset(cues), projs)
        comb.apply(*pairs[0])  # builds the lookups
        t = time.process_time()
        for segs, hands in pairs:
            comb.apply(segs, hands)
        ms = (time.process_time() - t) * 1000 / len(pairs)
        print(f"  cues {','.join(cues):13s} {ms:6.2f} ms CPU per pair")
    print(f"(load average {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
