"""Subcommands of ``perception`` (inference only; ``run``, ``demo``, ``evaluate`` are
in :mod:`pipeline.commands`) (light module: heavy imports happen inside ``run``).

Examples::

    handover perceive recordings/demo --out out/demo-perception
    handover lode IMAGE1 IMAGE2 --calib1 c1.pickle --calib2 c2.pickle \
        [--mask1 m1.png --mask2 m2.png] [--json]
    handover lode PHOTO --known-width-mm 98 [--no-crop] [--overlay out/photo.png]
    handover import-estimates CSV --estimates out/demo/estimates.npz --out new.npz
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from replay.cli import Command
from replay.commands._batch import progress_wanted
from replay.log.live import add_live_args, live_config

REFINE_CHOICES = ("none", "guided", "grabcut", "revolve", "auto")
"""``--mask-refine`` choices: :data:`perception.refine.REFINEMENTS` (not imported here, to
keep the CLI light; a test holds them equal)."""
LODE_REFINE = "auto"
"""``handover lode``'s default refinement:
:data:`perception.container_masks.REAL_FOOTAGE_REFINE` (a test holds them equal)."""


def perception_args(p: argparse.ArgumentParser) -> None:
    """The vision baseline's options (shared by perceive, run, demo, evaluate)."""
    p.add_argument("--masks", choices=("tracker", "gt"), default="tracker",
                   help="container masks: the tracker (default) or ground truth")  # fmt: skip
    p.add_argument("--mask-refine", choices=REFINE_CHOICES, default=None,
                   help="refinement of LoDE's full-resolution masks at the container's edges "
                        "(revolve: grabcut completed as a solid of revolution; auto: revolve "
                        "unless the filling classifier calls the container opaque); default: "
                        "none on our renders, auto on real footage")
    p.add_argument("--hands", choices=("auto", "openpose", "mediapipe", "synthetic", "none"),
                   default="auto",
                   help="2D hand keypoints: OpenPose JSON, the real detector (MediaPipe models), "
                        "the synthetic detector model on ground truth, or none; auto = OpenPose "
                        "when present, synthetic on our renders, else mediapipe")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed of the run's random numbers")
    p.add_argument("--max-frames", type=int, default=None,
                   help="perceive only the first N frames (default: all)")
    p.add_argument("--segmentation-weights", default=None,
                   help="segmenter .pt (default: perception/models/segmentation.pt on our "
                        "renders, segmentation_mixed2.pt on real footage)")
    p.add_argument("--cues", default="hands,stereo",
                   help="appearance-independent cues combined with the segmenter "
                        "(perception.cues): comma-separated subset of hands, stereo "
                        "(includes the table plane), table; 'none' = the network alone")
    p.add_argument("--filling-weights", default=None, help="filling classifier .pt")
    p.add_argument("--filling-every", type=int, default=1, help="classify every N-th frame")
    p.add_argument("--no-log", action="store_true", help="write estimates only, no .rrd/.mcap")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def perception_config(args: argparse.Namespace) -> Any:
    """The ``PerceptionConfig`` of parsed :func:`perception_args`, checked
    (:func:`perception.perceive.check_config`: bad options are one line, exit 2, before any
    work)."""
    from perception.perceive import PerceptionConfig, check_config

    config = PerceptionConfig(
        masks=args.masks, hands=args.hands, seed=args.seed, max_frames=args.max_frames,
        segmentation_weights=args.segmentation_weights, filling_weights=args.filling_weights,
        filling_every=args.filling_every, mask_refine=args.mask_refine, cues=args.cues,
    )  # fmt: skip
    check_config(config)
    return config


def summary(est: Any) -> str:
    """One line of an estimates record: dimensions (mm), volume (mL), filling, mass (g)."""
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
    perception_args(p)
    add_live_args(p)


def _perceive_run(args: argparse.Namespace) -> int:
    from perception.perceive_log import perceive_to_dir
    from replay.files import output_dir

    output_dir(args.out, "--out")

    formats = () if args.no_log else ("rrd", "mcap")
    res, path = perceive_to_dir(args.recording, args.out, perception_config(args), formats=formats,
                                progress=progress_wanted(args.no_progress),
                                live=live_config(args))  # fmt: skip
    print(f"{res.estimates.recording_id}: {summary(res.estimates)}")
    print(f"wrote {path}" + ("" if args.no_log else f" and {args.out}/perception.rrd/.mcap"))
    return 0


PERCEIVE = Command("perceive", "estimate container, hands and filling from a stereo recording",
                   _perceive_args, _perceive_run)  # fmt: skip


# -- lode -------------------------------------------------------------------------
PHOTO_OPTIONS = ("known_width_mm", "known_height_mm", "coin", "crop", "overlay")
"""``handover lode``'s options for one photo (no second image, no calibration)."""
PAIR_OPTIONS = ("calib1", "calib2", "mask2", "occluder1", "occluder2")
"""``handover lode``'s options for a stereo pair only."""


def _lode_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("image1", type=Path,
                   help="image of view 1 (PNG/JPEG) holding the container, or the one photo")
    p.add_argument("image2", type=Path, nargs="?",
                   help="image of view 2 at the same instant; without it, IMAGE1 is one "
                        "photo, measured as a solid of revolution's silhouette and scaled "
                        "by --known-width-mm, --known-height-mm or --coin")
    pair = p.add_argument_group("a stereo pair")
    pair.add_argument("--calib1", type=Path, help="CCM pickle or JSON of view 1")
    pair.add_argument("--calib2", type=Path, help="CCM pickle or JSON of view 2")
    p.add_argument("--mask1", type=Path,
                   help="binary PNG mask of the container in view 1 (or in the photo)")
    pair.add_argument("--mask2", type=Path, help="binary PNG mask of the container in view 2")
    pair.add_argument("--occluder1", type=Path,
                      help="binary PNG of what hides the container in view 1 (a hand): "
                           "unknown, not background, for LoDE")
    pair.add_argument("--occluder2", type=Path, help="the same for view 2")
    photo = p.add_argument_group("one photo (no depth: one known length sets the scale)")
    photo.add_argument("--known-width-mm", type=float,
                       help="the container's widest diameter; the rest follows from it")
    photo.add_argument("--known-height-mm", type=float,
                       help="the container's height; the rest follows from it")
    photo.add_argument("--coin", action="store_true",
                       help="a British £1 coin stands beside the container, face to the "
                            "camera (as in CORSMAL's product photos): it sets the scale")
    photo.add_argument("--crop", action=argparse.BooleanOptionalAction, default=None,
                       help="the photo shows one container, close or cut tight around it: "
                            "segment it in a wider canvas, as the real-container benchmarks "
                            "do (default: when the photo is taller than wide)")
    photo.add_argument("--overlay", type=Path,
                       help="write the photo with the container's outline and sizes (PNG)")
    p.add_argument("--segmentation-weights", type=Path, default=None,
                   help="segmenter .pt for views without masks (default: by the scene: "
                        "segmentation_mixed2.pt where a hand is found in either view, "
                        "segmentation_tabletop.pt where nobody is)")
    p.add_argument("--mask-refine", choices=REFINE_CHOICES, default=LODE_REFINE,
                   help="refinement of the segmented masks (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _flags(args: argparse.Namespace, names: tuple[str, ...]) -> list[str]:
    """The options among ``names`` that were given, spelt as on the command line."""
    return ["--" + n.replace("_", "-") for n in names if getattr(args, n) not in (None, False)]


def _lode_photo(args: argparse.Namespace) -> dict[str, Any]:
    from perception.lode_photo import lode_photo
    from replay.errors import InputError
    from replay.files import output_file

    if wrong := _flags(args, PAIR_OPTIONS):
        raise InputError(f"{' '.join(wrong)}: for a stereo pair (give IMAGE2); one photo "
                         "takes its scale from --known-width-mm, --known-height-mm or --coin")
    overlay = None if args.overlay is None else output_file(args.overlay, "--overlay",
                                                            "overlay.png")
    return lode_photo(args.image1, width_mm=args.known_width_mm,
                      height_mm=args.known_height_mm, coin=args.coin, mask=args.mask1,
                      crop=args.crop, segmentation_weights=args.segmentation_weights,
                      mask_refine=args.mask_refine, overlay=overlay)  # fmt: skip


def _lode_run(args: argparse.Namespace) -> int:
    from perception.lode_cli import lode_pair
    from replay.errors import InputError

    if args.image2 is None:
        doc = _lode_photo(args)
    else:
        if wrong := _flags(args, PHOTO_OPTIONS):
            raise InputError(f"{' '.join(wrong)}: for one photo; a stereo pair takes its "
                             "scale from --calib1 and --calib2")
        if args.calib1 is None or args.calib2 is None:
            raise InputError(f"{args.image1}, {args.image2}: a stereo pair needs --calib1 "
                             "and --calib2 (CCM pickles or JSON)")
        doc = lode_pair(args.image1, args.image2, args.calib1, args.calib2, args.mask1,
                        args.mask2, args.occluder1, args.occluder2, args.segmentation_weights,
                        args.mask_refine)  # fmt: skip
    for line in doc.get("warnings", []):
        print(f"warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc, indent=1))
        return 0
    d = doc["dimensions"]
    masks = f"masks: {doc['masks']}" + (
        f" by {doc['segmentation_weights']}, {doc['mask_refine']}"
        if doc["segmentation_weights"] else "")  # fmt: skip
    if args.image2 is None:
        print(f"height {d['height_mm']:.1f} mm, width max {d['width_max_mm']:.1f} mm, "
              f"bottom {d['width_bottom_mm']:.1f} mm; volume {d['volume_ml']:.0f} mL (one "
              f"photo, scale from the {doc['scale']}; {masks})")
    else:
        print(f"width top {d['width_top_mm']:.1f} mm, bottom {d['width_bottom_mm']:.1f} mm, "
              f"max {d['width_max_mm']:.1f} mm; height {d['height_mm']:.1f} mm; "
              f"volume {d['volume_ml']:.0f} mL ({masks})")
    return 0


LODE = Command("lode", "LoDE dimensions and volume from one stereo pair, or sizes from one "
               "photo", _lode_args, _lode_run)


# -- import-estimates -----------------------------------------------------------------
def _import_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="a challenge CSV (2020 or 2021-22 format), or 'oracle'")
    p.add_argument("--estimates", type=Path, required=True, help="our estimates.npz (trajectories)")
    p.add_argument("--out", required=True,
                   help="new estimates.npz (written atomically; its folder is created)")
    p.add_argument("--recording", help="recording (for the oracle, and to find its CSV row)")
    p.add_argument("--team", default=None, help="name of the other pipeline (default: CSV stem)")
    p.add_argument("--row", default=None,
                   help="CSV row: configuration id, or 'container,sequence' (2020)")  # fmt: skip


def _import_run(args: argparse.Namespace) -> int:
    from perception.importers import import_estimates
    from replay.errors import InputError
    from replay.files import output_file

    out = output_file(args.out, "--out", "estimates.npz")
    est = import_estimates(args.source, args.estimates, args.recording, args.team, args.row)
    try:
        path = est.save(out)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write ({exc.strerror or exc}); give a writable "
                         "place") from None
    print(f"wrote {path} (source {est.source}): {summary(est)}")
    return 0


IMPORT_ESTIMATES = Command(
    "import-estimates",
    "replace estimated properties with a challenge CSV's or ground truth, same trajectories",
    _import_args, _import_run,
)  # fmt: skip


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
