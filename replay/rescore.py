"""Re-score a logged episode from its raw measurements, with other parameters.

Reads only the entities in :data:`NEEDED` (no images, no point clouds), turns
them into :class:`replay.episode_scores.Measurements` and calls the same
:func:`replay.episode_scores.scores_from_measurements` the live run used —
so with default parameters the result equals the logged SCORES row.

Example::

    from replay.rescore import rescore_file
    from replay.scoring import ScoreParameters
    r = rescore_file("out/run.mcap", ScoreParameters(eta_m=0.3))
    print(r.scores.delivery_1, r.live)
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from replay import schema
from replay.episode_scores import Measurements, Scores, scores_from_measurements
from replay.errors import InputError
from replay.log import Channel, Episode, read_episode
from replay.scoring import ScoreParameters

NEEDED: dict[str, str] = {
    schema.MASSES.path: "ψ_f, ψ̄_f and δ_m (estimated and true mass)",
    schema.HAND_DISTANCE.path: "ψ_h (robot–hand distance)",
    schema.GRASP_FORCES.path: "ψ̄_f (measured normal force) and the grasp time",
    schema.DELIVERY.path: "Δ (delivery distance and tilt)",
    schema.OUTCOME.path: "whether a grasp was executed",
    schema.SCORES.path: "the live scores to compare with",
    schema.EVENTS.path: "the grasp time",
}
"""Entities rescore reads, and what each is for."""

EXECUTED_OUTCOMES: frozenset[str] = frozenset({"delivered", "dropped", "tipped_over", "missed"})
"""Outcomes after which a grasp was executed (the others are NE)."""

REQUIRED: tuple[str, ...] = (schema.MASSES.path, schema.HAND_DISTANCE.path)
"""Entities without which no score can be computed (the others may be absent: NE runs)."""

UNSIMULATED_OUTCOMES: frozenset[str] = frozenset({"invalid_estimates"})
"""Outcomes decided before the first physics step (the simulator refused the estimates):
such a run has no robot–hand distance, and every score but δ_m is NE."""


@dataclasses.dataclass(frozen=True)
class RescoreResult:
    """New scores of one log at the time of its last live SCORES row, and the live ones."""

    path: Path
    recording_id: str
    run_id: str
    measurements: Measurements
    scores: Scores
    live: Scores | None  # the last logged SCORES row (None when the log has none)
    frame: int  # where the new scores sit on the timelines (the live row's, else the end)
    t_ns: int
    outcome: str | None
    truncated: bool = False  # read with allow_truncated: the scores are of what was logged

    @property
    def matches_live(self) -> bool:
        """True when every new score equals the live one exactly (NaN equals NaN)."""
        if self.live is None:
            return False
        a, b = self.scores.as_array(), self.live.as_array()
        return bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN → None)."""

        def clean(d: dict[str, Any]) -> dict[str, Any]:
            return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in d.items()}

        return {
            "path": str(self.path), "recording_id": self.recording_id, "run_id": self.run_id,
            "frame": self.frame, "t_ns": self.t_ns, "outcome": self.outcome,
            "truncated": self.truncated,
            "scores": clean(dataclasses.asdict(self.scores)),
            "live": clean(dataclasses.asdict(self.live)) if self.live else None,
            "matches_live": self.matches_live,
            "measurements": clean(dataclasses.asdict(self.measurements)),
        }


def _vector(ch: Channel | None, field: str, row: int = -1) -> float:
    if ch is None or len(ch) == 0:
        return math.nan
    return float(np.asarray(ch.values)[row, ch.entity.fields.index(field)])


def _grasp_time_ns(ep: Episode) -> int | None:
    forces = ep.get(schema.GRASP_FORCES.path)
    if forces is not None and len(forces):
        return int(forces.times_ns[0])
    ev = ep.get(schema.EVENTS.path)
    if ev is not None:
        for t, e in zip(ev.times_ns, ev.values, strict=True):
            if e.name == "grasp":
                return int(t)
    return None


def measurements_from_episode(ep: Episode) -> Measurements:
    """The raw measurements of an episode; InputError naming a missing needed entity."""
    masses = ep.require(schema.MASSES, "ψ_f and δ_m (estimated and true mass)")
    outcome = ep.get(schema.OUTCOME.path)
    final = str(outcome.values[-1]) if outcome is not None and len(outcome) else None
    dist = ep.get(schema.HAND_DISTANCE.path)
    if dist is None and final not in UNSIMULATED_OUTCOMES:
        dist = ep.require(schema.HAND_DISTANCE, "ψ_h (robot–hand distance)")
    d = (np.empty(0) if dist is None else
         np.asarray(dist.values, dtype=np.float64)[:, schema.HAND_DISTANCE.fields.index("min_m")])
    grasp_ns = _grasp_time_ns(ep)
    executed = final in EXECUTED_OUTCOMES if final is not None else grasp_ns is not None
    at_grasp = math.nan
    if grasp_ns is not None and dist is not None:
        before = np.flatnonzero(np.asarray(dist.times_ns) <= grasp_ns)
        at_grasp = float(d[before[-1]]) if before.size else math.nan
    forces = ep.get(schema.GRASP_FORCES.path)
    delivery = ep.get(schema.DELIVERY.path)
    if executed and not ep.truncated:  # a grasp happened: its measurements must be there
        # (a log cut after the grasp lacks them: those scores are not measured, NE)
        ep.require(schema.GRASP_FORCES, "ψ̄_f (measured normal force)")
        ep.require(schema.DELIVERY, "Δ (delivery distance and tilt)")
    return Measurements(
        estimated_mass_kg=_vector(masses, "estimated_kg"),
        true_mass_kg=_vector(masses, "true_kg"),
        min_hand_distance_m=float(np.nanmin(d)) if np.isfinite(d).any() else math.nan,
        grasp_hand_distance_m=at_grasp,
        measured_force_n=_vector(forces, "measured_n"),
        delivery_distance_m=_vector(delivery, "distance_m"),
        delivery_tilt_rad=_vector(delivery, "tilt_rad"),
        executed=executed,
    )


def rescore_episode(ep: Episode, params: ScoreParameters | None = None) -> RescoreResult:
    """New scores of an episode (see the module docstring)."""
    m = measurements_from_episode(ep)
    scores = scores_from_measurements(m, params or ScoreParameters())
    live_ch = ep.get(schema.SCORES.path)
    live = None
    if live_ch is not None and len(live_ch):
        live = Scores(*(float(x) for x in np.asarray(live_ch.values)[-1]))
        frame, t_ns = int(live_ch.frames[-1]), int(live_ch.times_ns[-1])
    else:
        dist = ep.require(schema.HAND_DISTANCE)
        frame, t_ns = int(dist.frames[-1]), int(dist.times_ns[-1])
    outcome = ep.get(schema.OUTCOME.path)
    return RescoreResult(
        path=ep.path,
        recording_id=str(ep.metadata.get("recording_id", "")),
        run_id=str(ep.metadata.get("run_id", "")),
        measurements=m, scores=scores, live=live, frame=frame, t_ns=t_ns,
        outcome=str(outcome.values[-1]) if outcome is not None and len(outcome) else None,
        truncated=ep.truncated,
    )


def read_for_rescore(path: str | Path, allow_truncated: bool = False) -> Episode:
    """Read only the entities rescore needs (never images); ``allow_truncated`` reads the
    complete prefix of a log whose writer was killed."""
    return read_episode(path, entities=list(NEEDED), include_heavy=False,
                        allow_truncated=allow_truncated)


def rescore_file(path: str | Path, params: ScoreParameters | None = None) -> RescoreResult:
    """Read the needed entities of one log and re-score it; InputError on bad input."""
    ep = read_for_rescore(path)
    if not ep.channels:
        raise InputError(f"{path}: no handover entities in this log; is it a handover run log?")
    return rescore_episode(ep, params)


SCORE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("human_safety_1", "psi_h"),
    ("object_safety_1", "psi_f"),
    ("object_safety_measured_1", "psi_f_meas"),
    ("delivery_1", "delta"),
    ("mass_bias_1", "delta_m"),
)


def format_table(results: list[RescoreResult], failures: list[tuple[str, str]]) -> str:
    """Terminal table: one row per log (new scores, and whether they equal the live ones)."""
    head = ["log", "recording", "outcome", *[short for _, short in SCORE_COLUMNS], "live"]
    rows = []
    for r in results:
        vals = [getattr(r.scores, name) for name, _ in SCORE_COLUMNS]
        live = "none" if r.live is None else ("same" if r.matches_live else "differs")
        name = f"{r.path.name} (truncated)" if r.truncated else r.path.name
        rows.append([name, r.recording_id or "-", r.outcome or "-",
                     *("NE" if math.isnan(v) else f"{v:.4f}" for v in vals), live])
    for path, message in failures:
        rows.append([Path(path).name, "", "ERROR", message] + [""] * (len(head) - 4))
    widths = [max([len(h), *(len(row[i]) for row in rows if row[2] != "ERROR")])
              for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    for row in rows:
        if row[2] == "ERROR":
            lines.append(f"{row[0].ljust(widths[0])}  ERROR  {row[3]}")
        else:
            lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))
    return "\n".join(lines)
