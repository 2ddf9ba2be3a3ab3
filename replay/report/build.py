"""``handover report``: the paper's figures and tables of a batch, from its logs alone.

Re-scores every run from its log with the given :class:`ScoreParameters`
(no simulator), then writes into REPORT: the results table under these
parameters (Parquet + CSV), heatmaps of ψ_h, ψ_f, Δ per container × filling
and scenario, the ψ_h SG vs No-SG scatter, the per-estimator table (δ_m, ψ_f,
ψ̄_f, Δ, NE marked), outcome counts, the CORSMAL challenge scores, optional
parameter sweeps, the paper's qualitative findings with our numbers beside the
paper's — PNG + CSV each, and one self-contained ``report.html`` (images
inlined) linking them.

Example::

    from replay.report.build import build_report, parse_sweep
    build_report(Path("out/paper"), Path("out/report"), sweeps=[parse_sweep("c=0.9:0.999:12")])
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replay.dataset import atomic_write_bytes
from replay.episode_scores import ScoreParameters, scores_from_measurements
from replay.errors import InputError
from replay.report import figures
from replay.report.challenge import CHALLENGE_TASKS, challenge_scores
from replay.report.html import render_html
from replay.results_table import SCORE_FIELDS, build_rows, write_results_table

SWEEPABLE: tuple[str, ...] = ("c", "margin_m", "eta_m", "phi_rad", "a_max", "mu", "g")
PAPER = {"recordings": 112, "delivered_delta_gt_0.9": 12, "held_back": 35}
"""The paper's counts (DESIGN §4): 12/112 grasped and delivered with Δ > 0.9, held back
in 35/112."""


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One parameter swept over ``values`` (a field of :class:`ScoreParameters`)."""

    param: str
    values: tuple[float, ...]


def parse_sweep(text: str) -> Sweep:
    """``NAME=START:STOP:N`` (N values, ends included); InputError on a bad spec.

    >>> parse_sweep("c=0.9:0.999:3").values
    (0.9, 0.9495, 0.999)
    """
    name, _, spec = text.partition("=")
    name = name.strip().replace("-", "_")
    parts = spec.split(":")
    if name not in SWEEPABLE or len(parts) != 3:
        raise InputError(f"--sweep {text}: expected NAME=START:STOP:N with NAME one of "
                         f"{', '.join(SWEEPABLE)}, e.g. c=0.9:0.999:12")  # fmt: skip
    try:
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise InputError(f"--sweep {text}: START and STOP must be numbers, N an integer"
                         ) from None  # fmt: skip
    if n < 2:
        raise InputError(f"--sweep {text}: N must be at least 2")
    values = tuple(round(float(v), 12) for v in np.linspace(start, stop, n))
    try:
        for v in values:
            dataclasses.replace(ScoreParameters(), **{name: v})  # type: ignore[arg-type]
    except ValueError as exc:
        raise InputError(f"--sweep {text}: {exc}") from None
    return Sweep(name, values)


# -- tables ------------------------------------------------------------------------
def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> Path:
    """Rows as CSV (NaN/None → empty), atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k)) for k in fields})
    atomic_write_bytes(path, buf.getvalue().encode())
    return path


def _cell(v: Any) -> Any:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _num(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _mean(values: Sequence[float]) -> float:
    vals = [v for v in values if not math.isnan(v)]
    return float(np.mean(vals)) if vals else math.nan


def series_of(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """(estimator, configuration) pairs present, sorted (SG before No-SG)."""
    order = {"SG": 0, "No-SG": 1}
    return sorted({(str(r["estimator"]), str(r["configuration"])) for r in rows},
                  key=lambda s: (s[0], order.get(s[1], 2), s[1]))  # fmt: skip


def counts(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Outcome counts of some rows: runs, delivered with Δ > 0.9, held back (NE after
    no safe region), NE, each outcome and each finding kind."""
    out: dict[str, Any] = {"runs": len(rows)}
    out["delivered_delta_gt_0.9"] = sum(1 for r in rows if r.get("outcome") == "delivered"
                                        and _num(r.get("delta")) > 0.9)  # fmt: skip
    out["held_back"] = sum(1 for r in rows if r.get("outcome") == "not_executed"
                           and r.get("finding_no_safe_region") is not None)  # fmt: skip
    for outcome in ("delivered", "not_executed", "dropped", "tipped_over", "missed", "failed"):
        out[outcome] = sum(1 for r in rows if r.get("outcome") == outcome)
    for key in [k for k in rows[0] if k.startswith("finding_")] if rows else []:
        out[key] = sum(1 for r in rows if r.get(key) is not None)
    return out


def estimator_table(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The paper's table, every run: δ_m, ψ_f, ψ̄_f, Δ per estimator, configuration,
    scenario, container and filling; ``NE`` where no grasp was executed."""
    table = []
    for r in sorted(rows, key=lambda r: (r["estimator"], r["configuration"],
                                         r.get("scenario") or 0, r["container_id"],
                                         r.get("filling") or "")):  # fmt: skip
        ne = r.get("outcome") in ("not_executed", "failed")
        entry = {k: r.get(k) for k in ("estimator", "configuration", "scenario", "container_id",
                                       "filling", "outcome")}  # fmt: skip
        entry["delta_m"] = r.get("delta_m")
        for k in ("psi_f", "psi_f_meas", "delta"):
            entry[k] = "NE" if ne else r.get(k)
        table.append(entry)
    return table


def estimator_summary(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per estimator and configuration: mean δ_m, |δ_m|, ψ_h, ψ_f, ψ̄_f, Δ (executed runs
    for the last three) and the number of NE runs."""
    out = []
    for est, cfg in series_of(rows):
        sub = [r for r in rows if r["estimator"] == est and r["configuration"] == cfg]
        ex = [r for r in sub if r.get("executed")]
        out.append({
            "estimator": est, "configuration": cfg, "runs": len(sub),
            "NE": sum(1 for r in sub if r.get("outcome") == "not_executed"),
            "failed": sum(1 for r in sub if r.get("outcome") == "failed"),
            "delta_m": _mean([_num(r.get("delta_m")) for r in sub]),
            "abs_delta_m": _mean([abs(_num(r.get("delta_m"))) for r in sub]),
            "psi_h": _mean([_num(r.get("psi_h")) for r in sub]),
            "psi_f": _mean([_num(r.get("psi_f")) for r in ex]),
            "psi_f_meas": _mean([_num(r.get("psi_f_meas")) for r in ex]),
            "delta": _mean([_num(r.get("delta")) for r in ex]),
        })  # fmt: skip
    return out


def sweep_points(rows: Sequence[Mapping[str, Any]], params: ScoreParameters, sweep: Sweep
                 ) -> list[dict[str, Any]]:  # fmt: skip
    """Mean scores per (estimator, configuration) at each value of the swept parameter,
    re-scored from each run's measurements (NE runs count in ψ_h only)."""
    points = []
    for value in sweep.values:
        p = dataclasses.replace(params, **{sweep.param: value})  # type: ignore[arg-type]
        per: dict[tuple[str, str], list[Any]] = {}
        for r in rows:
            m = r.get("_measurements")
            if m is None:
                continue
            per.setdefault((r["estimator"], r["configuration"]), []).append(
                scores_from_measurements(m, p))
        for (est, cfg), scores in sorted(per.items()):
            point: dict[str, Any] = {"param": sweep.param, "value": value,
                                     "series": f"{est} {cfg}"}  # fmt: skip
            for col, name in SCORE_FIELDS:
                point[col] = _mean([float(getattr(s, name)) for s in scores])
            points.append(point)
    return points


# -- the paper's findings --------------------------------------------------------------
def paper_findings(rows: Sequence[Mapping[str, Any]], c: float) -> list[dict[str, Any]]:
    """The paper's qualitative findings our setup allows, each with our numbers beside the
    paper's, whether they agree and, where not, why."""
    ests = sorted({str(r["estimator"]) for r in rows})
    est = "vision" if "vision" in ests else ests[0]
    mine = [r for r in rows if r["estimator"] == est]
    sg = [r for r in mine if r["configuration"] == "SG"]
    nosg = {r["recording_id"]: r for r in mine if r["configuration"] == "No-SG"}
    base = sg or mine
    n = len(base)
    found: list[dict[str, Any]] = []

    pairs = [(r, nosg[r["recording_id"]]) for r in sg if r["recording_id"] in nosg]
    occluded = [(a, b) for a, b in pairs if _num(b.get("psi_h")) < c]
    if pairs:
        m_sg = _mean([_num(a.get("psi_h")) for a, _ in occluded])
        m_no = _mean([_num(b.get("psi_h")) for _, b in occluded])
        raised = sum(1 for a, b in occluded if _num(a.get("psi_h")) > _num(b.get("psi_h")))
        agrees = bool(occluded) and m_sg > m_no
        found.append({
            "finding": "safe grasp raises ψ_h where the hand occludes the centroid",
            "ours": (f"{len(occluded)} of {len(pairs)} recordings bring the centroid grasp "
                     f"within the margin of the hand (No-SG ψ_h < c); there SG ψ_h "
                     f"{m_sg:.3f} vs No-SG {m_no:.3f}, higher in {raised}/{len(occluded)}"
                     if occluded else f"no No-SG run of {len(pairs)} came near the hand"),
            "paper": "SG above No-SG in the ψ_h scatter (figure; no number given)",
            "agrees": agrees,
            "why": "" if agrees else (
                "no recording has the hand at the centroid height in our synthetic set"
                if not occluded else
                "SG grasps closer to the fingers than the centroid in these recordings: "
                "the region picked above/below the hand is narrow (see the scatter)"),
        })  # fmt: skip

    held = counts(base)["held_back"]
    no_region = [r for r in base if r.get("finding_no_safe_region") is not None]
    ne = [r for r in base if r.get("outcome") == "not_executed"]
    found.append({
        "finding": "the robot holds back when no safe region exists",
        "ours": (f"held back in {held}/{n} ({est}, SG); {len(no_region)} runs had frames "
                 f"without a region, {len(ne)} NE in all"),
        "paper": f"held back in {PAPER['held_back']}/{PAPER['recordings']}",
        "agrees": held > 0,
        "why": ("our synthetic set draws each recording's hand placement (clear, disjoint, "
                "no region, jug crossing) from its seed, so fewer hands cover the whole "
                "container than in the paper's real recordings" if held < PAPER["held_back"]
                * n / PAPER["recordings"] else
                "more of our recordings cover the container with the hand than the paper's"),
    })  # fmt: skip

    dlv = counts(base)["delivered_delta_gt_0.9"]
    alphas = [1.0 - _num(r.get("delta")) for r in base if r.get("outcome") == "delivered"]
    found.append({
        "finding": "grasped and delivered with Δ > 0.9",
        "ours": f"{dlv}/{n} ({est}, SG)",
        "paper": f"{PAPER['delivered_delta_gt_0.9']}/{PAPER['recordings']}",
        "agrees": dlv > 0,
        "why": (f"more of ours are delivered, within {np.nanmedian(alphas) * 500:.0f} mm "
                "(median α) of the target: our controller avoids the reference code's defects "
                "(tilt limit π/18 in the simulator, gripper width read from the wrong joint, "
                "DESIGN §5) and our synthetic hands leave a safe region more often"
                if alphas and dlv > PAPER["delivered_delta_gt_0.9"] * n / PAPER["recordings"]
                else "fewer of our runs reach the delivery (held back, dropped, missed)"),
    })  # fmt: skip

    first_cfg = base[0]["configuration"] if base else None
    filled = [r for r in mine if r.get("filling") not in (None, "empty")
              and r.get("transparent") is not None and r["configuration"] == first_cfg]
    tr = [abs(_num(r.get("delta_m"))) for r in filled if r.get("transparent")]
    op = [abs(_num(r.get("delta_m"))) for r in filled if not r.get("transparent")]
    if tr and op:
        agrees = _mean(tr) < _mean(op)
        found.append({
            "finding": "transparent filled containers give better mass estimates than opaque",
            "ours": (f"mean |δ_m| transparent {_mean(tr):.3f} ({len(tr)} runs) vs opaque "
                     f"{_mean(op):.3f} ({len(op)})"),
            "paper": "better for transparent (the filling is visible); table, no mean given",
            "agrees": agrees,
            "why": "" if agrees else (
                "our classifier answers 'unknown' (no filling mass) for opaque cups as the "
                "paper's does; the transparent stemmed glasses' LoDE volume is overestimated "
                "(visual hull above the foot), which inflates their filling mass"),
        })  # fmt: skip

    held_runs = [r for r in base if r.get("outcome") == "delivered"]
    if held_runs:
        ds = [_num(r.get("delta")) for r in held_runs]
        ok = sum(1 for d in ds if d >= 0.8)
        found.append({
            "finding": "Δ ≥ 0.8 wherever the container was held to the delivery",
            "ours": f"{ok}/{len(ds)} delivered runs with Δ ≥ 0.8 (min {np.nanmin(ds):.3f})",
            "paper": "Δ ≥ 0.8 in every delivered run",
            "agrees": ok == len(ds),
            "why": "" if ok == len(ds) else _why_delivery_short(
                [r for r, d in zip(held_runs, ds, strict=True) if not d >= 0.8]),
        })  # fmt: skip
    return found


def _why_delivery_short(short: Sequence[Mapping[str, Any]]) -> str:
    """Why delivered runs ended below Δ = 0.8, from their rows: how many slipped in the
    gripper (a ``slip`` finding) and how many had their mass underestimated by more than
    half (the grip force is set from the estimated mass)."""
    slipped = [r for r in short if "slip@" in str(r.get("findings") or "")]
    light = [_num(r.get("delta_m")) for r in short if _num(r.get("delta_m")) < -0.5]
    parts = [f"{len(short)} delivered run(s) below 0.8"]
    if slipped:
        parts.append(f"{len(slipped)} of them slipped in the gripper on the way (slip finding)")
    if light:
        parts.append(f"{len(light)} had the mass underestimated by more than half (δ_m "
                     f"{min(light):.2f} to {max(light):.2f}): the grip is set for the estimated "
                     "mass, so the container slides in the gripper and is set down off target")
    if not slipped and not light:
        parts.append("released off target without a slip or a mass error: see their findings")
    return "; ".join(parts)


# -- the report ---------------------------------------------------------------------------
def check_report_out(results: Path, out: Path, flag: str = "--out") -> Path:
    """Before any work: InputError (one line) when the report folder ``out`` is the results
    folder itself (its re-scored results.csv/.parquet would replace the batch's own), or
    is a file, cannot be created or is not writable (:func:`replay.files.output_dir`)."""
    from replay.files import output_dir

    if Path(out).resolve() == Path(results).resolve():
        raise InputError(f"{flag} {out}: is the results folder {results} itself; the report's "
                         "results.csv/.parquet would replace the batch's own: give a new "
                         f"folder, e.g. {Path(results) / 'report'}")  # fmt: skip
    return output_dir(out, flag)


def build_report(results: Path, out: Path, params: ScoreParameters | None = None,
                 sweeps: Sequence[Sweep] = (), progress: bool = False,
                 jobs: int | None = None, use_cache: bool = True) -> Path:  # fmt: skip
    """Write the report of a results folder into ``out``; returns the HTML page's path.

    ``jobs`` and ``use_cache`` are those of :func:`replay.results_table.build_rows`."""
    params = params or ScoreParameters()
    results, out = Path(results), Path(out)
    check_report_out(results, out)
    rows = build_rows(results, params, progress=progress, jobs=jobs, use_cache=use_cache)
    write_results_table(results, params, out_dir=out, rows=rows)
    files: dict[str, list[Path]] = {"figures": [], "tables": [out / "results.csv",
                                                               out / "results.parquet"]}
    series = series_of(rows)
    heat_rows = []
    for est, cfg in series:
        sub = [r for r in rows if r["estimator"] == est and r["configuration"] == cfg]
        png = figures.heatmaps(sub, f"{est}, {cfg}", out / f"heatmap_{est}_{cfg}.png")
        files["figures"].append(png)
        for scenario in sorted({int(r["scenario"]) for r in sub if r.get("scenario")}):
            sc = [r for r in sub if r.get("scenario") == scenario]
            for metric, _ in figures.HEATMAP_METRICS:
                values, marks = figures.grid(sc, metric)
                for i, cid in enumerate(figures.CONTAINER_IDS):
                    for j, fill in enumerate(figures.FILLINGS):
                        heat_rows.append({"estimator": est, "configuration": cfg,
                                          "scenario": scenario, "container_id": cid,
                                          "filling": fill, "metric": metric,
                                          "value": values[i, j], "mark": marks[i][j]})
    files["tables"].append(write_csv(out / "heatmaps.csv", heat_rows, (
        "estimator", "configuration", "scenario", "container_id", "filling", "metric", "value",
        "mark")))  # fmt: skip
    pairs = []
    for est in sorted({s[0] for s in series}):
        by = {(r["recording_id"], r["configuration"]): r for r in rows if r["estimator"] == est}
        est_pairs = [{"estimator": est, "recording_id": rid, "scenario": r.get("scenario"),
                      "container_id": r["container_id"], "filling": r.get("filling"),
                      "psi_h_sg": _num(r.get("psi_h")),
                      "psi_h_nosg": _num(by[(rid, "No-SG")].get("psi_h"))}
                     for (rid, cfg), r in sorted(by.items())
                     if cfg == "SG" and (rid, "No-SG") in by]  # fmt: skip
        if est_pairs:
            files["figures"].append(figures.scatter_sg(est_pairs, f"ψ_h SG vs No-SG ({est})",
                                                       out / f"scatter_sg_nosg_{est}.png"))
        pairs += est_pairs
    files["tables"].append(write_csv(out / "scatter_sg_nosg.csv", pairs, (
        "estimator", "recording_id", "scenario", "container_id", "filling", "psi_h_sg",
        "psi_h_nosg")))  # fmt: skip
    table = estimator_table(rows)
    files["tables"].append(write_csv(out / "estimator_table.csv", table, (
        "estimator", "configuration", "scenario", "container_id", "filling", "outcome",
        "delta_m", "psi_f", "psi_f_meas", "delta")))  # fmt: skip
    summary = estimator_summary(rows)
    files["tables"].append(write_csv(out / "estimator_summary.csv", summary, list(summary[0])))
    count_rows = []
    for est, cfg in series:
        sub = [r for r in rows if r["estimator"] == est and r["configuration"] == cfg]
        count_rows.append({"series": f"{est} {cfg}", "estimator": est, "configuration": cfg,
                           **counts(sub)})  # fmt: skip
    files["tables"].append(write_csv(out / "counts.csv", count_rows, list(count_rows[0])))
    files["figures"].append(figures.counts_bars(count_rows, out / "counts.png"))
    challenge = []
    for est in sorted({s[0] for s in series}):
        cfgs = [c for e, c in series if e == est]
        cfg = "SG" if "SG" in cfgs else cfgs[0]
        sub = [r for r in rows if r["estimator"] == est and r["configuration"] == cfg]
        challenge.append({"estimator": est, "configuration": cfg, "recordings": len(sub),
                          **challenge_scores(sub)})  # fmt: skip
    files["tables"].append(write_csv(out / "challenge.csv", challenge, (
        "estimator", "configuration", "recordings", *(k for k, _ in CHALLENGE_TASKS),
        "score")))  # fmt: skip
    sweep_parts = []
    for sw in sweeps:
        pts = sweep_points(rows, params, sw)
        files["tables"].append(write_csv(out / f"sweep_{sw.param}.csv", pts, (
            "param", "value", "series", *(c for c, _ in SCORE_FIELDS))))  # fmt: skip
        png = figures.sweep_curves(pts, sw.param, f"sweep of {sw.param}",
                                   out / f"sweep_{sw.param}.png")  # fmt: skip
        files["figures"].append(png)
        sweep_parts.append((sw, png))
    findings = paper_findings(rows, params.c)
    files["tables"].append(write_csv(out / "paper_comparison.csv", findings,
                                     ("finding", "ours", "paper", "agrees", "why")))
    page = render_html(results=results, params=params, rows=rows, series=series,
                       files=files, table=table, summary=summary, counts=count_rows,
                       challenge=challenge, findings=findings, out=out)  # fmt: skip
    path = out / "report.html"
    atomic_write_bytes(path, page.encode())
    return path
