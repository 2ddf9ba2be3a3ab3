"""``handover view LOG [LOG2] [--frame F]``: open logs in the Rerun viewer with our blueprint.

Examples::

    handover view out/run.rrd                  # the run, laid out (3D, cameras, plots)
    handover view out/run.mcap                 # converted to .rrd first
    handover view golden.mcap out/run.rrd      # side by side: a/… and b/…, scores overlaid
    handover view out/run.rrd --frame 120      # opened paused at video frame 120

Without a display it prints how to open the file and exits 0. The viewer is
started with an ``ffmpeg`` on its PATH (the one of the pinned imageio-ffmpeg
package when the machine has none), so H.264 camera views decode.
"""

from __future__ import annotations

import argparse

from replay.cli import Command
from replay.commands._batch import add_reading_arguments

HELP = "open one log (or two, side by side) in the Rerun viewer"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover view``."""
    parser.add_argument("logs", nargs="+", metavar="LOG", help="one or two .rrd/.mcap logs")
    parser.add_argument("--frame", type=int, default=None,
                        help="open paused at this video frame (the viewer is driven over gRPC)")
    parser.add_argument("--work-dir", default=None,
                        help="where converted/combined files go (default: a temp folder)")
    parser.add_argument("--wait", action="store_true",
                        help="wait for the viewer to close instead of returning at once")
    add_reading_arguments(parser, progress=False)


def _at_frame(files: list[str], frame: int, binary: str) -> int:
    """Spawn a detached viewer on a free port, open ``files`` and move the cursor to ``frame``."""
    import socket
    import time

    from rerun.experimental import ViewerClient

    from replay.errors import InputError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    client = ViewerClient.spawn(port=port, hide_welcome_screen=True, detach_process=True,
                                executable_path=binary)
    opened = client.open(files)
    stores = [s for s in opened.store_ids if s.startswith("Recording")]
    deadline = time.monotonic() + 60
    while client.get_state().loading and time.monotonic() < deadline:
        time.sleep(0.2)
    if not stores:
        raise InputError(f"{files[0]}: the viewer opened no recording from it")
    client.set_time("frame", sequence=frame, play_state="paused", recording=stores[0])
    pid = getattr(client, "_pid", None)  # the SDK keeps the spawned process id privately
    print(f"viewer: {client.url} pid {pid} (frame {frame})")
    return 0


def run(args: argparse.Namespace) -> int:
    """Prepare the files, then spawn the viewer (or say how to open them)."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from replay.errors import InputError
    from replay.files import output_dir
    from replay.view import (
        has_display,
        needs_conversion,
        no_display_message,
        prepare,
        rerun_binary,
        viewer_command,
        viewer_env,
    )

    if len(args.logs) > 2:
        raise InputError(f"view takes one or two logs, got {len(args.logs)}; "
                         "compare more with `handover compare`")
    if args.frame is not None and args.frame < 0:
        raise InputError(f"--frame {args.frame}: a frame index is >= 0")
    work = output_dir(args.work_dir, "--work-dir") if args.work_dir else None
    if not has_display():
        # nothing to open here: convert only into a folder the user named (no temp left)
        files = prepare(args.logs, work, args.allow_truncated)
        converted = work is not None or not needs_conversion(args.logs)
        print(no_display_message(files, args.frame, converted))
        return 0
    if work is None and needs_conversion(args.logs):
        work = Path(tempfile.mkdtemp(prefix="handover-view-"))
    files = prepare(args.logs, work, args.allow_truncated)
    binary = rerun_binary()
    if binary is None:
        raise InputError("no `rerun` viewer binary beside this Python or on PATH; install the "
                         f"pinned rerun-sdk, or open {files[0]} elsewhere")
    env = viewer_env(work)
    if args.frame is not None:
        os.environ["PATH"] = env["PATH"]  # ViewerClient.spawn inherits this process's PATH
        return _at_frame([str(f) for f in files], args.frame, binary)
    cmd = viewer_command(files)
    print(" ".join(cmd), file=sys.stderr)
    proc = subprocess.Popen(cmd, start_new_session=not args.wait, env=env)
    return proc.wait() if args.wait else 0


COMMAND = Command("view", HELP, add_arguments, run)
