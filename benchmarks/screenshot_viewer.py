"""The README's picture of the viewer: the real Rerun viewer, headless, on the demo log.

Run (after ``make demo``; needs Xvfb and Mesa's lavapipe Vulkan: ``bash .ci/system-deps.sh``)::

    .venv/bin/python benchmarks/screenshot_viewer.py [out/demo/run.rrd] [--frame 300] \
        [--out docs/viewer.png]

Starts an Xvfb display, spawns the venv's ``rerun`` viewer on it with Mesa's software
Vulkan (the approach of tests/replay/test_viewer_screenshot.py), opens the log with its
default blueprint, pauses at ``--frame``, saves a screenshot of the whole window and
writes it as a palette PNG (256 colours) so the committed file stays small (< 300 KB).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LAVAPIPE = Path("/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
MAX_BYTES = 300_000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    """Take the screenshot; returns the exit status."""
    from PIL import Image

    from replay.view import rerun_binary, viewer_env

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", nargs="?", type=Path, default=Path("out/demo/run.rrd"))
    ap.add_argument("--frame", type=int, default=300, help="video frame to show (default 300)")
    ap.add_argument("--out", type=Path, default=Path("docs/viewer.png"))
    ap.add_argument("--size", default="1600x900",
                    help="Xvfb screen WxH (default 1600x900; the viewer opens at its own size)")
    args = ap.parse_args()
    if not args.log.exists():
        print(f"{args.log}: no such log; run 'make demo' first", file=sys.stderr)
        return 2
    if not LAVAPIPE.exists() or rerun_binary() is None:
        print("needs Mesa lavapipe Vulkan and the venv's rerun: bash .ci/system-deps.sh",
              file=sys.stderr)
        return 2
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0",
                             f"{args.size}x24", "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as fh:
            display = fh.readline().strip()
        with tempfile.TemporaryDirectory() as tmp:
            runtime = Path(tmp) / "xdg"
            runtime.mkdir(mode=0o700)
            os.environ.update(DISPLAY=f":{display}", WGPU_BACKEND="vulkan",
                              VK_ICD_FILENAMES=str(LAVAPIPE), XDG_RUNTIME_DIR=str(runtime))
            os.environ.pop("WAYLAND_DISPLAY", None)
            os.environ.update(viewer_env(Path(tmp)))  # an ffmpeg for the H.264 camera views
            shot = Path(tmp) / "viewer.png"
            _screenshot(args.log.resolve(), args.frame, shot)
            img = Image.open(shot).convert("RGB")
            args.out.parent.mkdir(parents=True, exist_ok=True)
            width = img.width
            while True:
                small = img if img.width == width else img.resize(
                    (width, round(img.height * width / img.width)), Image.LANCZOS)
                part = args.out.with_suffix(".png.part")
                small.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(
                    part, format="PNG", optimize=True)
                if part.stat().st_size <= MAX_BYTES or width < 600:
                    part.replace(args.out)
                    break
                width = int(width * 0.85)
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")
    return 0


def _screenshot(log: Path, frame: int, out: Path) -> None:
    from rerun.experimental import ViewerClient

    from replay.view import rerun_binary

    client = ViewerClient.spawn(port=_free_port(), hide_welcome_screen=True,
                                executable_path=rerun_binary())
    try:
        opened = client.open(str(log))
        (store,) = [s for s in opened.store_ids if s.startswith("Recording")]
        deadline = time.monotonic() + 180
        while True:
            state = client.get_state()
            if {"scene", "view1", "view2"} <= {v.name for v in state.views} and not state.loading:
                break
            if time.monotonic() > deadline:
                raise SystemExit("the viewer never showed the blueprint's views")
            time.sleep(0.5)
        client.set_time("frame", sequence=frame, play_state="paused", recording=store)
        time.sleep(12.0)  # the software renderer decodes and draws the frame (loaded machine)
        client.save_screenshot(str(out))
    finally:
        client.quit()


if __name__ == "__main__":
    sys.exit(main())
