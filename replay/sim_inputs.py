"""What a simulator run read, recovered from its log (schema.SIM_INPUTS).

The simulator logs its inputs exactly (float64 in both formats): the per-frame
container pose and hand keypoints it replays, the shape, width profile and
properties, the true mass, and in ``meta/run`` its configuration, seed and
effort model. :func:`inputs_from_episode` turns them back into the
:class:`replay.estimates.Estimates` record and the run's settings, so
``handover resimulate`` and ``handover branch`` need neither the recording nor
perception. Pure: no I/O beyond the given :class:`replay.log_contents.Episode`.

>>> from replay.log import read_episode                       # doctest: +SKIP
>>> inputs = inputs_from_episode(read_episode("recordings/golden/demo.mcap"))  # doctest: +SKIP
>>> inputs.estimates.n_frames, inputs.config["safe_grasp"]    # doctest: +SKIP
(210, True)
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from replay import schema
from replay.errors import InputError
from replay.estimates import Estimates
from replay.log_contents import Episode

FloatArray = np.ndarray


@dataclasses.dataclass(frozen=True)
class SimInputs:
    """A logged run's inputs: estimates, true mass (kg), config (as logged), seed, metadata,
    and the configurations it changed to during the run: (video frame, config as logged),
    in frame order (a what-if branch's)."""

    estimates: Estimates
    true_mass_kg: float
    config: dict[str, Any]
    seed: int
    metadata: dict[str, Any]
    config_changes: tuple[tuple[int, dict[str, Any]], ...] = ()

    def config_at(self, frame: int) -> dict[str, Any]:
        """The configuration in effect at video frame ``frame``."""
        out = self.config
        for at, config in self.config_changes:
            if at <= frame:
                out = config
        return out


def has_sim_inputs(ep: Episode) -> bool:
    """True when the log holds what the simulator read (a simulator log of this schema)."""
    return schema.SIM_INPUT_PROPERTIES.path in ep and schema.SIM_INPUT_CONTAINER_POSE.path in ep


def inputs_from_episode(ep: Episode) -> SimInputs:
    """The inputs of the simulator run logged in ``ep``; InputError (one line) when the log
    has none (a perception-only log, or one written before the simulator logged them)."""
    config_ch = ep.get(schema.SIM_INPUT_CONFIG.path)
    if config_ch is not None and len(config_ch):
        config = dict(config_ch.last())
    else:  # written before the simulator logged its own config: the caller's copy
        config = dict(ep.metadata.get("config") or {})
    if not has_sim_inputs(ep) or not config:
        raise InputError(
            f"{ep.path}: no simulator inputs in this log (a perception-only log, or one "
            "written before simulator inputs were logged); run handover simulate again")
    props = dict(zip(schema.SIM_INPUT_PROPERTIES.fields,
                     np.asarray(ep.require(schema.SIM_INPUT_PROPERTIES).last(), np.float64),
                     strict=True))  # fmt: skip
    n_frames = int(props["n_frames_1"])
    poses = _per_frame(ep, schema.SIM_INPUT_CONTAINER_POSE.path, n_frames, (7,))
    hands = np.stack([
        _per_frame(ep, schema.entity(schema.SIM_INPUT_HAND_KEYPOINTS, side=s).path, n_frames,
                   (schema.N_HAND_KEYPOINTS, 3))
        for s in schema.SIDES], axis=1)  # fmt: skip
    shape_ch = ep.get(schema.SIM_INPUT_SHAPE.path)
    shape = (np.asarray(shape_ch.last(), np.float64).reshape(-1, 3) if shape_ch is not None
             and len(shape_ch) else np.zeros((0, 3)))  # fmt: skip
    prof_ch = ep.get(schema.SIM_INPUT_PROFILE.path)
    profile = (np.asarray(prof_ch.last(), np.float64)[:, [2, 0]] if prof_ch is not None
               and len(prof_ch) else np.zeros((0, 2)))  # fmt: skip
    source = ep.require(schema.SIM_INPUT_SOURCE).last()
    base = Estimates.empty(str(source["recording_id"]), n_frames, str(source["source"]))
    est = dataclasses.replace(
        base,
        centroid_m=poses[:, :3].copy(),
        orientation_xyzw=poses[:, 3:].copy(),
        hands_m=hands,
        shape_points_m=shape,
        width_profile_m=profile,
        width_top_m=props["width_top_m"],
        width_bottom_m=props["width_bottom_m"],
        width_max_m=props["width_max_m"],
        height_m=props["height_m"],
        volume_ml=props["volume_ml"],
        filling_class=str(source["filling_class"]),
        container_mass_kg=props["container_mass_kg"],
        filling_mass_kg=props["filling_mass_kg"],
        mass_kg=props["mass_kg"],
        frame_rate_hz=props["frame_rate_hz"],
    )
    masses = np.asarray(ep.require(schema.MASSES).last(), np.float64)
    return SimInputs(est, float(masses[1]), config, int(ep.metadata.get("seed", 0)),
                     dict(ep.metadata), _config_changes(ep))  # fmt: skip


def _config_changes(ep: Episode) -> tuple[tuple[int, dict[str, Any]], ...]:
    """SIM_INPUT_CONFIG_CHANGE's rows as (frame, config) pairs in frame order."""
    ch = ep.get(schema.SIM_INPUT_CONFIG_CHANGE.path)
    if ch is None or not len(ch):
        return ()
    for value in ch.values:
        if not isinstance(value, dict):
            raise InputError(f"{ep.path}: {ch.path} holds {type(value).__name__} rows, not "
                             "configurations; the log is corrupt")  # fmt: skip
    return tuple((int(f), dict(v)) for f, v in zip(ch.frames, ch.values, strict=True))


def _per_frame(ep: Episode, path: str, n_frames: int, shape: tuple[int, ...]) -> FloatArray:
    """Rows of a per-frame input entity as a (n_frames, *shape) array (NaN where absent)."""
    out = np.full((n_frames, *shape), np.nan)
    ch = ep.get(path)
    if ch is None or len(ch) == 0:
        raise InputError(f"{ep.path}: simulator input {path} is missing; the log is incomplete")
    frames = np.asarray(ch.frames, dtype=np.int64)
    keep = (frames >= 0) & (frames < n_frames)
    out[frames[keep]] = ch.stacked()[keep].reshape(-1, *shape)
    return out
