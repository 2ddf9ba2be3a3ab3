"""The perception estimators of the ``handover.estimators`` group (:mod:`replay.estimator`).

- ``vision``: the vision baseline (:func:`perception.perceive.perceive`), every stage
  logged into the run log when one is given.
- ``csv:FILE``: a CORSMAL challenge CSV (2020 or 2021–22 format,
  :mod:`perception.importers`): the container's dimensions, filling and mass from the
  CSV row of the recording, the per-frame hands and container trajectory from the vision
  baseline (the CSVs hold no trajectories).
- ``oracle``: the recording's ground truth. A synthetic recording has it per frame
  (:class:`replay.estimator.OracleEstimator`: exact trajectories and properties); a real
  CCM recording (either layout) has only its annotation row, so there the oracle is the
  annotated properties (dimensions, capacity, filling, masses) over the vision baseline's
  trajectories, as ``handover import-estimates oracle`` makes them
  (``extra["trajectories"] == "vision"``).

Light module: torch and the models load inside :meth:`VisionEstimator.estimate`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replay.errors import InputError
from replay.estimates import Estimates
from replay.estimator import Estimator, EstimatorOptions

if TYPE_CHECKING:
    from replay.log import RunLog


def _perception_config(options: EstimatorOptions) -> Any:
    from perception.perceive import PerceptionConfig

    config = options.settings.get("perception")
    if config is None:
        return PerceptionConfig(seed=options.seed)
    if not isinstance(config, PerceptionConfig):
        raise TypeError(f"settings['perception'] is a {type(config).__name__}, "
                        "not a PerceptionConfig")  # fmt: skip
    return config


class VisionEstimator:
    """The vision baseline: stereo recording → estimates (``source="vision"``)."""

    source = "vision"

    def __init__(self, config: Any, progress: bool = False) -> None:
        self.config = config  # perception.perceive.PerceptionConfig
        self.progress = progress

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Perceive ``recording``; masks, keypoints, LoDE, filling, masses into ``log``."""
        from perception.perceive_log import perceive_logged

        return perceive_logged(recording, self.config, log, self.progress).estimates


def vision(argument: str | None, options: EstimatorOptions) -> Estimator:
    """Factory of ``vision`` (``options.settings["perception"]``: a PerceptionConfig)."""
    if argument is not None:
        raise InputError(f"--estimator vision:{argument}: vision takes no argument")
    return VisionEstimator(_perception_config(options), options.progress)


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class CsvEstimator:
    """A challenge CSV's properties on the vision baseline's trajectories."""

    def __init__(self, path: Path, vision: VisionEstimator) -> None:
        if not path.is_file():
            raise InputError(f"--estimator csv:{path}: CSV not found")
        self.path = path
        self.vision = vision
        self.source = f"csv:{path.stem}"

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Vision estimates of ``recording`` with the properties of its CSV row; the
        imported values are logged as an ``estimates_imported`` event."""
        from perception.importers import import_csv
        from perception.recording import open_recording

        rec = open_recording(recording)
        est = import_csv(self.path, self.vision.estimate(recording, log),
                         rec.annotation)  # fmt: skip
        if log is not None:
            log.event("estimates_imported", frame=max(est.n_frames - 1, 0), stage="import",
                      source=est.source, filling=est.filling_class,
                      width_max_m=_num(est.width_max_m), height_m=_num(est.height_m),
                      volume_ml=_num(est.volume_ml), mass_kg=_num(est.mass_kg))  # fmt: skip
        return est


def csv(argument: str | None, options: EstimatorOptions) -> Estimator:
    """Factory of ``csv:FILE``."""
    if not argument:
        raise InputError("--estimator csv: give the challenge CSV, csv:FILE")
    return CsvEstimator(Path(argument), VisionEstimator(_perception_config(options),
                                                        options.progress))  # fmt: skip


class OracleEstimator:
    """The oracle on a recording of either kind (see the module docstring)."""

    source = "oracle"

    def __init__(self, vision: VisionEstimator) -> None:
        self.vision = vision

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Exact estimates from per-frame ground truth when the recording has it; else the
        annotated properties over the vision baseline's trajectories (perception logged
        into ``log``, the imported values as an ``estimates_imported`` event)."""
        import dataclasses

        from replay.dataset import locate_recording
        from replay.estimator import OracleEstimator as GroundTruthOracle

        ref = locate_recording(recording)
        if ref.annotation is None:
            raise InputError(f"{ref.annotation_source}: no annotation row for "
                             f"{ref.recording_id}; the oracle needs it")  # fmt: skip
        if ref.ground_truth.exists():
            return GroundTruthOracle().estimate(recording, log)
        from perception.importers import import_oracle

        est = import_oracle(self.vision.estimate(recording, log), ref.container_id,
                            ref.annotation)  # fmt: skip
        est = dataclasses.replace(est, extra={**est.extra, "trajectories": "vision"})
        if log is not None:
            log.event("estimates_imported", frame=max(est.n_frames - 1, 0), stage="import",
                      source=est.source, trajectories="vision", filling=est.filling_class,
                      width_max_m=_num(est.width_max_m), height_m=_num(est.height_m),
                      volume_ml=_num(est.volume_ml), mass_kg=_num(est.mass_kg))  # fmt: skip
        return est


def oracle(argument: str | None, options: EstimatorOptions) -> Estimator:
    """Factory of ``oracle`` (the vision baseline's options for real recordings)."""
    if argument is not None:
        raise InputError(f"--estimator oracle:{argument}: oracle takes no argument")
    return OracleEstimator(VisionEstimator(_perception_config(options), options.progress))
