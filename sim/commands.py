"""The simulator's subcommands (light module: heavy imports happen inside ``run``).

Examples::

    handover simulate recordings/sample/C1/s0_fi3_fu2_b0_l0 --estimates oracle --out out/c1
    handover simulate scripted:low --out out/low            # a scripted case, exact estimates
    handover simulate REC --estimates est.npz --out out/ns --no-safe-grasp
    handover simulate REC --estimator vision --out out/v      # any registered estimator
    handover calibrate-gripper                   # writes out/gripper_effort.json (+ PNG)
    handover calibrate-gripper --update-committed   # rewrites sim/data/gripper_effort.json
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
from replay.log.live import add_live_args, live_config


def _simulate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="recording (dataset folder, video, ROOT/C1/<stem>) "
                        "or scripted:<low|middle|covering|small_effort>")  # fmt: skip
    parser.add_argument("--estimator", default=None, metavar="NAME",
                        help="where the estimates come from: a registered estimator "
                             "(handover.estimators: oracle, vision, csv:FILE, npz:FILE, yours; "
                             "default oracle)")  # fmt: skip
    parser.add_argument("--estimates", default=None, metavar="FILE|oracle",
                        help="alias: an estimates .npz (= --estimator npz:FILE), 'oracle', or "
                             "'scripted' for the scripted cases")  # fmt: skip
    parser.add_argument("--out", required=True, type=Path,
                        help="output folder (created): run.rrd, run.mcap, scores.json")
    parser.add_argument("--no-safe-grasp", action="store_true",
                        help="baseline: grasp at the centroid (the paper's 'No SG')")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the run's random numbers, >= 0, logged with it (default 0)")
    parser.add_argument("--solver-iterations", type=int, default=None,
                        help="PyBullet solver iterations, >= 1 (default 150, the "
                             "reference)")  # fmt: skip
    parser.add_argument("--effort-model", type=Path, default=None,
                        help="effort model JSON (default sim/data/gripper_effort.json)")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="convex decomposition cache (default ~/.cache/handover)")
    parser.add_argument("--no-log", action="store_true",
                        help="write only scores.json (no .rrd/.mcap)")
    add_live_args(parser)


def estimator_name(estimator: str | None, estimates: str | None) -> str:
    """The registered estimator that ``--estimator`` / the ``--estimates`` alias name."""
    if estimator is not None and estimates is not None:
        raise InputError("--estimator and --estimates name the same thing; give one")
    if estimator is not None:
        return estimator
    if estimates in (None, "oracle", "scripted"):
        return "oracle"
    return f"npz:{estimates}"


@dataclasses.dataclass(frozen=True)
class _Fixed:
    """Estimates known up front (a scripted case's), as an estimator."""

    estimates: Any  # replay.estimates.Estimates
    source: str

    def estimate(self, recording: str | Path, log: Any = None) -> Any:
        """The fixed estimates."""
        return self.estimates


@dataclasses.dataclass(frozen=True)
class SimulateTarget:
    """What ``simulate`` resolved RECORDING and the estimator to: the estimator (estimates
    not yet made), the true mass (kg), the frame the handover starts, the recording id and
    a scripted case's fixed gripper effort."""

    estimator: Any  # replay.estimator.Estimator
    true_mass_kg: float
    start_frame: int
    recording_id: str
    effort_override: float | None = None


def resolve_target(recording: str, estimator: str, seed: int = 0) -> SimulateTarget:
    """Resolve RECORDING and the estimator's name; InputError with one line when they
    don't fit."""
    from replay.estimates import Estimates
    from replay.estimator import EstimatorOptions, load_estimator

    if recording.startswith("scripted:"):
        from sim.scripted import CASES, scripted_case

        name = recording.split(":", 1)[1]
        if name not in CASES:
            raise InputError(f"{recording}: unknown scripted case; use one of {', '.join(CASES)}")
        case = scripted_case(name)
        est = case.estimates
        if estimator.startswith("npz:"):
            own = est.recording_id
            est = Estimates.load(estimator[4:])
            if est.recording_id and est.recording_id != own:
                # the case's true mass and effort with another recording's estimates
                raise InputError(f"{estimator[4:]}: estimates of {est.recording_id}, not of "
                                 f"{own}; pass the matching file")  # fmt: skip
        elif estimator != "oracle":
            raise InputError(f"--estimator {estimator}: a scripted case takes its own estimates "
                             "or --estimates FILE")  # fmt: skip
        return SimulateTarget(_Fixed(est, est.source), case.true_mass_kg, 0, est.recording_id,
                              case.effort_override)  # fmt: skip
    from replay.dataset import locate_recording
    from replay.estimator import OracleEstimator, oracle_without_ground_truth

    rec = locate_recording(recording)  # either layout (ROOT/C1/<stem>, ROOT/train/NNNNNN)
    row = rec.annotation
    if row is None:
        raise InputError(f"{rec.annotation_source}: no annotation row for {rec.recording_id}; "
                         "the true mass is needed to score")  # fmt: skip
    try:
        true_mass = float(row["mass_kg"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{rec.annotation_source}: {rec.recording_id} has no mass_kg") from None
    impl = load_estimator(estimator, EstimatorOptions(seed=seed, progress=sys.stderr.isatty()))
    if isinstance(impl, OracleEstimator) and not rec.ground_truth.exists():
        # the ground-truth-only oracle: say it before any log opens
        raise InputError(oracle_without_ground_truth(rec, recording))
    start = row.get("handover_start_frame", 0)
    start_frame = int(start) if isinstance(start, int | float) and math.isfinite(start) else 0
    return SimulateTarget(impl, true_mass, max(start_frame, 0), rec.recording_id)


def resolve_inputs(recording: str, estimates: str) -> tuple[SimulateTarget, Any]:
    """Resolve RECORDING and ``--estimates`` (FILE, oracle, scripted) to the target and its
    estimates (``replay.estimates.Estimates``), made without a log; InputError with one
    line when they don't fit."""
    target = resolve_target(recording, estimator_name(None, estimates))
    return target, _estimate(target, recording, None)


def _estimate(target: SimulateTarget, recording: str, log: Any) -> Any:
    est = target.estimator.estimate(recording, log)
    if est.recording_id and not recording.startswith("scripted:") \
            and est.recording_id != target.recording_id:
        raise InputError(f"--estimator: {target.estimator.source} gave estimates of "
                         f"{est.recording_id}, not of {target.recording_id}")  # fmt: skip
    return est


def check_sim_options(args: argparse.Namespace) -> None:
    """``simulate``'s numeric and path options checked before any work (InputError, one
    line): ``--solver-iterations`` >= 1, ``--seed`` >= 0, ``--cache-dir`` a (creatable,
    writable) folder, ``--effort-model`` a readable effort model JSON."""
    from replay.files import output_dir
    from sim.effort import load_effort_model

    if args.solver_iterations is not None and args.solver_iterations < 1:
        raise InputError(f"--solver-iterations {args.solver_iterations}: must be >= 1 "
                         "(default 150, the reference)")  # fmt: skip
    if args.seed < 0:
        raise InputError(f"--seed {args.seed}: must be >= 0 (numpy seeds); give 0 or more")
    if args.cache_dir is not None:
        output_dir(args.cache_dir, "--cache-dir")
    if args.effort_model is not None:
        load_effort_model(args.effort_model)


def _simulate(args: argparse.Namespace) -> int:
    from replay.files import output_dir
    from replay.log import RunLog

    check_sim_options(args)
    output_dir(args.out, "--out")  # a file or an unwritable place: say so before simulating
    recording = str(args.recording)
    target = resolve_target(recording, estimator_name(args.estimator, args.estimates),
                            int(args.seed))  # fmt: skip
    from sim.episode import run_episode  # pybullet: after the input checks
    from sim.episode_state import EpisodeConfig

    cfg = EpisodeConfig(
        safe_grasp=not args.no_safe_grasp,
        seed=int(args.seed),
        start_frame=target.start_frame,
        effort_override=target.effort_override,
        effort_model_path=args.effort_model,
        cache_dir=args.cache_dir,
        **({"solver_iterations": args.solver_iterations}
           if args.solver_iterations is not None else {}),
    )
    metadata = run_metadata(cfg, target.estimator.source, "simulate", target.true_mass_kg)
    out = Path(args.out)
    formats = () if args.no_log else ("rrd", "mcap")
    with RunLog(out, stem="run", recording_id=target.recording_id, metadata=metadata,
                seed=int(args.seed), formats=formats,
                live=live_config(args)) as log:  # fmt: skip
        estimates = _estimate(target, recording, log)
        result = run_episode(estimates, target.true_mass_kg, cfg, log)
    write_scores(out, target.recording_id, estimates.source, cfg, result)
    return unsimulated_exit("simulate", target.recording_id, result.outcome, result.reason, out)


def unsimulated_exit(command: str, recording_id: str, outcome: str, reason: str,
                     out: Path) -> int:
    """The exit status of a run that wrote its logs: 0, or 2 with one line on stderr when
    the handover could not be simulated (outcome ``invalid_estimates``: what, why, and
    that the complete logs in ``out`` hold the outcome)."""
    from replay.rescore import UNSIMULATED_OUTCOMES

    if outcome not in UNSIMULATED_OUTCOMES:
        return 0
    print(f"handover {command}: error: {recording_id}: the handover cannot be simulated "
          f"({reason or outcome}); the logs in {out} record the outcome {outcome}",
          file=sys.stderr)
    return 2


def run_metadata(cfg: Any, source: str, command: str, true_mass_kg: float) -> dict[str, Any]:
    """The ``meta/run`` record of a simulator run: its config, the estimates' source, the
    command, the effort model it loads (``cfg.effort_model_path``) and the true mass (kg)."""
    from sim.effort import load_effort_model
    from sim.episode_state import config_record

    model = load_effort_model(cfg.effort_model_path)
    return {
        "config": config_record(cfg),
        "source": source,
        "command": command,
        "effort_model": {"a": model.a, "b": model.b, "r2": model.r2, "source": model.source},
        "true_mass_kg": true_mass_kg,
    }


def scores_doc(recording_id: str, source: str, cfg: Any, result: Any) -> dict[str, Any]:
    """The ``scores.json`` document of an episode result (NaN written as null)."""
    return {
        "recording_id": recording_id,
        "source": source,
        "safe_grasp": cfg.safe_grasp,
        "outcome": result.outcome,
        "scores": {k: (None if math.isnan(v) else v) for k, v in result.scores.items()},
        "measurements": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                         for k, v in dataclasses.asdict(result.measurements).items()},
        "events": list(result.events),
        **({"reason": result.reason} if result.reason else {}),
        "n_steps": result.n_steps,
        "seed": cfg.seed,
    }  # fmt: skip


def write_scores_json(out: Path, doc: dict[str, Any]) -> None:
    """Write ``out/scores.json`` atomically."""
    from replay.dataset import atomic_write_bytes

    atomic_write_bytes(out / "scores.json", (json.dumps(doc, indent=1) + "\n").encode())


def write_scores(out: Path, recording_id: str, source: str, cfg: Any, result: Any) -> None:
    """Write ``out/scores.json`` of an episode result and print its one-line summary."""
    write_scores_json(out, scores_doc(recording_id, source, cfg, result))
    s = result.scores
    print(f"{recording_id}: {result.outcome}  psi_h={s['human_safety_1']:.3f} "
          f"psi_f={s['object_safety_1']:.3f} psi_f_measured={s['object_safety_measured_1']:.3f} "
          f"delivery={s['delivery_1']:.3f}  -> {out}")  # fmt: skip


def _calibrate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/gripper_effort.json"),
                        help="JSON to write, PNG beside")
    parser.add_argument("--update-committed", action="store_true",
                        help="write the committed model sim/data/gripper_effort.json instead "
                             "(what every simulation uses)")
    parser.add_argument("--n", type=int, default=25,
                        help="number of efforts in [0.01, 1.25]")
    parser.add_argument("--solver-iterations", type=int, default=150,
                        help="PyBullet solver iterations")


def _calibrate(args: argparse.Namespace) -> int:
    from sim.calibrate import calibrate, write_calibration
    from sim.effort import DEFAULT_MODEL_PATH, PAPER_A, PAPER_B

    if args.n < 3:
        raise InputError(f"--n {args.n}: need at least 3 efforts to fit a line")
    if args.solver_iterations < 1:
        raise InputError(f"--solver-iterations {args.solver_iterations}: must be >= 1")
    path = DEFAULT_MODEL_PATH if args.update_committed else Path(args.out)
    from replay.files import output_dir

    output_dir(path.parent, "--out")
    if path.is_dir():
        raise InputError(f"--out {path}: is a folder; give the JSON file to write")
    cal = calibrate(int(args.n), int(args.solver_iterations), progress=sys.stderr.isatty())
    png = write_calibration(cal, path)
    print(f"ours : a = {cal.a:.3f}  b = {cal.b:.4f} N  R^2 = {cal.r2:.5f}")
    print(f"paper: a = {PAPER_A:.3f}  b = {PAPER_B:.4f} N")
    print(f"wrote {path} and {png}")
    return 0


SIMULATE = Command("simulate", "simulate the handover of a recording from its estimates",
                   _simulate_args, _simulate)  # fmt: skip
CALIBRATE_GRIPPER = Command(
    "calibrate-gripper",
    "fit the gripper effort model F = a*effort + b in the simulator (the paper's experiment)",
    _calibrate_args,
    _calibrate,
)
