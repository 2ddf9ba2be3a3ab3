"""The one logging API every stage writes through: :class:`RunLog`.

>>> import tempfile
>>> from replay import schema
>>> with tempfile.TemporaryDirectory() as d:
...     with RunLog(d, recording_id="C1/s0_fi3_fu2_b0_l0", seed=0) as log:
...         log.log(schema.ROBOT_JOINTS, [0.0] * 6, step=8)
...     sorted(p.name for p in Path(d).iterdir())
['run.mcap', 'run.rrd']

Rows carry both timelines: a FRAME entity at frame ``f`` gets
``sim_time = frame_to_ns(f)``; a SIM_TIME entity at physics step ``s`` gets
``sim_time = step_to_ns(s)`` and the frame it falls into. Values are checked
per kind (:mod:`replay.log.validate`) before any sink sees them. Files are
written in place (``<out_dir>/<stem>.rrd`` / ``.mcap``) so that a killed run
leaves a readable prefix; :meth:`RunLog.close` writes both footers. What a
killed writer loses:

* ``.mcap``: chunks are cut whenever the logged sim time has moved by
  :data:`FLUSH_EVERY_FRAMES` frames (about a second), so the file's bytes
  depend on the logged rows alone (same rows, same bytes) and at most the last
  second of sim time is lost;
* ``.rrd``: rows are buffered per entity and sent as columns at most
  :data:`RRD_FLUSH_EVERY_S` seconds of *wall* time after they were logged (a
  background flusher writes them even when the writer stalls), so at most the
  last second of work is lost. A stage faster than real time (the simulator
  runs ~15×) thus sends a few large column batches instead of one per sim
  second: Rerun's cost is per batch, not per row.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import subprocess
import threading
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Protocol

import replay
from replay import schema
from replay.errors import SchemaError
from replay.log.validate import VIDEO_CODECS, checker, normalize
from replay.schema import Entity, Event, Kind, Timeline

if TYPE_CHECKING:
    from replay.log.live import LiveConfig

FORMATS: tuple[str, ...] = ("rrd", "mcap")
FLUSH_EVERY_FRAMES = schema.FRAME_RATE_HZ  # one second of frames
"""MCAP chunks are cut every this many frames of logged sim time."""
RRD_FLUSH_EVERY_S = 1.0
"""Rerun rows reach the file at most this many wall-clock seconds after they were logged."""
_FLUSH_NS = schema.frame_to_ns(FLUSH_EVERY_FRAMES)
_RESERVED = ("schema_version", "run_id", "recording_id", "package_version", "git_commit", "seed")


class _Sink(Protocol):
    wall_clock_flush: bool  # flushed on the wall clock (True) or at sim-time marks (False)

    def write_static(self, entity: Entity, value: object) -> None: ...
    def write(self, entity: Entity, frame: int, t_ns: int, value: object) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def _close_sinks(sinks: list[_Sink]) -> None:
    """Close every sink, then re-raise the first error. Every sink is told first
    (``begin_close``: write what is buffered); those that wait for live clients at the end
    (``lingers``) are closed last, so the clients take in the run's last messages while
    the files are finished."""
    errors: list[BaseException] = []
    lingering = [k for k in sinks if getattr(k, "lingers", False)]
    for sink in sinks:  # in order: a file sink sends its mirrors their last rows first
        begin = getattr(sink, "begin_close", None)
        try:
            if begin is not None:
                begin()
        except Exception as exc:  # noqa: BLE001 - re-raised below after closing all
            errors.append(exc)
    for sink in [k for k in sinks if k not in lingering] + lingering:
        try:
            sink.close()
        except Exception as exc:  # noqa: BLE001 - re-raised below after closing all
            errors.append(exc)
    sinks.clear()
    if errors:
        raise errors[0]


def _finalize(sinks: list[_Sink], stop: threading.Event, lock: threading.Lock) -> None:
    """Close a RunLog nobody closed (garbage collection, interpreter exit)."""
    stop.set()
    with lock:
        _close_sinks(sinks)


def _flush_loop(ref: weakref.ReferenceType[RunLog], stop: threading.Event, every_s: float
                ) -> None:
    """Flush a RunLog's wall-clock sinks every ``every_s`` s until ``stop`` is set (the
    RunLog is held weakly, so the loop never keeps it alive)."""
    while not stop.wait(every_s):
        log = ref()
        if log is None:
            return
        log._flush_wall_clock_sinks()
        del log


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """``git rev-parse HEAD`` of the package's work tree, or ``"unknown"``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(replay.__file__).resolve().parent,
            capture_output=True, text=True, timeout=5, check=False,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else "unknown"


class RunLog:
    """Log one run's entities to ``.rrd`` and/or ``.mcap`` (``formats=()``: logging off).

    ``metadata`` (config, parameters, source, ...) is merged into the static
    :data:`replay.schema.META_RUN` record with schema_version, run_id,
    recording_id, package_version, git_commit and seed. The Rerun recording id
    is ``"<recording_id>/<run_id>"``; ``run_id`` defaults to ``stem``. ``live``
    (:class:`replay.log.live.LiveConfig`) also streams every row to a Rerun viewer
    and/or serves it to Foxglove while it is written; the files are the same.
    """

    def __init__(
        self,
        out_dir: str | Path,
        stem: str = "run",
        recording_id: str = "",
        metadata: Mapping[str, Any] | None = None,
        seed: int | None = None,
        formats: Sequence[str] = FORMATS,
        run_id: str | None = None,
        live: LiveConfig | None = None,
    ) -> None:
        bad = [f for f in formats if f not in FORMATS]
        if bad:
            raise ValueError(f"RunLog: unknown format(s) {bad}; use {FORMATS}")
        clash = sorted(set(metadata or {}) & set(_RESERVED))
        if clash:
            raise ValueError(f"RunLog: metadata keys {clash} are set by RunLog itself")
        self.out_dir = Path(out_dir)
        self.run_id = run_id or stem
        self.recording_id = recording_id
        self.paths: dict[str, Path] = {f: self.out_dir / f"{stem}.{f}" for f in formats}
        self._entities: dict[str, Entity] = {}
        self._checkers: dict[str, Callable[[object], object]] = {}
        self._codec: dict[str, str] = {}
        self._last_flush_ns = 0
        self._last_step = 0
        self._closed = False
        self._sinks: list[_Sink] = []
        self._lock = threading.Lock()  # sinks are touched by the writer and the flusher
        self._flusher_error: BaseException | None = None
        self._stop_flusher = threading.Event()
        self._flusher: threading.Thread | None = None
        header = {
            "schema_version": schema.SCHEMA_VERSION,
            "run_id": self.run_id,
            "recording_id": recording_id,
        }
        self.metadata: dict[str, Any] = {
            **header,
            "package_version": replay.__version__,
            "git_commit": git_commit(),
            "seed": seed,
            **dict(metadata or {}),
        }
        normalize(schema.META_RUN, self.metadata)  # refuse bad metadata before any file exists
        live_sinks: list[_Sink] = []
        mirror: Any = None  # the Foxglove server's writer, fed by the .mcap's sink
        if live is not None and live.enabled:  # first: a live sink that cannot open leaves no file
            from replay.log.live import open_live_sinks

            rec_id = f"{recording_id}/{self.run_id}" if recording_id else self.run_id
            live_sinks, mirror = open_live_sinks(live, rec_id, foxglove_mirror="mcap" in formats)
        if formats:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        try:
            if "rrd" in formats:
                from replay.log.rerun_sink import RerunSink

                rec_id = f"{recording_id}/{self.run_id}" if recording_id else self.run_id
                self._sinks.append(RerunSink(self.paths["rrd"], rec_id))
            if "mcap" in formats:
                from replay.log.mcap_sink import McapSink

                self._sinks.append(McapSink(self.paths["mcap"], header, mirror=mirror))
                mirror = None  # the sink finishes it
            self._sinks.extend(live_sinks)  # after the files' sinks; every sink gets the same rows
            leaders = [k for k in self._sinks
                       if hasattr(k, "mirror") and not getattr(k, "lingers", False)]
            for k in live_sinks:
                if leaders and hasattr(k, "mirror"):  # a viewer: the .rrd's columns, built once
                    leaders[0].mirror(k)  # type: ignore[attr-defined]
        except Exception:
            _close_sinks(self._sinks + [k for k in live_sinks if k not in self._sinks])
            if mirror is not None:
                mirror.finish()
            raise
        # Close on garbage collection, and at exit before rerun's own exit handler (registered
        # when the sink imported rerun; exit handlers run last-registered first).
        self._finalizer = weakref.finalize(self, _finalize, self._sinks, self._stop_flusher,
                                           self._lock)
        self._finalizer.atexit = False
        atexit.register(self._finalizer)
        self._sim_sinks = [k for k in self._sinks if not k.wall_clock_flush]
        self._wall_sinks = [k for k in self._sinks if k.wall_clock_flush]
        self.log_static(schema.META_RUN, self.metadata)
        self.flush()  # a killed run's prefix always names itself
        if self._wall_sinks:
            self._flusher = threading.Thread(
                target=_flush_loop, args=(weakref.ref(self), self._stop_flusher,
                                          RRD_FLUSH_EVERY_S),
                name=f"RunLog flusher {self.run_id}", daemon=True)  # fmt: skip
            self._flusher.start()

    # -- helpers ----------------------------------------------------------------
    def _check(self, entity: Entity) -> None:
        if entity.is_template:
            raise SchemaError(f"{entity.path}: a template; fill it with schema.entity(...)")
        known = self._entities.get(entity.path)
        if known is None:
            self._entities[entity.path] = entity
            self._checkers[entity.path] = checker(entity)
        elif known is not entity and known != entity:
            raise SchemaError(f"{entity.path}: logged before with a different definition")
        if self._closed:
            raise SchemaError(f"{entity.path}: the log is closed")

    # -- API ----------------------------------------------------------------------
    def log_static(self, entity: Entity, value: object) -> None:
        """Log a STATIC entity once; for a VIDEO entity declare its codec, ``"av1"``/``"h264"``."""
        self._check(entity)
        if entity.kind is Kind.VIDEO:
            if value not in VIDEO_CODECS:
                raise SchemaError(f"{entity.path}: video codec {value!r} not in {VIDEO_CODECS}")
            self._codec[entity.path] = str(value)
        elif entity.timeline is not Timeline.STATIC:
            raise SchemaError(f"{entity.path}: on the {entity.timeline.value} timeline, use log()")
        else:
            value = normalize(entity, value)
        with self._lock:
            for sink in self._sinks:
                sink.write_static(entity, value)

    def log(
        self, entity: Entity, value: object, *, frame: int | None = None, step: int | None = None
    ) -> None:
        """Log one row: ``frame=`` for FRAME entities, ``step=`` (240 Hz) for SIM_TIME ones."""
        if self._entities.get(entity.path) is not entity or self._closed:
            self._check(entity)  # first row, an equal copy, or an error (known ones are checked)
        if entity.timeline is Timeline.FRAME:
            if frame is None or step is not None:
                raise SchemaError(f"{entity.path}: a frame entity, log it with frame=")
            t_ns = schema.frame_to_ns(int(frame))
        elif entity.timeline is Timeline.SIM_TIME:
            if step is None or frame is not None:
                raise SchemaError(f"{entity.path}: a sim_time entity, log it with step=")
            t_ns = schema.step_to_ns(int(step))
            frame = schema.ns_to_frame(t_ns)
            self._last_step = int(step)
        else:
            raise SchemaError(f"{entity.path}: static, use log_static()")
        self._write_row(entity, value, int(frame), t_ns)

    def log_encoded_rows(self, entity: Entity,
                         rows: Sequence[tuple[int, object, bytes]]) -> None:  # fmt: skip
        """Log rows copied from another log of this schema (a what-if branch carries its
        parent's rows): ``(frame or physics step, value, MCAP message)`` each (frame for
        FRAME entities, step for SIM_TIME ones), all of one entity. The ``.mcap`` is given
        each row's message as it is instead of encoding ``value`` again; the other sinks
        get the values. The checks of :meth:`log`, the sinks' per-call work done once."""
        if not rows:
            return
        if self._entities.get(entity.path) is not entity or self._closed:
            self._check(entity)
        if entity.timeline is Timeline.FRAME:
            times = [schema.frame_to_ns(int(k)) for k, _, _ in rows]
            frames = [int(k) for k, _, _ in rows]
        elif entity.timeline is Timeline.SIM_TIME:
            times = [schema.step_to_ns(int(k)) for k, _, _ in rows]
            frames = [schema.ns_to_frame(t) for t in times]
            self._last_step = int(rows[-1][0])
        else:
            raise SchemaError(f"{entity.path}: static, use log_static()")
        if not self._ready_to_write(entity, min(frames)):
            return
        check = self._checkers[entity.path]
        values = [check(v) for _, v, _ in rows]
        with self._lock:
            for sink in self._sinks:
                encoded_rows = getattr(sink, "write_encoded_rows", None)
                if encoded_rows is not None:
                    encoded_rows(entity, times, [m for _, _, m in rows])
                    continue
                write = sink.write
                for frame, t_ns, value in zip(frames, times, values, strict=True):
                    write(entity, frame, t_ns, value)
            self._flush_if_due(times[-1])

    def _ready_to_write(self, entity: Entity, first_frame: int) -> bool:
        """The checks before a timed row of ``entity`` from ``first_frame`` on is written;
        False when there is no sink to write to."""
        if first_frame < 0:
            raise SchemaError(f"{entity.path}: negative time (frame {first_frame})")
        if entity.kind is Kind.VIDEO and entity.path not in self._codec:
            raise SchemaError(f"{entity.path}: declare the codec first: log_static(entity, 'av1')")
        if not self._sinks:
            return False
        if self._flusher_error is not None:
            self._raise_flusher_error()
        return True

    def _flush_if_due(self, t_ns: int) -> None:
        """Flush the sim-time sinks when ``t_ns`` is a second of frames from the last flush
        (called holding the lock)."""
        if abs(t_ns - self._last_flush_ns) >= _FLUSH_NS:
            for sink in self._sim_sinks:
                sink.flush()
            self._last_flush_ns = t_ns

    def _write_row(self, entity: Entity, value: object, frame: int, t_ns: int) -> None:
        """The checks and the sinks' writes of one timed row of :meth:`log`."""
        if not self._ready_to_write(entity, frame):
            return
        value = self._checkers[entity.path](value)
        with self._lock:
            for sink in self._sinks:
                sink.write(entity, frame, t_ns, value)
            self._flush_if_due(t_ns)

    def event(
        self,
        name: str,
        *,
        step: int | None = None,
        frame: int | None = None,
        level: str = "info",
        **detail: Any,
    ) -> None:
        """Log a named event on :data:`replay.schema.EVENTS` (``frame=f`` means step ``8 f``)."""
        if step is None:
            if frame is None:
                raise SchemaError(f"{schema.EVENTS.path}: event {name!r} needs step= or frame=")
            step = int(frame) * schema.STEPS_PER_FRAME
        self.log(schema.EVENTS, Event(name=name, level=level, detail=detail), step=step)

    def flush(self) -> None:
        """Write everything buffered to the files now."""
        with self._lock:
            for sink in self._sinks:
                sink.flush()

    def _flush_wall_clock_sinks(self) -> None:
        """Called by the flusher thread; an error is kept and raised in the writer."""
        with self._lock:
            if self._closed or not self._sinks or self._flusher_error is not None:
                return  # closed (by close() or the finalizer), or already failed
            try:
                for sink in self._wall_sinks:
                    sink.flush()
            except Exception as exc:  # noqa: BLE001 - re-raised in the writer's thread
                self._flusher_error = exc

    def _raise_flusher_error(self) -> None:
        exc, self._flusher_error = self._flusher_error, None
        assert exc is not None
        raise exc

    def close(self) -> None:
        """Flush and write both footers (each sink closes even if another fails); idempotent.

        A RunLog that is never closed is closed when it is garbage-collected or at
        interpreter exit, so a normal exit never leaves a file without its footer."""
        if self._closed:
            return
        self._stop_flusher.set()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            self._closed = True
        self._finalizer.detach()
        atexit.unregister(self._finalizer)
        _close_sinks(self._sinks)
        if self._flusher_error is not None:
            self._raise_flusher_error()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None and not self._closed:
            with contextlib.suppress(Exception):  # never mask the original error
                self.event("error", step=self._last_step, level="error",
                           type=type(exc).__name__, message=str(exc)[:500])  # fmt: skip
        self.close()
