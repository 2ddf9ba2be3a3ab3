"""The CORSMAL challenge scores (2021–22 edition) of a set of estimates, reimplemented.

Formulas of the challenge's evaluation toolkit (Xompero et al., *The CORSMAL
benchmark for the prediction of the properties of containers*), one score per
task over N configurations, each in [0, 1]:

* s1 filling level, s2 filling type: the support-weighted average F1 score;
* s3 capacity, s7 container mass: (1/N) Σ exp(−|ẽ − e| / e)  ("type 1");
* s4 width at the top, s5 width at the bottom, s6 height:
  (1/N) Σ max(0, 1 − |ẽ − e| / e), 1 when both are 0  ("type 2");
* s8 filling mass: (1/N) Σ exp(−ε), ε = |ẽ − e| / e, ε = ẽ (grams) when e = 0,
  ε = 0 when both are 0  ("type 3");
* s9 object safety: the mean ψ_f (NE counts 0); s10 delivery: the mean Δ (NE 0);
* the challenge score: the mean of s1…s10.

A value that was not estimated (NaN; the toolkit's −1) scores 0. Differences
from the toolkit, on purpose: s10 is a mean (the toolkit's script sums Δ), no
0.0475 offset is added to s8, filling mass is the estimator's own (the
toolkit recomputes it from level × capacity × the true density).

>>> round(type1([100.0], [100.0]), 3), round(type2([50.0], [100.0]), 3)
(1.0, 0.5)
>>> weighted_f1(["a", "a", "b"], ["a", "b", "b"])
0.6666666666666666
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from replay.containers import parse_filling_class

CHALLENGE_TASKS: tuple[tuple[str, str], ...] = (
    ("s1", "filling level (F1)"), ("s2", "filling type (F1)"), ("s3", "capacity"),
    ("s4", "width at the top"), ("s5", "width at the bottom"), ("s6", "height"),
    ("s7", "container mass"), ("s8", "filling mass"), ("s9", "object safety ψ_f"),
    ("s10", "delivery Δ"),
)  # fmt: skip


def _arrays(est: Sequence[float], true: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    e = np.asarray(est, dtype=np.float64)
    t = np.asarray(true, dtype=np.float64)
    if e.shape != t.shape:
        raise ValueError(f"estimates {e.shape} and truth {t.shape} differ in length")
    return e, t


def type1(est: Sequence[float], true: Sequence[float]) -> float:
    """(1/N) Σ exp(−|ẽ − e| / e); NaN estimates score 0 (capacity, container mass)."""
    e, t = _arrays(est, true)
    if not len(e):
        return math.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.exp(-np.abs(e - t) / t)
    return float(np.sum(np.where(np.isfinite(s), s, 0.0)) / len(e))


def type2(est: Sequence[float], true: Sequence[float]) -> float:
    """(1/N) Σ max(0, 1 − |ẽ − e| / e), 1 when both are 0; NaN scores 0 (dimensions)."""
    e, t = _arrays(est, true)
    if not len(e):
        return math.nan
    err = np.abs(e - t)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(err < t, 1.0 - err / t, 0.0)
    s = np.where((e == 0) & (t == 0), 1.0, s)
    s = np.where(np.isfinite(e) & np.isfinite(t), s, 0.0)
    return float(np.sum(s) / len(e))


def type3(est_g: Sequence[float], true_g: Sequence[float]) -> float:
    """(1/N) Σ exp(−ε), ε relative error, ε = ẽ (g) when e = 0 (filling mass, grams)."""
    e, t = _arrays(est_g, true_g)
    if not len(e):
        return math.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        eps = np.where(t != 0, np.abs(e - t) / t, np.abs(e))
    s = np.exp(-eps)
    s = np.where(np.isfinite(s), s, 0.0)
    return float(np.sum(s) / len(e))


def weighted_f1(true: Sequence[Any], pred: Sequence[Any]) -> float:
    """F1 per class averaged with the classes' true counts as weights (labels compared as
    strings)."""
    t = [str(x) for x in true]
    p = [str(x) for x in pred]
    if len(t) != len(p):
        raise ValueError("true and predicted labels differ in length")
    if not t:
        return math.nan
    total = 0.0
    for label in sorted(set(t)):
        tp = sum(1 for a, b in zip(t, p, strict=True) if a == label and b == label)
        fp = sum(1 for a, b in zip(t, p, strict=True) if a != label and b == label)
        fn = sum(1 for a, b in zip(t, p, strict=True) if a == label and b != label)
        f1 = 2 * tp / (2 * tp + fp + fn) if tp else 0.0
        total += f1 * t.count(label)
    return total / len(t)


def _split(label: Any) -> tuple[str, str]:
    """(type, level %) of a filling class; ('unknown', 'unknown') when it is not one."""
    try:
        kind, level = parse_filling_class(str(label))
    except ValueError:
        return "unknown", "unknown"
    if kind == "unknown":
        return "unknown", "unknown"
    return kind, str(round(level * 100))


def challenge_scores(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """s1…s10 and the challenge score of rows of one estimator (one row per recording;
    keys as in :mod:`replay.results_table`)."""

    def col(name: str, scale: float = 1.0) -> list[float]:
        out = []
        for r in rows:
            v = r.get(name)
            out.append(float(v) * scale if isinstance(v, int | float) else math.nan)
        return out

    est_cls = [_split(r.get("est_filling")) for r in rows]
    true_cls = [_split(r.get("true_filling") or r.get("filling")) for r in rows]
    psi_f = [float(v) if isinstance(v := r.get("psi_f"), int | float) else 0.0 for r in rows]
    delta = [float(v) if isinstance(v := r.get("delta"), int | float) else 0.0 for r in rows]
    n = max(len(rows), 1)
    s = {
        "s1": weighted_f1([c[1] for c in true_cls], [c[1] for c in est_cls]),
        "s2": weighted_f1([c[0] for c in true_cls], [c[0] for c in est_cls]),
        "s3": type1(col("est_capacity_ml"), col("true_capacity_ml")),
        "s4": type2(col("est_width_top_m"), col("true_width_top_m")),
        "s5": type2(col("est_width_bottom_m"), col("true_width_bottom_m")),
        "s6": type2(col("est_height_m"), col("true_height_m")),
        "s7": type1(col("est_container_mass_kg"), col("true_container_mass_kg")),
        "s8": type3(col("est_filling_mass_kg", 1000.0), col("true_filling_mass_kg", 1000.0)),
        "s9": float(np.sum(psi_f) / n),
        "s10": float(np.sum(delta) / n),
    }
    vals = [v for v in s.values() if not math.isnan(v)]
    s["score"] = float(np.mean(vals)) if vals else math.nan
    return s
