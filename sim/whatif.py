"""What-if replay: simulate a logged run again from its log alone, or branch it at a frame.

The simulator logs every input it reads (``replay.schema.SIM_INPUTS``), and a run
is deterministic, so the log alone reproduces it (:func:`resimulate`). A branch
(:func:`branch`) runs the same inputs and configuration up to frame K and then
continues with changes: other controller or gripper parameters, safe grasp
on or off, or the person's hands frozen or moved from frame K on. Everything
before K is computed exactly as in the parent (the episode loop is causal), so
``handover compare PARENT BRANCH`` names frame K or later as the first
divergence. The frames before K are re-run without logging and the parent's
own rows of them are carried into the branch (``replay.carry``), so a branch
costs about the frames after K; both carry over what the simulator does not
write (the perception and recording of a ``handover run`` log).

>>> sorted(BRANCH_PARAMETERS)[:3]
['close_steps', 'container_constraint_n', 'deliver_timeout_s']
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from replay.carry import ParentLog, carry_rows, read_parent
from replay.errors import InputError
from replay.estimates import Estimates
from replay.files import output_dir
from replay.log import RunLog, read_episode
from replay.scoring import ScoreParameters
from replay.sim_inputs import SimInputs, inputs_from_episode
from sim.episode_state import EpisodeConfig, EpisodeResult

if TYPE_CHECKING:
    from sim.episode import BranchPoint

# Parameters that act on the controller and the gripper while the episode runs (so a change
# at frame K takes effect from K), with the range a value must lie in.
BRANCH_PARAMETERS: dict[str, tuple[float, float]] = {
    "standoff_m": (0.0, 0.5),
    "hold_standoff_m": (0.0, 0.8),
    "max_person_speed_m_s": (0.0, 2.0),
    "trigger_m": (0.001, 0.1),
    "max_speed_m_s": (0.01, 3.0),
    "max_accel_m_s2": (0.1, 20.0),
    "gain": (0.01, 1.0),
    "close_steps": (1, 2400),
    "hold_steps": (1, 2400),
    "tighter_m": (0.0, 0.05),
    "deliver_timeout_s": (0.5, 30.0),
    "settle_s": (0.1, 10.0),
    "open_s": (0.05, 5.0),
    "effort_override": (0.01, 1.25),
    "container_constraint_n": (1.0, 1000.0),
}


@dataclasses.dataclass(frozen=True)
class WhatIfRun:
    """A re-simulated or branched run: its result, the estimates and config it started from."""

    result: EpisodeResult
    estimates: Estimates
    config: EpisodeConfig


@dataclasses.dataclass(frozen=True)
class BranchChanges:
    """What a branch changes from its frame K on (all optional)."""

    safe_grasp: bool | None = None
    parameters: tuple[tuple[str, float], ...] = ()
    freeze_hand: bool = False
    hand_offset_m: tuple[float, float, float] | None = None
    estimator: str | None = None  # per-frame container pose and hands from this estimator
    recording: str | None = None  # the recording the estimator reads

    def describe(self) -> dict[str, Any]:
        """The changes as a JSON-able dict (logged in the branch's metadata)."""
        out: dict[str, Any] = {}
        if self.safe_grasp is not None:
            out["safe_grasp"] = self.safe_grasp
        if self.parameters:
            out["set"] = dict(self.parameters)
        if self.freeze_hand:
            out["freeze_hand"] = True
        if self.hand_offset_m is not None:
            out["hand_offset_m"] = list(self.hand_offset_m)
        if self.estimator is not None:
            out["estimator"] = self.estimator
            out["recording"] = self.recording
        return out


def parse_set(items: list[str]) -> tuple[tuple[str, float], ...]:
    """``name=value`` strings → checked (name, value) pairs; InputError naming the valid ones."""
    out = []
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in BRANCH_PARAMETERS:
            raise InputError(f"--set {item}: unknown parameter; use one of "
                             f"{', '.join(sorted(BRANCH_PARAMETERS))}")  # fmt: skip
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"--set {item}: {text!r} is not a number") from None
        lo, hi = BRANCH_PARAMETERS[name]
        if not math.isfinite(value):
            raise InputError(f"--set {item}: {name} must be a finite number in "
                             f"[{lo:g}, {hi:g}]")  # fmt: skip
        if not lo <= value <= hi:
            raise InputError(f"--set {item}: {name} must be in [{lo:g}, {hi:g}]")
        if type(getattr(EpisodeConfig(), name) or 0.0) is int and not value.is_integer():
            raise InputError(f"--set {item}: {name} is a whole number of steps; "
                             f"give one in [{lo:g}, {hi:g}]")  # fmt: skip
        out.append((name, value))
    return tuple(out)


RUN_FILES = ("run.rrd", "run.mcap")
"""The logs a what-if run writes into its output folder (``scores.json`` beside them)."""


def check_output(log_path: Path, out: Path, what: str = "branched from",
                 given: Path | None = None) -> None:  # fmt: skip
    """InputError (one line) when writing a what-if run into ``out`` would replace the log
    ``log_path`` it reads (``out/run.{rrd,mcap}`` is that file): the parent's logs and
    scores would be lost. ``given`` is the ``--out`` typed when ``out`` is a folder under
    it (a sweep's). Nothing is created (``replay.files.output_dir`` makes the folder)."""
    src = Path(log_path)
    for name in RUN_FILES:
        target = Path(out) / name
        if src.exists() and target.exists() and os.path.samefile(src, target):
            where = (f"--out {given}: its folder {out}" if given is not None
                     else f"--out {out}: writing there")  # fmt: skip
            raise InputError(f"{where} would overwrite {log_path}, the log being {what} "
                             "(and its scores); give another output folder")  # fmt: skip


def config_from_logged(config: dict[str, Any]) -> EpisodeConfig:
    """The :class:`EpisodeConfig` a run logged in ``meta/run`` (paths and score parameters
    restored); unknown keys (a newer simulator) are an InputError."""
    known = {f.name for f in dataclasses.fields(EpisodeConfig)}
    extra = set(config) - known
    if extra:
        raise InputError("logged config has parameters this simulator does not know: "
                         f"{', '.join(sorted(extra))}; use the version that wrote the log")
    values = dict(config)
    for key in ("effort_model_path", "cache_dir"):
        if values.get(key) is not None:
            values[key] = Path(values[key])
    if isinstance(values.get("score_params"), dict):
        values["score_params"] = ScoreParameters(**values["score_params"])
    return EpisodeConfig(**values)


PER_FRAME = ("centroid_m", "centroid_raw_m", "orientation_xyzw", "hands_m", "hands_raw_m",
             "boxes_px", "filling_probs")
"""The per-frame arrays of an :class:`Estimates` record (what a branch can change from K)."""


def _from_estimator(est: Estimates, at_frame: int, changes: BranchChanges) -> Estimates:
    """``est`` with its per-frame arrays from frame K on taken from ``changes.estimator`` run
    on ``changes.recording`` (the shape, mass and filling stay: the container body was built
    from them before K)."""
    from replay.estimator import load_estimator

    if not changes.recording:
        raise InputError(f"--estimator {changes.estimator}: give the recording it reads "
                         "with --recording")  # fmt: skip
    new = load_estimator(str(changes.estimator)).estimate(changes.recording)
    if new.n_frames != est.n_frames or (new.recording_id and est.recording_id
                                        and new.recording_id != est.recording_id):
        raise InputError(f"--recording {changes.recording}: {new.recording_id} with "
                         f"{new.n_frames} frames, but the run is of {est.recording_id} with "
                         f"{est.n_frames} frames; give the run's own recording")  # fmt: skip
    arrays = {}
    for name in PER_FRAME:
        a = getattr(est, name).copy()
        a[at_frame:] = getattr(new, name)[at_frame:]
        arrays[name] = a
    return dataclasses.replace(est, **arrays)


def _changed_config(cfg: EpisodeConfig, changes: BranchChanges) -> EpisodeConfig:
    """``cfg`` with the safe-grasp switch and the ``--set`` parameters of ``changes``."""
    if changes.safe_grasp is not None:
        cfg = dataclasses.replace(cfg, safe_grasp=changes.safe_grasp)
    for name, value in changes.parameters:
        kind = type(getattr(EpisodeConfig(), name) or 0.0)
        # a field named at run time (a known numeric EpisodeConfig field, see parse_set)
        field_value: dict[str, Any] = {name: int(value) if kind is int else value}
        cfg = dataclasses.replace(cfg, **field_value)
    return cfg


def _changed_estimates(est: Estimates, at_frame: int, changes: BranchChanges) -> Estimates:
    """``est`` with per-frame arrays from another estimator, and the hands frozen at frame K
    and/or offset (m, world), from frame K on."""
    if changes.estimator is not None:
        est = _from_estimator(est, at_frame, changes)
    if not changes.freeze_hand and changes.hand_offset_m is None:
        return est
    hands = est.hands_m.copy()
    if changes.freeze_hand:
        hands[at_frame:] = hands[at_frame]
    if changes.hand_offset_m is not None:
        hands[at_frame:] += np.asarray(changes.hand_offset_m, dtype=np.float64)
    return dataclasses.replace(est, hands_m=hands)


def _run(parent: ParentLog, inputs: SimInputs, est: Estimates, cfg: EpisodeConfig, out: Path,
         metadata: dict[str, Any], branch_point: BranchPoint | None,
         config_changes: tuple[tuple[int, EpisodeConfig], ...] = ()) -> EpisodeResult:
    """Simulate into ``out/run.{rrd,mcap}``; the parent's rows the simulator does not write
    are carried over (``replay.carry``): at the start for a re-simulation, at frame K with
    the prefix's own rows for a branch."""
    from sim.episode import run_episode

    meta = {k: v for k, v in inputs.metadata.items()
            if k not in ("schema_version", "run_id", "recording_id", "package_version",
                         "git_commit", "seed")}  # fmt: skip
    meta.update(metadata)
    with RunLog(out, stem="run", recording_id=est.recording_id, metadata=meta,
                seed=inputs.seed) as log:  # fmt: skip
        if branch_point is None or branch_point.parent is None:
            carry_rows(log, parent, {})  # perception, recording: everything but the simulation
        return run_episode(est, inputs.true_mass_kg, cfg, log, branch_point, config_changes)


def resimulate(log_path: Path, out: Path) -> WhatIfRun:
    """Run the simulator again on the inputs logged in ``log_path``; logs into ``out``
    (InputError, one line, when ``out`` holds ``log_path`` itself or cannot be made)."""
    check_output(log_path, out, "re-simulated")
    parent = read_parent(log_path)
    inputs = inputs_from_episode(parent.episode)
    cfg = config_from_logged(inputs.config)
    changes = tuple((k, config_from_logged(c)) for k, c in inputs.config_changes)
    output_dir(out, "--out")  # a file or not creatable: one line, before simulating
    meta = {"command": "resimulate", "resimulated_from": str(log_path)}
    result = _run(parent, inputs, inputs.estimates, cfg, out, meta, None, changes)
    return WhatIfRun(result, inputs.estimates, cfg)


def _last_frame(ep: Any) -> int:
    """The last video frame the logged run simulated (its scores row), or the inputs' end."""
    ch = ep.get("scores")
    if ch is not None and len(ch):
        return int(ch.frames[-1])
    return int(inputs_from_episode(ep).estimates.n_frames)


def _check_frame(at_frame: int, last: int) -> None:
    """InputError (one line) when ``at_frame`` is not a frame of a run that ended at ``last``."""
    if not 0 <= at_frame < last:
        raise InputError(f"--at-frame {at_frame}: outside the run (frames 0-{last - 1}); "
                         "pick a frame before the run ended")  # fmt: skip


def _check_changes(changes: BranchChanges, at_frame: int, n_frames: int, last: int) -> None:
    """InputError (one line) for changes a branch at ``at_frame`` cannot make: a non-finite
    hand offset or parameter, or a change of the person's per-frame estimates (hands,
    container pose) at a frame past the ``n_frames`` the recording has (the run then holds
    the last pose until its frame ``last - 1``: nothing there to change from K on)."""
    parse_set([f"{name}={float(value)!r}" for name, value in changes.parameters])
    offset = changes.hand_offset_m
    if offset is not None and not all(math.isfinite(float(v)) for v in offset):
        raise InputError(f"--hand-offset {','.join(f'{float(v):g}' for v in offset)}: "
                         "X,Y,Z must be finite numbers (metres)")  # fmt: skip
    person = [flag for flag, on in (("--freeze-hand", changes.freeze_hand),
                                    ("--hand-offset", offset is not None),
                                    ("--estimator", changes.estimator is not None)) if on]
    if person and at_frame >= n_frames:
        frames = f"frames 0-{n_frames - 1}" if n_frames else "no frames"
        raise InputError(f"--at-frame {at_frame}: {person[0]} changes the person's recorded "
                         f"frames, and the recording has {frames} (the run holds the last "
                         f"pose from there to frame {last - 1}); pick a frame in 0-"
                         f"{n_frames - 1}")  # fmt: skip


def branch(log_path: Path, at_frame: int, changes: BranchChanges, out: Path,
           log_prefix: bool = False) -> WhatIfRun:  # fmt: skip
    """The logged run, identical up to frame ``at_frame``, then continued with ``changes``.

    The frames before ``at_frame`` are simulated again without logging (only what the
    controller reads is measured) and the parent's own rows of them are carried into the
    branch (``replay.carry``): the same log at about the cost of the frames after K.
    ``log_prefix=True`` measures and logs the prefix like the parent did (slower; the
    reference the carried prefix is tested against). Bad input (a frame outside the run, a
    change it cannot make there, ``out`` holding ``log_path`` itself or not a folder that can
    be made) is an InputError before any simulation."""
    check_output(log_path, out)
    parent_log = read_parent(log_path)
    ep = parent_log.episode
    inputs = inputs_from_episode(ep)
    last = _last_frame(ep)
    _check_frame(at_frame, last)
    _check_changes(changes, at_frame, inputs.estimates.n_frames, last)
    output_dir(out, "--out")  # a file or not creatable: one line, before simulating
    cfg = config_from_logged(inputs.config)
    after = _changed_config(config_from_logged(inputs.config_at(at_frame)), changes)
    # the parent's own changes: as they were before K, with this branch's on top after it
    switches = tuple((k, config_from_logged(c) if k < at_frame
                      else _changed_config(config_from_logged(c), changes))
                     for k, c in inputs.config_changes if k != at_frame)  # fmt: skip
    est = _changed_estimates(inputs.estimates, at_frame, changes)
    parent = {"run_id": ep.metadata.get("run_id"), "log": str(log_path), "at_frame": at_frame,
              "changes": changes.describe()}  # fmt: skip
    from sim.episode import BranchPoint
    from sim.episode_log import PrefixMismatchError

    meta = {"command": "branch", "parent": parent}
    try:
        point = BranchPoint(at_frame, after, None if log_prefix else parent_log)
        result = _run(parent_log, inputs, est, cfg, out, meta, point, switches)
    except PrefixMismatchError as exc:
        print(f"branch: {exc}; simulating the prefix again with logging (slower)",
              file=sys.stderr)  # fmt: skip
        result = _run(parent_log, inputs, est, cfg, out, meta, BranchPoint(at_frame, after),
                      switches)  # fmt: skip
    return WhatIfRun(result, est, after)


@dataclasses.dataclass(frozen=True)
class SweepRow:
    """One branch of a sweep: the value, where it was written, its outcome and scores."""

    value: float
    out: Path
    outcome: str
    scores: dict[str, float]


def _sweep_one(job: tuple[Path, int, str, float, Path]) -> SweepRow:
    log_path, at_frame, name, value, out = job
    run = branch(log_path, at_frame, BranchChanges(parameters=((name, value),)), out)
    return SweepRow(value, out, run.result.outcome, dict(run.result.scores))


def sweep(log_path: Path, at_frame: int, name: str, values: list[float], out: Path,
          workers: int = 2, progress: bool = False) -> list[SweepRow]:  # fmt: skip
    """One branch of ``log_path`` at ``at_frame`` per value of parameter ``name``, run on
    ``workers`` processes; each into ``out/<name>=<value>/``. Rows in the order of values.
    Bad input (a value out of range or not finite, two values for one folder, a folder that
    holds ``log_path`` or cannot be made) is an InputError before any work."""
    parse_set([f"{name}={float(v)!r}" for v in values])  # range checks before any work
    jobs = [(log_path, at_frame, name, v, out / f"{name}={v:g}") for v in values]
    folders: dict[Path, float] = {}
    for _, _, _, v, folder in jobs:
        if folder in folders:
            raise InputError(f"--set {name}={v:g}: {folders[folder]!r} and {v!r} would both "
                             f"be written to {folder}; give distinct values")  # fmt: skip
        folders[folder] = v
        check_output(log_path, folder, given=out)
    ep = read_episode(log_path)
    inputs_from_episode(ep)  # a log without inputs fails before any work
    _check_frame(at_frame, _last_frame(ep))
    output_dir(out, "--out")  # a file or not creatable: one line, before simulating
    if workers <= 1 or len(jobs) == 1:
        return [_sweep_one(j) for j in _progress(jobs, progress)]
    import multiprocessing as mp

    # spawn: a RunLog's flusher thread does not survive a fork
    with mp.get_context("spawn").Pool(min(workers, len(jobs)), maxtasksperchild=8) as pool:
        return list(_progress(pool.imap(_sweep_one, jobs), progress, total=len(jobs)))


def _progress(items: Any, on: bool, total: int | None = None) -> Any:
    if not on:
        return items
    from tqdm import tqdm

    return tqdm(items, total=total, desc="sweep", unit="branch")


def write_sweep_table(rows: list[SweepRow], name: str, out: Path) -> tuple[Path, Path]:
    """``out/sweep.csv`` (value, outcome, scores, folder) and ``out/sweep.png`` (scores
    against the value, failures marked), both written atomically; returns their paths."""
    import csv
    import io

    from replay.dataset import atomic_write_bytes

    keys = ("human_safety_1", "object_safety_1", "object_safety_measured_1", "delivery_1")
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow([name, "outcome", *keys, "folder"])
    for r in rows:
        writer.writerow([f"{r.value:g}", r.outcome, *(f"{r.scores[k]:.6f}" for k in keys),
                         r.out.name])  # fmt: skip
    csv_path, png_path = out / "sweep.csv", out / "sweep.png"
    atomic_write_bytes(csv_path, buf.getvalue().encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    xs = [r.value for r in rows]
    for k, label in zip(keys, ("ψ_h", "ψ_f", "ψ̄_f", "Δ"), strict=True):
        ax.plot(xs, [r.scores[k] for r in rows], marker="o", label=label)
    for r in rows:
        if r.outcome != "delivered":
            ax.axvline(r.value, color="red", alpha=0.25)
            ax.annotate(r.outcome, (r.value, 0.02), rotation=90, fontsize=7, color="red")
    ax.set_xlabel(name)
    ax.set_ylabel("score")
    ax.set_ylim(-0.02, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(f"sweep of {name} (failures in red)")
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png")
    plt.close(fig)
    atomic_write_bytes(png_path, png.getvalue())
    return csv_path, png_path
