"""Choose the full-resolution mask threshold of perception on a dev set, not the sample set.

    .venv/bin/python benchmarks/tune_mask_threshold.py [--dev /tmp/dev] [--out out/tune]
                                                       [--thresholds 0.3 0.4 0.5 0.6 0.7]

The dev set is rendered by the recording generator with seeds the committed
sample recordings and the training sets do not use (made when ``--dev`` does
not exist yet): 8 recordings of scenario 1 (C1–C8, pasta90, seed 11) and 4 of
scenario 2, held while pouring (C3 C5 C6 C8, water50, seed 12), 180 frames
each. For every threshold ``PerceptionConfig.fine_threshold`` the whole
pipeline runs with the tracker (``handover evaluate``'s metrics); the table
lists the medians, ``threshold.csv`` and ``threshold.png`` (median height and
width error against the threshold) are written to ``--out``. The committed
default is the threshold with the lowest median height error here.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from perception.perceive import PerceptionConfig  # noqa: E402
from pipeline.evaluate import evaluate_root  # noqa: E402
from replay.dataset import atomic_write_bytes  # noqa: E402

DEV_SETS = (
    ("C1 C2 C3 C4 C5 C6 C7 C8", "pasta90", "1", "11"),
    ("C3 C5 C6 C8", "water50", "2", "12"),
)
METRICS = ("centroid_error_mm", "width_error_pct", "height_error_pct", "volume_error_pct",
           "mass_error_g", "filling_accuracy_transparent")  # fmt: skip


def make_dev_set(root: Path, frames: int) -> None:
    """Render the dev recordings into ``root`` with ``handover synth``."""
    exe = str(Path(sys.executable).parent / "handover")
    for containers, filling, scenario, seed in DEV_SETS:
        subprocess.run([exe, "synth", "--out", str(root), "--containers", *containers.split(),
                        "--fillings", filling, "--scenarios", scenario, "--frames", str(frames),
                        "--seed", seed, "--workers", "2"], check=True)  # fmt: skip


def plot_png(rows: list[dict[str, float]]) -> bytes:
    """Median height and width error (%) against the threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [r["threshold"] for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(t, [r["height_error_pct"] for r in rows], "o-", label="height")
    ax.plot(t, [r["width_error_pct"] for r in rows], "s-", label="max width")
    ax.axhline(10, color="grey", ls="--", lw=0.8, label="target 10 %")
    ax.set_xlabel("fine-mask threshold (container probability)")
    ax.set_ylabel("median error, %")
    ax.set_title("dev set, tracker masks")
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def main() -> int:
    """Sweep the thresholds; print the table, write CSV and PNG."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dev", type=Path, default=Path("/tmp/dev"))
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "tune")
    ap.add_argument("--frames", type=int, default=180)
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.3, 0.4, 0.5, 0.6, 0.7])
    args = ap.parse_args()
    if not args.dev.exists():
        make_dev_set(args.dev, args.frames)
    rows = []
    for t in args.thresholds:
        with contextlib.redirect_stdout(io.StringIO()):
            doc = evaluate_root(args.dev, args.out / f"t{t:.2f}",
                                PerceptionConfig(fine_threshold=t), progress=False)  # fmt: skip
        s = doc["summary"]
        rows.append({"threshold": t, **{m: float(s[m]) for m in METRICS}})
        print(f"threshold {t:.2f}: " + ", ".join(f"{m} {rows[-1][m]:.3g}" for m in METRICS),
              flush=True)  # fmt: skip
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["threshold", *METRICS], lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(args.out / "threshold.csv", buf.getvalue().encode())
    atomic_write_bytes(args.out / "threshold.png", plot_png(rows))
    best = min(rows, key=lambda r: r["height_error_pct"])
    print(f"lowest median height error at threshold {best['threshold']:.2f}; "
          f"wrote {args.out}/threshold.csv, .png")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
