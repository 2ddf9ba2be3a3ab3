"""One recording through perception then simulation, into one log (the ``run`` verb)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
DEMO_RECORDING = REPO / "recordings" / "demo"
"""The shipped demo recording (``handover demo``)."""


def true_mass_kg(rec: Any) -> float:
    """The recording's true total mass (annotation, else catalog + CCM name), kg; NaN if unknown."""
    from replay.containers import CONTAINERS, parse_ccm_name, total_mass_kg

    row = rec.annotation or {}
    if isinstance(row.get("mass_kg"), int | float):
        return float(row["mass_kg"])
    spec = CONTAINERS.get(rec.container_id or "")
    try:
        name = parse_ccm_name(rec.recording_id.split("/")[-1])
    except ValueError:
        return math.nan
    return total_mass_kg(spec, name.filling_type, name.filling_level) if spec else math.nan


def run_recording(
    recording: str | Path, out: Path, config: Any, safe_grasp: bool = True,
    progress: bool = True, formats: tuple[str, ...] = ("rrd", "mcap"), estimator: str = "vision",
    live: Any = None,
) -> dict[str, Any]:  # fmt: skip
    """Estimate (``estimator``, a registered name; ``config`` the PerceptionConfig of the
    vision baseline) + simulate one recording into ``out`` (run.rrd, run.mcap with the
    estimator's stages and the simulation, estimates.npz, scores.json); returns the scores
    document. ``live``: a :class:`replay.log.live.LiveConfig` to watch the run while it is
    written."""
    from perception.perceive import check_config
    from perception.recording import open_recording
    from replay.errors import InputError
    from replay.estimator import EstimatorOptions, load_estimator
    from replay.log import RunLog
    from sim.commands import write_scores_json
    from sim.episode import EpisodeConfig, run_episode

    check_config(config)  # bad options: one line before any work, no log opened
    impl = load_estimator(estimator, EstimatorOptions(seed=config.seed, progress=progress,
                                                      settings={"perception": config}))
    rec = open_recording(recording)
    if rec.annotation is None and rec.ground_truth_path is None:
        missing = next((w for w in rec.warnings if w.startswith("annotation_missing")), "")
        source = missing.split(" in ", 1)[-1].split(";", 1)[0] if missing else "the dataset"
        raise InputError(f"{source}: no annotation row for {rec.recording_id}; the true mass is "
                         "needed to score the handover: add the row, or use `handover perceive`")
    row = rec.annotation or {}
    annotated = isinstance(row.get("handover_start_frame"), int)
    start = int(row["handover_start_frame"]) if annotated else 0
    if annotated and config.max_frames is not None and start >= config.max_frames:
        raise InputError(f"--max-frames {config.max_frames}: the handover starts at frame "
                         f"{start} (the annotation); perceive at least {start + 1} frames, "
                         "or leave --max-frames out")  # fmt: skip
    cfg = EpisodeConfig(safe_grasp=safe_grasp, seed=config.seed, start_frame=start)
    mass = true_mass_kg(rec)
    meta = {"source": impl.source, "stage": "run", "safe_grasp": safe_grasp,
            "perception": {"masks": config.masks, "hands": config.hands}}  # fmt: skip
    with RunLog(out, stem="run", recording_id=rec.recording_id, metadata=meta,
                seed=config.seed, formats=formats, live=live) as log:  # fmt: skip
        est = impl.estimate(recording, log)
        if est.recording_id and est.recording_id != rec.recording_id:
            raise InputError(f"--estimator {estimator}: estimates of {est.recording_id}, "
                             f"not of {rec.recording_id}")  # fmt: skip
        est_path = est.save(out / "estimates.npz")
        start_source = "annotation" if annotated else "none"
        guess = est.extra.get("handover_start_frame")
        if not annotated and isinstance(guess, int) and guess >= 0:
            # no annotation (a real recording as it comes): the estimator's own start frame
            cfg = dataclasses.replace(cfg, start_frame=guess)
            start_source = "estimated"
        if cfg.start_frame >= est.n_frames:  # nothing left to hand over: not a fair NE
            raise InputError(f"{recording}: the handover starts at frame {cfg.start_frame} "
                             f"({start_source}), but {est.n_frames} frames were perceived; "
                             "check the videos against the annotation row")  # fmt: skip
        result = run_episode(est, mass if math.isfinite(mass) else 0.0, cfg, log)
    doc = {
        "recording_id": rec.recording_id,
        "source": est.source,
        "outcome": result.outcome,
        **({"reason": result.reason} if result.reason else {}),
        "handover_start_frame": cfg.start_frame,
        "handover_start_source": start_source,
        "scores": {k: (v if math.isfinite(v) else None) for k, v in result.scores.items()},
        "estimates": str(est_path),
        "logs": [str(p) for p in log.paths.values()],
    }
    write_scores_json(out, doc)
    return doc
