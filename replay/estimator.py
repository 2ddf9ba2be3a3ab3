"""Estimators as plug-ins: whatever turns a recording into an :class:`Estimates` record.

An *estimator* reads one recording (a RECORDING argument: a dataset folder, a video of
the recording, ``ROOT/C1/<stem>``) and returns the per-frame hands, container pose,
shape, filling and mass the simulator needs (:class:`replay.estimates.Estimates`). Given
a :class:`replay.log.RunLog`, it logs its own stages into it (the vision baseline logs
masks, keypoints, LoDE, filling per view, ...), so one run log holds perception and
simulation side by side.

Estimators are found through the entry-point group ``handover.estimators``. An entry
point names a *factory* ``(argument, options) -> Estimator``: ``argument`` is what follows
the first ``:`` of the name given on the command line (``csv:FILE`` → ``"FILE"``, ``None``
without a colon), ``options`` the verb's common settings (:class:`EstimatorOptions`).
Built in: ``vision`` (the vision baseline, :mod:`perception.estimators`), ``oracle``
(the recording's ground truth: :class:`OracleEstimator` here on synthetic recordings;
registered from :mod:`perception.estimators`, which on a real recording puts the
annotated properties over the vision trajectories), ``npz:FILE`` (a saved estimates
file) and ``csv:FILE`` (a CORSMAL challenge CSV, hands and trajectories from the vision
baseline). A package of
yours registers more in its own ``pyproject.toml``::

    [project.entry-points."handover.estimators"]
    mine = "my_perception.handover:make_estimator"

and then ``handover run REC --estimator mine`` and ``handover simulate REC --estimator
mine`` use it. Loading an estimator imports only its own module.

>>> split_name("csv:team.csv"), split_name("vision")
(('csv', 'team.csv'), ('vision', None))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from replay.errors import InputError
from replay.estimates import Estimates

if TYPE_CHECKING:
    from replay.dataset import RecordingPaths, RecordingRef
    from replay.log import RunLog

ENTRY_POINT_GROUP = "handover.estimators"

# Names whose argument is required, for the list of known names (``csv:FILE``).
_ARGUMENT_HINTS = {"csv": "csv:FILE", "npz": "npz:FILE"}


@dataclasses.dataclass(frozen=True)
class EstimatorOptions:
    """Settings a verb hands every estimator factory.

    ``seed`` for anything random, ``progress`` whether to show progress bars;
    ``settings`` verb-specific extras an estimator may read and others ignore
    (``run`` passes its perception options as ``settings["perception"]``; ``batch``
    passes ``settings["vision_estimates"]``, a function recording → the vision
    baseline's :class:`Estimates` of it — a finished folder's, else perceived without a
    log — which ``csv:FILE`` builds on instead of perceiving and logging itself, so a
    batch perceives each recording once and a csv run's log does not depend on whether
    the vision run had finished; and ``settings["csv_single_row"]``, False unless the batch
    has one recording: ``csv:FILE`` then matches rows by id only, never taking a one-row
    CSV as a recording's whose id is unknown, which would give that row to every recording).
    """

    seed: int = 0
    progress: bool = False
    settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@runtime_checkable
class Estimator(Protocol):
    """Recording in, :class:`Estimates` out.

    ``source`` names the estimates (``Estimates.source`` and the run log's
    ``source`` metadata); :meth:`estimate` logs into ``log`` when one is given
    (frame-timeline entities of :mod:`replay.schema`, or events) and leaves it open.
    """

    source: str

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Estimates of one recording (lengths m, masses kg, volumes mL, per frame at 30 Hz)."""
        ...


EstimatorFactory = Callable[[str | None, EstimatorOptions], Estimator]


def split_name(name: str) -> tuple[str, str | None]:
    """``"csv:FILE"`` → ``("csv", "FILE")``; ``"vision"`` → ``("vision", None)``."""
    base, sep, argument = name.partition(":")
    return base, (argument if sep else None)


def available() -> dict[str, EntryPoint]:
    """Registered estimator name → its entry point, sorted by name."""
    return {ep.name: ep for ep in sorted(entry_points(group=ENTRY_POINT_GROUP),
                                         key=lambda e: e.name)}  # fmt: skip


def known_names() -> str:
    """The registered names as a user types them (``csv:FILE``), comma-separated."""
    return ", ".join(_ARGUMENT_HINTS.get(n, n) for n in available()) or "(none registered)"


def load_estimator(name: str, options: EstimatorOptions | None = None) -> Estimator:
    """The estimator registered as ``name`` (``csv:FILE`` passes ``FILE`` to its factory).

    Raises :class:`InputError` (one line, exit 2) for an unknown name, listing the known
    ones, and when the registered object is not an estimator factory.
    """
    base, argument = split_name(name)
    eps = available()
    if base not in eps:
        raise InputError(f"--estimator {name}: unknown estimator; known: {known_names()}")
    try:
        factory = eps[base].load()
    except ImportError as exc:
        raise InputError(f"--estimator {name}: {eps[base].value} cannot be imported ({exc}); "
                         "install the package that provides it") from None  # fmt: skip
    estimator = factory(argument, options or EstimatorOptions())
    if not isinstance(estimator, Estimator):
        raise InputError(f"--estimator {name}: {eps[base].value} returned "
                         f"{type(estimator).__name__}, not an estimator (source + estimate())")
    return estimator


def _no_argument(name: str, argument: str | None) -> None:
    if argument is not None:
        raise InputError(f"--estimator {name}:{argument}: {name} takes no argument")


# -- the built-ins that need nothing but replay ---------------------------------------
class OracleEstimator:
    """The recording's ground truth as estimates (``source="oracle"``); logs nothing."""

    source = "oracle"

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """Exact estimates from the recording's ``gt/`` and annotation row."""
        from replay.dataset import GroundTruth, locate_recording
        from replay.oracle import oracle_estimates

        rec = locate_recording(recording)  # either layout
        row = rec.annotation
        if row is None:
            raise InputError(f"{rec.annotation_source}: no annotation row for "
                             f"{rec.recording_id}; the oracle needs it")  # fmt: skip
        if not rec.ground_truth.exists():
            raise InputError(oracle_without_ground_truth(rec, recording))
        return oracle_estimates(rec.recording_id,
                                GroundTruth.load(rec.ground_truth, masks=False), row)  # fmt: skip


def oracle_without_ground_truth(rec: RecordingRef | RecordingPaths,
                                recording: str | Path) -> str:  # fmt: skip
    """The one line said when the oracle is asked for a recording without per-frame ground
    truth (a real CCM recording): what it can give instead."""
    return (f"{rec.ground_truth}: no per-frame ground truth for {rec.recording_id} (a real "
            "recording); the oracle knows its properties from the annotation but not the "
            "container and hand trajectories the simulator follows: use the vision estimator, "
            "or `handover import-estimates oracle --estimates <perception estimates.npz> "
            f"--recording {recording}` and simulate those")


def oracle(argument: str | None, options: EstimatorOptions) -> Estimator:
    """Factory of ``oracle``."""
    _no_argument("oracle", argument)
    return OracleEstimator()


class NpzEstimator:
    """A saved estimates file (``Estimates.save``); its own ``source``; logs nothing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.estimates = Estimates.load(path)
        self.source = self.estimates.source

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """The file's estimates, refused when they are of another recording."""
        from replay.dataset import locate_recording

        rid = locate_recording(recording).recording_id
        if self.estimates.recording_id and self.estimates.recording_id != rid:
            raise InputError(f"{self.path}: estimates of {self.estimates.recording_id}, not of "
                             f"{rid}; pass the matching file")  # fmt: skip
        return self.estimates


def npz(argument: str | None, options: EstimatorOptions) -> Estimator:
    """Factory of ``npz:FILE``."""
    if not argument:
        raise InputError("--estimator npz: give the file, npz:FILE")
    return NpzEstimator(Path(argument))

