"""The perception estimators of the ``handover.estimators`` group (:mod:`replay.estimator`).

- ``vision``: the vision baseline (:func:`perception.perceive.perceive`), every stage
  logged into the run log when one is given.
- ``csv:FILE``: a CORSMAL challenge CSV (2020 or 2021–22 format,
  :mod:`perception.importers`): the container's dimensions, filling and mass from the
  CSV row of the recording, the per-frame hands and container trajectory from the vision
  baseline (the CSVs hold no trajectories): perceived (and logged), or asked of
  ``options.settings["vision_estimates"]`` (a function recording → the vision
  baseline's estimates, as ``handover batch`` gives) when that is given.
- ``oracle``: the recording's ground truth. A synthetic recording has it per frame
  (:class:`replay.estimator.OracleEstimator`: exact trajectories and properties); a real
  CCM recording (either layout) has only its annotation row, so there the oracle is the
  annotated properties (dimensions, capacity, filling, masses) over the vision baseline's
  trajectories (perceived, or from ``settings["vision_estimates"]`` as for ``csv``), as
  ``handover import-estimates oracle`` makes them (``extra["trajectories"] == "vision"``).

Light module: torch and the models load inside :meth:`VisionEstimator.estimate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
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

    def __init__(self, path: Path, vision: VisionEstimator,
                 vision_estimates: Callable[[str | Path], Estimates] | None = None,
                 single_row: bool = True) -> None:  # fmt: skip
        if not path.is_file():
            raise InputError(f"--estimator csv:{path}: CSV not found")
        self.path = path
        self.vision = vision
        self.vision_estimates = vision_estimates
        self.single_row = single_row
        """Take a one-row CSV as the recording's when its configuration id is unknown (one
        recording, ``run``); ``batch`` says no: that row would go to every recording."""
        self.source = f"csv:{path.stem}"

    def _trajectories(self, recording: str | Path, recording_id: str,
                      log: RunLog | None) -> Estimates:  # fmt: skip
        """The vision baseline's estimates: from the given function, else perceived (logged)."""
        if self.vision_estimates is None:
            return self.vision.estimate(recording, log)
        est = self.vision_estimates(recording)
        if est.recording_id and est.recording_id != recording_id:
            raise InputError(f"--estimator {self.source}: the vision estimates given are of "
                             f"{est.recording_id}, not of {recording_id}")  # fmt: skip
        return est

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Vision estimates of ``recording`` with the properties of its CSV row; the
        imported values are logged as an ``estimates_imported`` event."""
        from perception.importers import BATCH_ADVICE, RUN_ADVICE, apply_properties, csv_row
        from perception.recording import open_recording

        rec = open_recording(recording)
        # the row first: a CSV without this recording's row stops before any perceiving
        row = csv_row(self.path, rec.recording_id, rec.annotation, single_row=self.single_row,
                      advice=RUN_ADVICE if self.single_row else BATCH_ADVICE)
        est = apply_properties(self._trajectories(recording, rec.recording_id, log), row,
                               self.source)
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
    given = options.settings.get("vision_estimates")
    if given is not None and not callable(given):
        raise TypeError(f"settings['vision_estimates'] is a {type(given).__name__}, "
                        "not a function recording -> Estimates")  # fmt: skip
    single = options.settings.get("csv_single_row", True)
    if not isinstance(single, bool):
        raise TypeError(f"settings['csv_single_row'] is a {type(single).__name__}, not a bool")
    vision = VisionEstimator(_perception_config(options), options.progress)
    return CsvEstimator(Path(argument), vision, given, single)


class OracleEstimator:
    """The oracle on a recording of either kind (see the module docstring)."""

    source = "oracle"

    def __init__(self, vision: VisionEstimator,
                 vision_estimates: Callable[[str | Path], Estimates] | None = None,
                 ) -> None:  # fmt: skip
        self.vision = vision
        self.vision_estimates = vision_estimates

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

        if self.vision_estimates is None:
            trajectories = self.vision.estimate(recording, log)
        else:
            trajectories = self.vision_estimates(recording)
            if trajectories.recording_id and trajectories.recording_id != ref.recording_id:
                raise InputError(f"--estimator oracle: the vision estimates given are of "
                                 f"{trajectories.recording_id}, not of {ref.recording_id}")
        est = import_oracle(trajectories, ref.container_id, ref.annotation)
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
    given = options.settings.get("vision_estimates")
    if given is not None and not callable(given):
        raise TypeError(f"settings['vision_estimates'] is a {type(given).__name__}, "
                        "not a function recording -> Estimates")  # fmt: skip
    return OracleEstimator(VisionEstimator(_perception_config(options), options.progress),
                           given)  # fmt: skip
