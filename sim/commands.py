"""The simulator's subcommands (light module: heavy imports happen inside ``run``).

Examples::

    handover simulate recordings/sample/C1/s0_fi3_fu2_b0_l0 --estimates oracle --out out/c1
    handover simulate scripted:low --out out/low            # a scripted case, exact estimates
    handover simulate REC --estimates est.npz --out out/ns --no-safe-grasp
    handover calibrate-gripper                              # writes sim/data/gripper_effort.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from replay.cli import Command
from replay.errors import InputError


def _simulate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="recording (dataset folder, video, ROOT/C1/<stem>) "
                        "or scripted:<low|middle|covering|small_effort>")  # fmt: skip
    parser.add_argument("--estimates", default="oracle",
                        help="estimates .npz (replay.estimates), 'oracle' (from the recording's "
                             "ground truth) or 'scripted' (default: oracle)")  # fmt: skip
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--no-safe-grasp", action="store_true",
                        help="baseline: grasp at the centroid (the paper's 'No SG')")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver-iterations", type=int, default=None,
                        help="PyBullet solver iterations (default 150, the reference)")  # fmt: skip
    parser.add_argument("--effort-model", type=Path, default=None,
                        help="effort model JSON (default sim/data/gripper_effort.json)")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="convex decomposition cache (default ~/.cache/handover)")
    parser.add_argument("--no-log", action="store_true", help="write only scores.json")


@dataclasses.dataclass(frozen=True)
class SimulateInputs:
    """What ``simulate`` resolved its arguments to."""

    estimates: Any  # replay.estimates.Estimates
    true_mass_kg: float
    start_frame: int
    recording_id: str
    effort_override: float | None = None


def resolve_inputs(recording: str, estimates: str) -> SimulateInputs:
    """Resolve RECORDING and --estimates; InputError with one line when they don't fit."""
    from replay.estimates import Estimates

    if recording.startswith("scripted:"):
        from sim.scripted import CASES, scripted_case

        name = recording.split(":", 1)[1]
        if name not in CASES:
            raise InputError(f"{recording}: unknown scripted case; use one of {', '.join(CASES)}")
        case = scripted_case(name)
        est = case.estimates
        if estimates not in ("oracle", "scripted"):
            est = Estimates.load(estimates)
        return SimulateInputs(est, case.true_mass_kg, 0, est.recording_id, case.effort_override)
    from replay.dataset import GroundTruth, annotation_for, resolve_recording

    rec = resolve_recording(recording)
    row = annotation_for(rec)
    if row is None:
        raise InputError(f"{rec.annotations_csv}: no annotation row for {rec.recording_id}; "
                         "the true mass is needed to score")  # fmt: skip
    try:
        true_mass = float(row["mass_kg"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{rec.annotations_csv}: {rec.recording_id} has no mass_kg") from None
    if estimates in ("oracle", "scripted"):
        from replay.oracle import oracle_estimates

        est = oracle_estimates(rec.recording_id, GroundTruth.load(rec.ground_truth, masks=False),
                               row)  # fmt: skip
    else:
        est = Estimates.load(estimates)
        if est.recording_id and est.recording_id != rec.recording_id:
            raise InputError(f"{estimates}: estimates of {est.recording_id}, not of "
                             f"{rec.recording_id}; pass the matching file")  # fmt: skip
    start = row.get("handover_start_frame", 0)
    start_frame = int(start) if isinstance(start, int | float) and math.isfinite(start) else 0
    return SimulateInputs(est, true_mass, max(start_frame, 0), rec.recording_id)


def simulate_to_dir(
    inputs: SimulateInputs,
    out: Path,
    safe_grasp: bool = True,
    seed: int = 0,
    formats: tuple[str, ...] = ("rrd", "mcap"),
    solver_iterations: int | None = None,
    effort_model: Path | None = None,
    cache_dir: Path | None = None,
    extra_metadata: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Simulate one handover into ``out`` (run.rrd, run.mcap, scores.json); returns the
    scores document. ``extra_metadata`` is merged into the log's ``meta/run`` record."""
    from replay.dataset import atomic_write_bytes
    from replay.log import RunLog
    from sim.effort import load_effort_model
    from sim.episode import EpisodeConfig, run_episode

    cfg = EpisodeConfig(
        safe_grasp=safe_grasp,
        seed=int(seed),
        start_frame=inputs.start_frame,
        effort_override=inputs.effort_override,
        effort_model_path=effort_model,
        cache_dir=cache_dir,
        **({"solver_iterations": solver_iterations} if solver_iterations else {}),
    )
    config = {k: (str(v) if isinstance(v, Path) else v)
              for k, v in dataclasses.asdict(cfg).items()}  # fmt: skip
    model = load_effort_model(effort_model)
    metadata = {
        "config": config,
        "source": inputs.estimates.source,
        "command": "simulate",
        "effort_model": {"a": model.a, "b": model.b, "r2": model.r2, "source": model.source},
        "true_mass_kg": inputs.true_mass_kg,
        **(extra_metadata or {}),
    }
    out = Path(out)
    with RunLog(out, stem="run", recording_id=inputs.recording_id, metadata=metadata,
                seed=int(seed), formats=formats) as log:  # fmt: skip
        result = run_episode(inputs.estimates, inputs.true_mass_kg, cfg, log)
    doc = {
        "recording_id": inputs.recording_id,
        "source": inputs.estimates.source,
        "safe_grasp": cfg.safe_grasp,
        "outcome": result.outcome,
        "scores": {k: (None if math.isnan(v) else v) for k, v in result.scores.items()},
        "measurements": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                         for k, v in dataclasses.asdict(result.measurements).items()},
        "events": list(result.events),
        "n_steps": result.n_steps,
        "seed": cfg.seed,
    }  # fmt: skip
    atomic_write_bytes(out / "scores.json", (json.dumps(doc, indent=1) + "\n").encode())
    return doc


def _simulate(args: argparse.Namespace) -> int:
    inputs = resolve_inputs(str(args.recording), str(args.estimates))
    out = Path(args.out)
    doc = simulate_to_dir(
        inputs, out, safe_grasp=not args.no_safe_grasp, seed=int(args.seed),
        formats=() if args.no_log else ("rrd", "mcap"),
        solver_iterations=args.solver_iterations, effort_model=args.effort_model,
        cache_dir=args.cache_dir,
    )  # fmt: skip
    s = {k: (math.nan if v is None else v) for k, v in doc["scores"].items()}
    print(f"{inputs.recording_id}: {doc['outcome']}  psi_h={s['human_safety_1']:.3f} "
          f"psi_f={s['object_safety_1']:.3f} psi_f_measured={s['object_safety_measured_1']:.3f} "
          f"delivery={s['delivery_1']:.3f}  -> {out}")  # fmt: skip
    return 0


def _calibrate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None,
                        help="JSON to write (default sim/data/gripper_effort.json; PNG beside)")
    parser.add_argument("--n", type=int, default=25, help="number of efforts in [0.01, 1.25]")
    parser.add_argument("--solver-iterations", type=int, default=150)


def _calibrate(args: argparse.Namespace) -> int:
    from sim.calibrate import calibrate, write_calibration
    from sim.effort import DEFAULT_MODEL_PATH, PAPER_A, PAPER_B

    if args.n < 3:
        raise InputError(f"--n {args.n}: need at least 3 efforts to fit a line")
    cal = calibrate(int(args.n), int(args.solver_iterations), progress=sys.stderr.isatty())
    path = Path(args.out) if args.out is not None else DEFAULT_MODEL_PATH
    png = write_calibration(cal, path)
    print(f"ours : a = {cal.a:.3f}  b = {cal.b:.4f} N  R^2 = {cal.r2:.5f}")
    print(f"paper: a = {PAPER_A:.3f}  b = {PAPER_B:.4f} N")
    print(f"wrote {path} and {png}")
    return 0


SIMULATE = Command("simulate", "Simulate the handover of a recording from its estimates.",
                   _simulate_args, _simulate)  # fmt: skip
CALIBRATE_GRIPPER = Command(
    "calibrate-gripper",
    "Fit the gripper effort model F = a*effort + b in the simulator (the paper's experiment).",
    _calibrate_args,
    _calibrate,
)
