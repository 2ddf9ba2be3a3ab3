"""``handover synth``: render synthetic CCM-style recordings with ground truth.

Examples::

    handover synth --out data/synth --containers C1 C5 --fillings water90 --scenarios 1
    handover synth --out data/paper --paper --workers 2          # the 112 recordings
    handover synth --samples recordings/                          # the committed sample set
    handover synth --out data/av1 --containers C1 --codec av1     # AV1 instead of H.264

This module is light: PyBullet, PyAV and the renderer load inside ``run``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from replay.cli import Command
from replay.commands._batch import progress_wanted
from replay.containers import CONTAINERS, FEASIBLE_FILLINGS, filling_class
from replay.errors import InputError

FILLING_CHOICES = tuple(filling_class(t, lv) for t, lv in FEASIBLE_FILLINGS)


MIN_SIDE_PX = 64
"""Smallest image side, pixels."""
MAX_SIZE_PX = (3840, 2160)
"""Largest image (width, height), pixels: 4K UHD, ~25 MB per RGB frame (the renderer holds
a few per camera; 100000x100000 would need ~30 GB each)."""
MIN_FRAMES = 8
"""Fewest frames per recording (the handover needs a few to happen)."""
MAX_SEED = 2**63 - 1
"""Largest master seed (it is stored as a signed 64-bit integer in the annotations)."""


def _size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels: even sides, each >= 64, at most 3840x2160."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 640x360"
        ) from None
    if w < MIN_SIDE_PX or h < MIN_SIDE_PX or w % 2 or h % 2:
        raise argparse.ArgumentTypeError(
            f"--size {text!r}: both sides must be even and >= {MIN_SIDE_PX}")
    if w > MAX_SIZE_PX[0] or h > MAX_SIZE_PX[1]:
        raise argparse.ArgumentTypeError(
            f"--size {text!r}: at most {MAX_SIZE_PX[0]}x{MAX_SIZE_PX[1]} (4K; larger frames do "
            "not fit in memory), e.g. 1280x720")
    return w, h


def check_arguments(args: argparse.Namespace) -> None:
    """InputError (one line) for a bad ``--frames``, ``--seed``, ``--workers`` or output
    folder, before anything heavy loads or renders."""
    if args.frames is not None and args.frames < MIN_FRAMES:
        raise InputError(f"--frames {args.frames}: need at least {MIN_FRAMES} frames "
                         "(omit it for the default)")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed {args.seed}: use an integer from 0 to 2**63-1")
    if args.workers < 1:
        raise InputError(f"--workers {args.workers}: need at least 1")
    from replay.files import output_dir

    if args.samples is not None:
        output_dir(args.samples, "--samples")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover synth``."""
    parser.add_argument("--out", type=Path, help="dataset root to write (CCM layout)")
    parser.add_argument(
        "--containers",
        nargs="+",
        default=None,
        metavar="C",
        help="container ids (default with another filter: C1..C8)",
    )
    parser.add_argument(
        "--fillings",
        nargs="+",
        default=None,
        metavar="F",
        help=f"filling classes among {', '.join(FILLING_CHOICES)} (default with another "
             "filter: all 7)",
    )
    parser.add_argument(
        "--scenarios",
        nargs="+",
        type=int,
        default=None,
        choices=[1, 2],
        help="1 = container on the table (s0), 2 = held while pouring (s1) (default with "
             "another filter: both)",
    )
    parser.add_argument(
        "--size",
        type=_size,
        default=None,
        help="image size WxH, pixels: even sides from 64 to 3840x2160 (default 640x360: see "
             "benchmarks/README.md)",
    )
    parser.add_argument("--frames", type=int, default=None,
                        help="frames per recording, at least 8 (240)")
    parser.add_argument("--seed", type=int, default=0,
                        help="master seed, 0 to 2**63-1 (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes")
    parser.add_argument(
        "--case",
        choices=["clear_region", "disjoint_regions", "no_region", "jug_crossing"],
        default=None,
        help="force one case for every recording (default: drawn per seed)",
    )
    parser.add_argument(
        "--paper",
        action="store_true",
        help="the paper's set: 8 containers x 7 fillings x 2 scenarios = 112",
    )
    parser.add_argument(
        "--samples",
        type=Path,
        metavar="DIR",
        default=None,
        help="write the committed sample set (demo + one folder per case) to DIR",
    )
    parser.add_argument(
        "--gt-logs",
        action="store_true",
        help="also write each recording's ground truth as .rrd + .mcap",
    )
    parser.add_argument(
        "--codec",
        choices=["h264", "av1"],
        default="h264",
        help="video codec (default h264: what OpenCV and the CORSMAL tools read; av1 is "
        "smaller but cv2.VideoCapture reads no frame of it)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Generate the requested recordings; exit status 0."""
    check_arguments(args)
    from sim.synth.generate import DEFAULT_FRAMES, DEFAULT_SIZE, generate_batch, make_specs
    from sim.synth.samples import write_samples

    size = args.size or DEFAULT_SIZE
    frames = DEFAULT_FRAMES if args.frames is None else args.frames
    if args.samples is not None:
        write_samples(
            args.samples,
            gt_logs=args.gt_logs,
            progress=progress_wanted(args.no_progress),
            size=args.size,
            n_frames=args.frames,
            workers=args.workers,
            codec=args.codec,
        )
        return 0
    if args.out is None:
        raise InputError("--out: required (the dataset root to write), or use --samples DIR")
    if not args.paper and args.containers is None and args.fillings is None and (
            args.scenarios is None):
        raise InputError("--out alone would render all 112 recordings (about an hour): say "
                         "--paper for that, or choose --containers/--fillings/--scenarios")
    args.containers = args.containers or list(CONTAINERS)
    args.fillings = args.fillings or list(FILLING_CHOICES)
    args.scenarios = args.scenarios or [1, 2]
    from replay.files import output_dir

    output_dir(args.out, "--out")
    unknown = [c for c in args.containers if c not in CONTAINERS]
    if unknown:
        raise InputError(f"--containers {' '.join(unknown)}: unknown (use {', '.join(CONTAINERS)})")
    bad = [f for f in args.fillings if f not in FILLING_CHOICES]
    if bad:
        raise InputError(f"--fillings {' '.join(bad)}: unknown (use {', '.join(FILLING_CHOICES)})")
    containers = list(CONTAINERS) if args.paper else args.containers
    fillings = list(FILLING_CHOICES) if args.paper else args.fillings
    scenarios = [1, 2] if args.paper else args.scenarios
    from replay.containers import parse_filling_class

    specs = make_specs(
        containers, [parse_filling_class(f) for f in fillings], scenarios, args.seed, args.case
    )
    rows = generate_batch(
        args.out,
        specs,
        size,
        frames,
        args.seed,
        args.workers,
        gt_logs=args.gt_logs,
        progress=progress_wanted(args.no_progress),
        codec=args.codec,
    )
    print(f"synth: {len(rows)} recordings in {args.out} (annotations.csv)")
    return 0


SYNTH = Command(
    "synth", "render synthetic CCM-style stereo recordings with ground truth", add_arguments, run
)
