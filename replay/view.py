"""Open run logs in the Rerun viewer: one log as it is, two logs side by side.

* One ``.rrd``: opened directly (it carries our default blueprint).
* One ``.mcap``: converted to a temporary ``.rrd`` first (same entities).
* Two logs: one combined recording with the runs under ``a/…`` and ``b/…`` and
  a comparison blueprint (3D and camera views per run; scores, contact forces
  and robot–hand distance of both runs overlaid in the same plots).

Without a display (``$DISPLAY`` and ``$WAYLAND_DISPLAY`` unset) nothing is
spawned; :func:`no_display_message` says how to open the file elsewhere.

H.264 camera streams (our synthetic recordings, real CCM videos) are decoded
by the native viewer only through an ``ffmpeg`` executable on its PATH (AV1 it
decodes itself). :func:`viewer_env` puts one there when the machine has none:
the static FFmpeg build shipped in the pinned ``imageio-ffmpeg`` wheel (a
registry package, installed with the project; nothing is downloaded at run
time), linked as ``ffmpeg`` in a folder of the work dir. The log's video is
shown as it was logged, not transcoded.

Example::

    handover view out/run.rrd
    handover view golden.mcap out/run.rrd       # side by side, scores overlaid
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from replay import schema
from replay.log import Episode, read_episode

PREFIXES: tuple[str, str] = ("a", "b")
OVERLAID: tuple[tuple[str, schema.Entity], ...] = (
    ("scores", schema.SCORES),
    ("contact forces", schema.CONTACT_FORCES),
    ("robot–hand distance", schema.HAND_DISTANCE),
    ("gripper", schema.GRIPPER),
)


def has_display(env: Mapping[str, str] | None = None) -> bool:
    """True when an X11 or Wayland display is set in ``env`` (default: the environment)."""
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def rerun_binary() -> str | None:
    """The ``rerun`` executable of this Python environment, else the one on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return str(beside)
    return shutil.which("rerun")


def bundled_ffmpeg() -> Path | None:
    """The FFmpeg executable of the pinned ``imageio-ffmpeg`` package, or None without it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        exe = Path(imageio_ffmpeg.get_ffmpeg_exe())
    except RuntimeError:  # the wheel's binary is missing (e.g. an sdist install)
        return None
    return exe if exe.is_file() else None


def viewer_env(work_dir: Path | None, env: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment to start the viewer in: ``env`` (default: this process's) with an
    ``ffmpeg`` for H.264 on PATH — the one already there, else the bundled one linked as
    ``work_dir/ffmpeg-bin/ffmpeg`` (default work dir: ``$TMPDIR/handover-view-<uid>``) and
    put first on PATH. Unchanged when neither exists."""
    out = dict(os.environ if env is None else env)
    if work_dir is None:
        import tempfile

        work_dir = Path(tempfile.gettempdir()) / f"handover-view-{os.getuid()}"
    if shutil.which("ffmpeg", path=out.get("PATH")):
        return out
    exe = bundled_ffmpeg()
    if exe is None:
        return out
    folder = Path(work_dir) / "ffmpeg-bin"
    folder.mkdir(parents=True, exist_ok=True)
    link = folder / "ffmpeg"
    if not (link.is_symlink() and link.resolve() == exe.resolve()):
        tmp = folder / f".ffmpeg.{os.getpid()}.tmp"
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(exe)
        os.replace(tmp, link)
    out["PATH"] = os.pathsep.join([str(folder), *filter(None, [out.get("PATH")])])
    return out


def comparison_blueprint(prefixes: Sequence[str] = PREFIXES) -> rrb.Blueprint:
    """Per run a 3D view above its two cameras; on the right, plots with both runs overlaid."""
    columns = []
    for p in prefixes:
        cameras = [rrb.Spatial2DView(name=f"{p}: {v}",
                                     origin=f"{p}/{schema.entity(schema.CAMERA, view=v).path}")
                   for v in schema.VIEWS]
        columns.append(rrb.Vertical(rrb.Spatial3DView(name=f"{p}: scene", origin=f"{p}/world"),
                                    rrb.Horizontal(*cameras), row_shares=[3, 2]))
    plots = [rrb.TimeSeriesView(name=f"{name} ({' vs '.join(prefixes)})", origin="/",
                                contents=[f"+ /{p}/{e.path}/**" for p in prefixes])
             for name, e in OVERLAID]
    events = rrb.TextLogView(name="events", origin="/",
                             contents=[f"+ /{p}/{schema.EVENTS.path}/**" for p in prefixes])
    return rrb.Blueprint(
        rrb.Horizontal(*columns, rrb.Vertical(*plots, events), column_shares=[2, 2, 2]),
        collapse_panels=True,
    )


def relog(ep: Episode, sink: object, prefix: str = "") -> None:
    """Write every channel of ``ep`` into a :class:`replay.log.rerun_sink.RerunSink`,
    under ``prefix/`` when given (same frames and sim times)."""
    from replay.log.rerun_sink import RerunSink

    assert isinstance(sink, RerunSink)
    for path, ch in sorted(ep.channels.items()):
        entity = dataclasses.replace(ch.entity, path=f"{prefix}/{path}" if prefix else path)
        if entity.kind is schema.Kind.VIDEO:
            sink.write_static(entity, ch.info.get("codec", "av1"))
        if entity.timeline is schema.Timeline.STATIC:
            if len(ch):
                sink.write_static(entity, ch.values[-1])
            continue
        for frame, t_ns, value in zip(ch.frames, ch.times_ns, ch.values, strict=True):
            sink.write(entity, int(frame), int(t_ns), value)
    sink.flush()


def to_rrd(sources: Sequence[str | Path], out: Path, allow_truncated: bool = False) -> Path:
    """Write ``sources`` (``.rrd``/``.mcap``, images included) into one ``.rrd`` at ``out``.

    One source: its entities as they are. Two: under the prefixes ``a``/``b``.
    """
    from replay.log.rerun_sink import RerunSink

    episodes = [read_episode(s, include_heavy=True, allow_truncated=allow_truncated)
                for s in sources]
    ids = [str(ep.metadata.get("run_id") or Path(ep.path).stem) for ep in episodes]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")
    sink = RerunSink(tmp, recording_id="view/" + "-vs-".join(ids))
    try:
        if len(episodes) == 1:
            relog(episodes[0], sink)
        else:
            # the sink's stream (written by replay.log) carries the default blueprint; the
            # combined recording gets the comparison layout instead, as active and default
            rr.send_blueprint(comparison_blueprint(), recording=sink._rec)  # noqa: SLF001
            sink.write_static(schema.META_RUN, {
                "schema_version": schema.SCHEMA_VERSION, "run_id": "-vs-".join(ids),
                "recording_id": str(episodes[0].metadata.get("recording_id", "")),
                "combined": {p: str(ep.path) for p, ep in zip(PREFIXES, episodes, strict=False)},
            })
            for prefix, ep in zip(PREFIXES, episodes, strict=False):
                relog(ep, sink, prefix)
    finally:
        sink.close()
    os.replace(tmp, out)
    return out


def needs_conversion(logs: Sequence[str | Path]) -> bool:
    """True unless ``logs`` is one ``.rrd`` the viewer can open as it is."""
    return not (len(logs) == 1 and Path(logs[0]).suffix == ".rrd")


def prepare(logs: Sequence[str | Path], work_dir: Path | None,
            allow_truncated: bool = False) -> list[Path]:
    """The files to hand to the viewer: the ``.rrd`` itself, or a converted/combined
    ``.rrd`` in ``work_dir`` (``None``: only check the inputs, convert nothing)."""
    paths = [Path(p) for p in logs]
    for p in paths:  # fail early, one line, on unreadable input
        read_episode(p, entities=[schema.META_RUN.path], allow_truncated=allow_truncated)
    if not needs_conversion(paths) or work_dir is None:
        return paths
    if len(paths) == 1:
        return [to_rrd(paths, work_dir / f"{paths[0].stem}.rrd", allow_truncated)]
    return [to_rrd(paths, work_dir / f"{paths[0].stem}-vs-{paths[1].stem}.rrd",
                   allow_truncated)]


def viewer_command(files: Sequence[Path]) -> list[str]:
    """The command line that opens ``files`` in the Rerun viewer."""
    return [rerun_binary() or "rerun", *(str(f) for f in files)]


def no_display_message(files: Sequence[Path], frame: int | None = None,
                       converted: bool = True) -> str:
    """What to do without a display (``converted=False``: ``files`` are the inputs, which
    still need ``--work-dir`` to become one ``.rrd``; ``frame``: the frame asked for)."""
    head = "no display ($DISPLAY and $WAYLAND_DISPLAY are unset), so no viewer was started."
    if not converted:
        names = " ".join(str(f) for f in files)
        return (f"{head}\nThese logs need converting to one .rrd first: "
                f"handover view {names} --work-dir DIR (keeps DIR/*.rrd to open elsewhere)"
                + (f"\n--frame {frame}: go to frame {frame} on the timeline once it is open"
                   if frame is not None else ""))
    cmd = " ".join(viewer_command(files))
    return (f"{head}\n"
            f"Open it on a machine with a display:   {cmd}\n"
            f"or serve it to a browser from here:    {cmd} --web-viewer\n"
            "(H.264 camera views need an `ffmpeg` on the viewer's PATH; `handover view` "
            "provides one)"
            + (f"\n--frame {frame}: no viewer to move here; once it is open, go to frame "
               f"{frame} on the `frame` timeline (or run `handover view ... --frame {frame}` "
               "where there is a display)" if frame is not None else ""))
