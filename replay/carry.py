"""Carry rows of a parent log into a new log (what-if branches and re-simulations).

A branch (``handover branch``) or a re-simulation (``handover resimulate``) writes a new
log. What the simulator does not write is carried over from the parent unchanged, so
``handover compare PARENT CHILD`` only sees what the simulation changed:

* every entity that is not a simulator output (:func:`is_sim_output`): the perception
  stages, the recording (cameras, video), ground truth, and the events that the simulator
  did not log (:func:`is_sim_event`: perception's own, the recording's warnings);
* for a branch, the simulator's own rows before frame K: the branch re-runs its prefix
  without writing it, counting the rows it would have written per entity, and takes the
  parent's first that many rows instead (:func:`carry_rows`). The prefix is computed
  exactly as in the parent (the episode loop is causal and deterministic) and every
  simulator entity is logged in time order, so those rows are the prefix's own.

``meta/run`` is not carried: the new log writes its own (provenance and the parent).
Pure I/O glue over :class:`replay.log.RunLog` and :class:`replay.episode.Episode`.

>>> is_sim_output("robot/joints"), is_sim_output("world/container/pose")
(True, False)
>>> from replay.schema import Event
>>> is_sim_event(Event("grasp")), is_sim_event(Event("phase", detail={"stage": "tracking"}))
(True, False)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

from replay import schema
from replay.log import RunLog, read_episode
from replay.log_contents import Channel, Episode
from replay.schema import Event, Kind, Timeline

_NS_PER_STEP_NUM = schema.PHYSICS_RATE_HZ


@dataclasses.dataclass(frozen=True)
class ParentLog:
    """A parent log read back to carry rows from: its episode and, for an ``.mcap`` of this
    schema, each entity's encoded messages in row order (copied as they are, not encoded
    again: :meth:`replay.log.RunLog.log_encoded_rows`)."""

    episode: Episode
    messages: Mapping[str, Sequence[bytes]] = dataclasses.field(default_factory=dict)


def read_parent(path: str | Path) -> ParentLog:
    """Read a parent log (every entity, media too) for :func:`carry_rows`."""
    from replay.log.keys import MCAP_MAGIC
    from replay.log.read import check_file

    p = Path(path)
    if check_file(p).startswith(MCAP_MAGIC):
        from replay.log.read_mcap import read_mcap_messages

        ep, messages = read_mcap_messages(p)
        if ep.metadata.get("schema_version") == schema.SCHEMA_VERSION:
            return ParentLog(ep, messages)
        return ParentLog(ep)
    return ParentLog(read_episode(p, include_heavy=True))


def is_sim_output(path: str) -> bool:
    """True for an entity the simulator writes (``schema.SIM_OUTPUT_PREFIXES``, its inputs
    included) and ``meta/run``; the ``events`` entity holds both kinds (:func:`is_sim_event`)."""
    return path == schema.META_RUN.path or path.startswith(schema.SIM_OUTPUT_PREFIXES)


def is_sim_event(event: Event) -> bool:
    """True for an event the simulator logged: its name is one of
    ``schema.SIM_EVENT_NAMES`` and it names no perception ``stage`` (perception's own
    ``phase`` events do; the simulator's never)."""
    return event.name in schema.SIM_EVENT_NAMES and "stage" not in event.detail


def _step(t_ns: int) -> int:
    """The physics step whose sim time is ``t_ns`` (exact inverse of ``schema.step_to_ns``)."""
    step = (int(t_ns) * _NS_PER_STEP_NUM) // schema.NS_PER_S
    if schema.step_to_ns(step) != int(t_ns):
        raise ValueError(f"sim time {t_ns} ns is not a physics step")
    return step


def copy_rows(log: RunLog, ch: Channel, rows: range | list[int],
              messages: Sequence[bytes] | None = None) -> None:  # fmt: skip
    """Log rows ``rows`` (indexes into ``ch``) of a parent channel into ``log``, at the same
    frame / sim time, with the same values (the readers return exactly what was logged);
    with the parent's encoded ``messages`` of the channel, the ``.mcap`` gets those."""
    entity = ch.entity
    if entity.kind is Kind.VIDEO:
        log.log_static(entity, ch.info.get("codec", "av1"))
    if entity.timeline is Timeline.STATIC:
        if len(ch) and entity.kind is not Kind.VIDEO:
            log.log_static(entity, ch.values[-1])
        return
    frames, times, values = ch.frames, ch.times_ns, ch.values
    if messages is not None and len(messages) == len(ch):  # all at once, as they are
        frame_timeline = entity.timeline is Timeline.FRAME
        log.log_encoded_rows(entity, [(int(frames[r]) if frame_timeline else _step(int(times[r])),
                                       values[r], messages[r]) for r in rows])  # fmt: skip
        return
    for r in rows:
        if entity.timeline is Timeline.FRAME:
            log.log(entity, values[r], frame=int(frames[r]))
        else:
            log.log(entity, values[r], step=_step(int(times[r])))


def carry_rows(log: RunLog, parent: ParentLog, sim_rows: Mapping[str, int]) -> None:
    """Write into ``log`` the parent's rows that the new run does not compute: every row of
    its non-simulator entities and non-simulator events, and the first ``sim_rows[path]``
    rows of each simulator entity (``"events"``: of its simulator events), in the parent's
    order (so rows at equal times keep their order)."""
    ep = parent.episode
    for path in sorted(ep.channels):
        ch = ep.channels[path]
        messages = parent.messages.get(path)
        if path == schema.EVENTS.path:
            n_sim = int(sim_rows.get(path, 0))
            keep = []
            for r, ev in enumerate(ch.values):
                if not is_sim_event(ev):
                    keep.append(r)
                elif n_sim > 0:
                    keep.append(r)
                    n_sim -= 1
            if n_sim > 0:
                raise ValueError(f"{ep.path}: fewer simulator events than the branch's "
                                 "prefix logged; the log is not this simulator's")  # fmt: skip
            copy_rows(log, ch, keep, messages)
        elif not is_sim_output(path):
            copy_rows(log, ch, range(len(ch)), messages)
        elif path in sim_rows:
            n = int(sim_rows[path])
            if n > len(ch):
                raise ValueError(f"{ep.path}: {path} has {len(ch)} rows, the branch's "
                                 f"prefix logged {n}; the log is not this simulator's")  # fmt: skip
            copy_rows(log, ch, range(n), messages)
