"""Figures of the report (matplotlib's object API on the Agg canvas: no global state).

Each function takes rows of :mod:`replay.results_table` and writes one PNG,
returning its path; the numbers behind every figure go to a CSV beside it
(written by :mod:`replay.report.build`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replay.containers import CONTAINERS, FEASIBLE_FILLINGS, filling_class
from replay.dataset import atomic_write_bytes

FILLINGS: tuple[str, ...] = tuple(filling_class(t, lv) for t, lv in FEASIBLE_FILLINGS)
CONTAINER_IDS: tuple[str, ...] = tuple(CONTAINERS)
HEATMAP_METRICS: tuple[tuple[str, str], ...] = (("psi_h", "ψ_h"), ("psi_f", "ψ_f"),
                                                ("delta", "Δ"))  # fmt: skip
OUTCOME_MARKS: dict[str, str] = {
    "not_executed": "NE", "dropped": "D", "tipped_over": "T", "missed": "M", "failed": "×",
}  # fmt: skip


def png_bytes(fig: Any, dpi: int = 100) -> bytes:
    """A matplotlib figure as PNG bytes at ``dpi`` (laid out tight, then closed)."""
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write_bytes(path, buf.getvalue())
    return path


def grid(rows: Sequence[Mapping[str, Any]], metric: str
         ) -> tuple[np.ndarray, list[list[str]]]:  # fmt: skip
    """(containers × fillings) values of ``metric`` (NaN where none) and marks
    (NE, D, T, M, ×, '' per cell) of rows of one scenario, configuration and estimator."""
    values = np.full((len(CONTAINER_IDS), len(FILLINGS)), np.nan)
    marks = [["" for _ in FILLINGS] for _ in CONTAINER_IDS]
    for r in rows:
        if r.get("container_id") not in CONTAINER_IDS or r.get("filling") not in FILLINGS:
            continue
        i, j = CONTAINER_IDS.index(r["container_id"]), FILLINGS.index(r["filling"])
        v = r.get(metric)
        values[i, j] = float(v) if isinstance(v, int | float) else np.nan
        marks[i][j] = OUTCOME_MARKS.get(str(r.get("outcome")), "")
    return values, marks


def heatmaps(rows: Sequence[Mapping[str, Any]], title: str, path: Path) -> Path:
    """ψ_h, ψ_f and Δ per container × filling, one row of panels per scenario; failures
    marked in the cells (NE no grasp, D dropped, T tipped over, M missed, × failed run)."""
    from matplotlib.figure import Figure

    scenarios = sorted({int(r["scenario"]) for r in rows if r.get("scenario") is not None}) or [1]
    fig = Figure(figsize=(4.2 * len(HEATMAP_METRICS), 3.6 * len(scenarios)))
    axes = fig.subplots(len(scenarios), len(HEATMAP_METRICS), squeeze=False)
    for a, scenario in enumerate(scenarios):
        sub = [r for r in rows if r.get("scenario") == scenario]
        for b, (metric, label) in enumerate(HEATMAP_METRICS):
            ax = axes[a][b]
            values, marks = grid(sub, metric)
            im = ax.imshow(np.ma.masked_invalid(values), vmin=0.0, vmax=1.0,  # type: ignore[no-untyped-call]
                           cmap="viridis",
                           aspect="auto")  # fmt: skip
            for i in range(len(CONTAINER_IDS)):
                for j in range(len(FILLINGS)):
                    v = values[i, j]
                    text = marks[i][j] or ("" if math.isnan(v) else f"{v:.2f}")
                    ax.text(j, i, text, ha="center", va="center", fontsize=6.5,
                            color="red" if marks[i][j] else ("black" if v > 0.6 else "white"))
            ax.set_xticks(range(len(FILLINGS)), FILLINGS, rotation=45, fontsize=7)
            ax.set_yticks(range(len(CONTAINER_IDS)), CONTAINER_IDS, fontsize=7)
            ax.set_title(f"scenario {scenario}: {label}", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title + "   (NE no grasp, D dropped, T tipped, M missed, × failed run)",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    return _save(fig, path)


def scatter_sg(pairs: Sequence[Mapping[str, Any]], title: str, path: Path) -> Path:
    """ψ_h with safe grasp (y) against without (x), one panel per scenario; rows of
    ``pairs`` have ``scenario``, ``container_id``, ``psi_h_sg``, ``psi_h_nosg``."""
    from matplotlib.figure import Figure

    scenarios = sorted({int(p["scenario"]) for p in pairs if p.get("scenario")}) or [1]
    fig = Figure(figsize=(4.4 * len(scenarios), 4.2))
    axes = fig.subplots(1, len(scenarios), squeeze=False)[0]
    colors = {c: f"C{i}" for i, c in enumerate(CONTAINER_IDS)}
    for ax, scenario in zip(axes, scenarios, strict=True):
        for cid in CONTAINER_IDS:
            pts = [(p["psi_h_nosg"], p["psi_h_sg"]) for p in pairs
                   if p.get("scenario") == scenario and p.get("container_id") == cid
                   and isinstance(p.get("psi_h_sg"), float)
                   and isinstance(p.get("psi_h_nosg"), float)]  # fmt: skip
            if pts:
                x, y = zip(*pts, strict=True)
                ax.scatter(x, y, s=18, color=colors[cid], label=cid, alpha=0.8)
        ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
        ax.set_xlim(-0.02, 1.02)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("ψ_h without safe grasp (No-SG)")
        ax.set_ylabel("ψ_h with safe grasp (SG)")
        ax.set_title(f"scenario {scenario}", fontsize=9)
        ax.legend(fontsize=6, loc="lower right")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def sweep_curves(points: Sequence[Mapping[str, Any]], param: str, title: str, path: Path
                 ) -> Path:  # fmt: skip
    """Mean scores against one parameter; ``points`` rows have ``value``, ``series`` and
    the mean of each score (``psi_h``, ``psi_f``, ``psi_f_meas``, ``delta``)."""
    from matplotlib.figure import Figure

    metrics = (("psi_h", "ψ_h"), ("psi_f", "ψ_f"), ("psi_f_meas", "ψ̄_f"), ("delta", "Δ"))
    fig = Figure(figsize=(4.0 * len(metrics), 3.6))
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    series = sorted({str(p["series"]) for p in points})
    for ax, (metric, label) in zip(axes, metrics, strict=True):
        for s in series:
            pts = sorted((float(p["value"]), float(p[metric])) for p in points
                         if p["series"] == s)  # fmt: skip
            if pts:
                x, y = zip(*pts, strict=True)
                ax.plot(x, y, marker="o", ms=3, label=s)
        ax.set_xlabel(param)
        ax.set_ylabel(f"mean {label}")
        ax.set_title(f"mean {label} vs {param}", fontsize=9)
        ax.legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def counts_bars(counts: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Bars of the outcome counts per estimator and configuration."""
    from matplotlib.figure import Figure

    keys = ("delivered_delta_gt_0.9", "held_back", "not_executed", "dropped", "tipped_over",
            "missed", "failed")  # fmt: skip
    fig = Figure(figsize=(8, 3.6))
    ax = fig.subplots()
    width = 0.8 / max(len(counts), 1)
    for k, c in enumerate(counts):
        xs = np.arange(len(keys)) + k * width
        ax.bar(xs, [float(c.get(key, 0)) for key in keys], width, label=str(c["series"]))
    ax.set_xticks(np.arange(len(keys)) + 0.4 - width / 2, keys, rotation=20, fontsize=7)
    ax.set_ylabel("runs")
    ax.legend(fontsize=7)
    ax.set_title("outcomes per estimator and configuration", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
