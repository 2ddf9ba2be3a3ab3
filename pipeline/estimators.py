"""Where a batch gets its estimates from: one small function per estimator name.

Names: ``vision`` (our perception pipeline, logged), ``oracle`` (the recording's
ground truth), ``csv:FILE`` (a CORSMAL challenge CSV's properties on our
vision trajectories). :func:`estimate` is the one switch point; it moves onto
the ``handover.estimators`` registry (``replay/estimator.py``) when that lands.

>>> check_estimator("oracle"), estimator_dir("csv:teams/BIT.csv")
('oracle', 'csv-BIT')
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from replay.errors import InputError

BUILTIN: tuple[str, ...] = ("vision", "oracle")


def check_estimator(name: str) -> str:
    """``name`` if it is an estimator a batch can run; InputError (one line) otherwise."""
    if name in BUILTIN:
        return name
    if name.startswith("csv:"):
        path = Path(name[4:])
        if not path.is_file():
            raise InputError(f"--estimator {name}: challenge CSV {path} not found")
        return name
    raise InputError(f"--estimator {name}: unknown estimator; use one of "
                     f"{', '.join(BUILTIN)} or csv:FILE")  # fmt: skip


def estimator_dir(name: str) -> str:
    """The folder name of an estimator's runs inside a results folder."""
    if name.startswith("csv:"):
        return "csv-" + Path(name[4:]).stem
    return name


def estimate(name: str, recording: Path, out_dir: Path, seed: int,
             formats: tuple[str, ...], vision_npz: Path | None = None) -> Any:  # fmt: skip
    """Estimates (``replay.estimates.Estimates``) of one recording by estimator ``name``.

    ``vision`` perceives into ``out_dir`` (``estimates.npz`` + ``perception.rrd/.mcap``);
    ``oracle`` builds exact estimates from the ground truth; ``csv:FILE`` perceives
    without logs (or reuses ``vision_npz``) and imports the CSV's properties.
    """
    if name == "oracle":
        from replay.dataset import GroundTruth, annotation_for, resolve_recording
        from replay.oracle import oracle_estimates

        rec = resolve_recording(recording)
        row = annotation_for(rec)
        if row is None or not rec.ground_truth.exists():
            raise InputError(f"{recording}: the oracle needs the annotation row and "
                             f"{rec.ground_truth.name} (ground truth)")  # fmt: skip
        est = oracle_estimates(rec.recording_id, GroundTruth.load(rec.ground_truth, masks=False),
                               row)  # fmt: skip
        est.save(out_dir / "estimates.npz")
        return est
    from perception.perceive import PerceptionConfig
    from perception.perceive_log import perceive_to_dir

    if name == "vision":
        res, _ = perceive_to_dir(recording, out_dir, PerceptionConfig(seed=seed),
                                 formats=formats, progress=False)  # fmt: skip
        return res.estimates
    if name.startswith("csv:"):
        from perception.importers import import_estimates

        npz = vision_npz
        if npz is None or not npz.exists():
            npz = out_dir / "vision_estimates.npz"
            perceive_to_dir(recording, out_dir, PerceptionConfig(seed=seed), formats=(),
                            progress=False)  # fmt: skip
            (out_dir / "estimates.npz").replace(npz)
        est = import_estimates(name[4:], npz, str(recording))
        est.save(out_dir / "estimates.npz")
        return est
    raise InputError(f"--estimator {name}: unknown estimator")
