"""Subcommands of ``perception`` (light module: heavy imports happen inside ``run``).

Examples::

    handover perceive recordings/demo --out out/demo-perception
    handover run recordings/demo --out out/demo [--no-safe-grasp] [--seed 0]
    handover demo [--out out/demo]
    handover lode IMAGE1 IMAGE2 --calib1 c1.pickle --calib2 c2.pickle \
        [--mask1 m1.png --mask2 m2.png] [--json]
    handover evaluate ROOT [--out out/eval] [--masks gt]
    handover import-estimates CSV --estimates out/demo/estimates.npz --out new.npz
    handover train-filling [--out perception/models/filling.pt]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from replay.cli import Command
from replay.errors import InputError
from replay.log.live import add_live_args, live_config

REPO = Path(__file__).resolve().parents[1]
DEMO_RECORDING = REPO / "recordings" / "demo"


def _perception_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--masks", choices=("tracker", "gt"), default="tracker",
                   help="container masks: the tracker (default) or ground truth")  # fmt: skip
    p.add_argument("--hands", choices=("auto", "openpose", "synthetic", "none"), default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--segmentation-weights", default=None, help="segmenter .pt (default: ours)")
    p.add_argument("--filling-weights", default=None, help="filling classifier .pt")
    p.add_argument("--filling-every", type=int, default=1, help="classify every N-th frame")
    p.add_argument("--no-log", action="store_true", help="write estimates only, no .rrd/.mcap")
    p.add_argument("--no-progress", action="store_true")


def _config(args: argparse.Namespace) -> Any:
    from perception.pipeline import PerceptionConfig

    return PerceptionConfig(
        masks=args.masks, hands=args.hands, seed=args.seed, max_frames=args.max_frames,
        segmentation_weights=args.segmentation_weights, filling_weights=args.filling_weights,
        filling_every=max(1, args.filling_every),
    )  # fmt: skip


def _summary(est: Any) -> str:
    def mm(x: float) -> str:
        return "n/a" if not math.isfinite(x) else f"{x * 1000:.0f} mm"

    vol = "n/a" if not math.isfinite(est.volume_ml) else f"{est.volume_ml:.0f} mL"
    mass = "n/a" if not math.isfinite(est.mass_kg) else f"{est.mass_kg * 1000:.0f} g"
    return (
        f"width {mm(est.width_max_m)}, height {mm(est.height_m)}, volume {vol}, "
        f"filling {est.filling_class}, mass {mass}"
    )


# -- perceive -----------------------------------------------------------------
def _perceive_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", help="dataset folder, a video of the recording, or ROOT/C1/<stem>")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    _perception_args(p)
    add_live_args(p)


def _perceive_run(args: argparse.Namespace) -> int:
    from perception.perceive_log import perceive_to_dir

    formats = () if args.no_log else ("rrd", "mcap")
    res, path = perceive_to_dir(args.recording, args.out, _config(args), formats=formats,
                                progress=not args.no_progress, live=live_config(args))  # fmt: skip
    print(f"{res.estimates.recording_id}: {_summary(res.estimates)}")
    print(f"wrote {path}" + ("" if args.no_log else f" and {args.out}/perception.rrd/.mcap"))
    return 0


PERCEIVE = Command("perceive", "estimate container, hands and filling from a stereo recording",
                   _perceive_args, _perceive_run)  # fmt: skip


# -- run / demo -----------------------------------------------------------------
def _run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", help="dataset folder, a video of the recording, or ROOT/C1/<stem>")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--no-safe-grasp", action="store_true", help="grasp at the centroid instead")
    _perception_args(p)
    add_live_args(p)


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
    progress: bool = True, formats: tuple[str, ...] = ("rrd", "mcap"), live: Any = None,
) -> dict[str, Any]:  # fmt: skip
    """Perceive + simulate one recording into ``out`` (run.rrd, run.mcap, estimates.npz,
    scores.json); returns the scores document. ``live``: a
    :class:`replay.log.live.LiveConfig` to watch the run while it is written."""
    from perception.perceive_log import perceive_to_dir
    from perception.recording import open_recording
    from replay.dataset import atomic_write_bytes
    from replay.log import RunLog
    from sim.episode import EpisodeConfig, run_episode

    rec = open_recording(recording)
    row = rec.annotation or {}
    start = (
        int(row["handover_start_frame"]) if isinstance(row.get("handover_start_frame"), int) else 0
    )
    cfg = EpisodeConfig(safe_grasp=safe_grasp, seed=config.seed, start_frame=start)
    mass = true_mass_kg(rec)
    meta = {"source": "vision", "stage": "run", "safe_grasp": safe_grasp,
            "perception": {"masks": config.masks, "hands": config.hands}}  # fmt: skip
    with RunLog(out, stem="run", recording_id=rec.recording_id, metadata=meta,
                seed=config.seed, formats=formats, live=live) as log:  # fmt: skip
        res, est_path = perceive_to_dir(recording, out, config, formats=formats,
                                        progress=progress, log=log)  # fmt: skip
        result = run_episode(res.estimates, mass if math.isfinite(mass) else 0.0, cfg, log)
    doc = {
        "recording_id": rec.recording_id,
        "outcome": result.outcome,
        "scores": {k: (v if math.isfinite(v) else None) for k, v in result.scores.items()},
        "estimates": str(est_path),
        "logs": [str(p) for p in log.paths.values()],
    }
    atomic_write_bytes(out / "scores.json", (json.dumps(doc, indent=1) + "\n").encode())
    return doc


def _run_run(args: argparse.Namespace) -> int:
    doc = run_recording(args.recording, args.out, _config(args), not args.no_safe_grasp,
                        progress=not args.no_progress,
                        formats=() if args.no_log else ("rrd", "mcap"),
                        live=live_config(args))  # fmt: skip
    scores = ", ".join(f"{k} {v:.3f}" if v is not None else f"{k} n/a"
                       for k, v in doc["scores"].items())  # fmt: skip
    print(f"{doc['recording_id']}: {doc['outcome']}; {scores}")
    print(f"wrote {args.out}/scores.json " + " ".join(doc["logs"]))
    return 0


RUN = Command("run", "perceive a recording, then simulate the handover from the estimates",
              _run_args, _run_run)  # fmt: skip


def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out/demo"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")


def _demo_run(args: argparse.Namespace) -> int:
    from perception.pipeline import PerceptionConfig

    if not DEMO_RECORDING.exists():
        raise InputError(f"{DEMO_RECORDING}: the demo recording is missing; "
                         "generate it with 'handover synth'")  # fmt: skip
    doc = run_recording(DEMO_RECORDING, args.out, PerceptionConfig(seed=args.seed),
                        progress=not args.no_progress)  # fmt: skip
    print(f"demo {doc['recording_id']}: {doc['outcome']}")
    print(f"logs:   {args.out}/run.rrd  {args.out}/run.mcap")
    print(f"scores: {args.out}/scores.json   estimates: {args.out}/estimates.npz")
    print(f"open:   handover view {args.out}/run.rrd    (or: rerun {args.out}/run.rrd;")
    print(f"        Foxglove: open {args.out}/run.mcap)")
    return 0


DEMO = Command("demo", "run the shipped demo recording and say where the logs are",
               _demo_args, _demo_run)  # fmt: skip


# -- lode -------------------------------------------------------------------------
def _lode_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("image1", type=Path)
    p.add_argument("image2", type=Path)
    p.add_argument("--calib1", type=Path, required=True, help="CCM pickle or JSON of view 1")
    p.add_argument("--calib2", type=Path, required=True)
    p.add_argument("--mask1", type=Path, help="binary PNG mask of the container in view 1")
    p.add_argument("--mask2", type=Path)
    p.add_argument("--occluder1", type=Path,
                   help="binary PNG of what hides the container in view 1 (a hand): unknown, "
                        "not background, for LoDE")
    p.add_argument("--occluder2", type=Path)
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _lode_run(args: argparse.Namespace) -> int:
    from perception.lode_cli import lode_pair

    doc = lode_pair(args.image1, args.image2, args.calib1, args.calib2, args.mask1, args.mask2,
                    args.occluder1, args.occluder2)
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        d = doc["dimensions"]
        print(f"width top {d['width_top_mm']:.1f} mm, bottom {d['width_bottom_mm']:.1f} mm, "
              f"max {d['width_max_mm']:.1f} mm; height {d['height_mm']:.1f} mm; "
              f"volume {d['volume_ml']:.0f} mL (masks: {doc['masks']})")  # fmt: skip
    return 0


LODE = Command("lode", "LoDE dimensions and volume from one stereo pair", _lode_args, _lode_run)


# -- evaluate ----------------------------------------------------------------------
def _evaluate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("root", type=Path, help="dataset root of synthetic recordings (with gt/)")
    p.add_argument("--out", type=Path, default=Path("out/evaluate"))
    p.add_argument("--limit", type=int, default=None, help="first N recordings only")
    p.add_argument("--log", action="store_true", help="also write each recording's .rrd/.mcap")
    _perception_args(p)


def _evaluate_run(args: argparse.Namespace) -> int:
    from perception.evaluate import evaluate_root

    evaluate_root(args.root, args.out, _config(args), limit=args.limit,
                  progress=not args.no_progress, log=args.log and not args.no_log)  # fmt: skip
    return 0


EVALUATE = Command("evaluate", "perception accuracy over a dataset against ground truth",
                   _evaluate_args, _evaluate_run)  # fmt: skip


# -- import-estimates -----------------------------------------------------------------
def _import_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="a challenge CSV (2020 or 2021-22 format), or 'oracle'")
    p.add_argument("--estimates", type=Path, required=True, help="our estimates.npz (trajectories)")
    p.add_argument("--out", type=Path, required=True, help="new estimates.npz")
    p.add_argument("--recording", help="recording (for the oracle, and to find its CSV row)")
    p.add_argument("--team", default=None, help="name of the other pipeline (default: CSV stem)")
    p.add_argument("--row", default=None,
                   help="CSV row: configuration id, or 'container,sequence' (2020)")  # fmt: skip


def _import_run(args: argparse.Namespace) -> int:
    from perception.importers import import_estimates

    est = import_estimates(args.source, args.estimates, args.recording, args.team, args.row)
    path = est.save(args.out)
    print(f"wrote {path} (source {est.source}): {_summary(est)}")
    return 0


IMPORT_ESTIMATES = Command(
    "import-estimates",
    "replace estimated properties with a challenge CSV's or ground truth, same trajectories",
    _import_args, _import_run,
)  # fmt: skip


# -- train-filling ---------------------------------------------------------------------
def _train_args(p: argparse.ArgumentParser) -> None:
    from perception.filling.train import add_arguments

    add_arguments(p)


def _train_run(args: argparse.Namespace) -> int:
    from perception.filling.train import run

    return int(run(args))


TRAIN_FILLING = Command("train-filling", "train the filling classifier on synthetic crops",
                        _train_args, _train_run)  # fmt: skip

if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
