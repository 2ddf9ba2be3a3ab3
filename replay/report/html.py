"""The report's one self-contained HTML page: figures inlined as PNG data URIs, tables
inline, links to every PNG and CSV beside it. No script, no external resource."""

from __future__ import annotations

import base64
import dataclasses
import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from replay.episode_scores import ScoreParameters
from replay.report.challenge import CHALLENGE_TASKS

STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1400px; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
th { background: #eee; } td.l, th.l { text-align: left; }
td.ne { color: #b00; font-weight: bold; } td.no { background: #fdd; } td.yes { background: #dfd; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
code { background: #f4f4f4; padding: 0 3px; }
"""


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def table_html(rows: Sequence[Mapping[str, Any]], fields: Sequence[str],
               left: Sequence[str] = ()) -> str:  # fmt: skip
    """An HTML table of ``fields`` of ``rows`` (NE cells marked)."""
    head = "".join(f"<th class='{'l' if f in left else ''}'>{html.escape(f)}</th>" for f in fields)
    body = []
    for r in rows:
        cells = []
        for f in fields:
            v = r.get(f)
            cls = "l" if f in left else ""
            if v == "NE":
                cls = "ne"
            elif isinstance(v, bool) and f == "agrees":
                cls = "yes" if v else "no"
            cells.append(f"<td class='{cls}'>{html.escape(_fmt(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    name = html.escape(path.name)
    return (f"<figure><img src='data:image/png;base64,{data}' alt='{name}'>"
            f"<figcaption><a href='{name}'>{name}</a></figcaption></figure>")


def render_html(*, results: Path, params: ScoreParameters, rows: Sequence[Mapping[str, Any]],
                series: Sequence[tuple[str, str]], files: Mapping[str, Sequence[Path]],
                table: Sequence[Mapping[str, Any]], summary: Sequence[Mapping[str, Any]],
                counts: Sequence[Mapping[str, Any]], challenge: Sequence[Mapping[str, Any]],
                findings: Sequence[Mapping[str, Any]], out: Path) -> str:  # fmt: skip
    """The page's HTML text."""
    figs = {p.name: p for p in files["figures"]}
    p = dataclasses.asdict(params)
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>handover report</title>",
        "<link rel='icon' href='data:,'>",
        f"<style>{STYLE}</style></head><body>",
        "<h1>Handover experiment report</h1>",
        f"<p>Results folder <code>{html.escape(str(results))}</code>: {len(rows)} runs, "
        f"series {html.escape(', '.join(f'{e} {c}' for e, c in series))}. Re-scored from the "
        "logs with " + ", ".join(f"{k} = {html.escape(str(v))}" for k, v in p.items()) + ".</p>",
        "<h2>The paper's findings, ours beside</h2>",
        table_html(findings, ("finding", "ours", "paper", "agrees", "why"),
                   left=("finding", "ours", "paper", "why")),
        "<h2>Safety measures per container × filling</h2>",
    ]
    parts += [_img(figs[n]) for n in sorted(figs) if n.startswith("heatmap_")]
    parts.append("<h2>ψ_h with safe grasp against without</h2>")
    parts += [_img(figs[n]) for n in sorted(figs) if n.startswith("scatter_")]
    parts.append("<h2>Per estimator</h2>")
    parts.append(table_html(summary, list(summary[0]) if summary else [],
                            left=("estimator", "configuration")))
    paper_rows = [r for r in table if r.get("scenario") == 1
                  and r.get("container_id") in ("C7", "C8")]  # fmt: skip
    fields = ("estimator", "configuration", "container_id", "filling", "delta_m", "psi_f",
              "psi_f_meas", "delta")  # fmt: skip
    parts.append("<p>The paper's table: scenario 1, test containers C7 (beer cup) and C8 "
                 "(cocktail glass); NE = no grasp executed. Every run: "
                 "<a href='estimator_table.csv'>estimator_table.csv</a>.</p>")
    parts.append(table_html(paper_rows, fields, left=("estimator", "configuration",
                                                      "container_id", "filling")))
    parts.append("<h2>Counts</h2>")
    cfields = ["series", "runs", "delivered_delta_gt_0.9", "held_back", "delivered",
               "not_executed", "dropped", "tipped_over", "missed", "failed"]
    cfields += sorted(k for k in (counts[0] if counts else {}) if k.startswith("finding_"))
    parts.append(table_html(counts, cfields, left=("series",)))
    if "counts.png" in figs:
        parts.append(_img(figs["counts.png"]))
    parts.append("<h2>CORSMAL challenge scores the estimates allow</h2>")
    parts.append("<p>" + "; ".join(f"{k}: {html.escape(v)}" for k, v in CHALLENGE_TASKS)
                 + "; score: their mean. One row per recording (SG runs for s9, s10).</p>")
    parts.append(table_html(challenge, ("estimator", "configuration", "recordings",
                                        *(k for k, _ in CHALLENGE_TASKS), "score"),
                            left=("estimator", "configuration")))  # fmt: skip
    sweeps = [n for n in sorted(figs) if n.startswith("sweep_")]
    if sweeps:
        parts.append("<h2>Parameter sweeps</h2>")
        parts += [_img(figs[n]) for n in sweeps]
    parts.append("<h2>Runs with findings</h2>")
    flagged = [r for r in rows if r.get("n_findings")][:200]
    parts.append(table_html(flagged, ("run", "outcome", "findings", "view_command"),
                            left=("run", "outcome", "findings", "view_command")))
    failed = [r for r in rows if r.get("outcome") == "failed"]
    if failed:
        parts.append("<h2>Failed runs</h2>")
        parts.append(table_html(failed, ("run", "reason"), left=("run", "reason")))
    parts.append("<h2>Files</h2><ul>")
    for path in [*files["figures"], *files["tables"]]:
        rel = path.relative_to(out).as_posix() if path.is_relative_to(out) else str(path)
        parts.append(f"<li><a href='{html.escape(rel)}'>{html.escape(rel)}</a></li>")
    parts.append("</ul></body></html>")
    return "\n".join(parts)
