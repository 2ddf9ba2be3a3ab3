"""The real Rerun viewer, headless: open a sample .rrd, set the time, screenshot, check views.

Runs the venv's ``rerun`` binary in an Xvfb display with Mesa's lavapipe
software Vulkan (``.ci/run`` installs ``xvfb`` and ``mesa-vulkan-drivers``),
drives it with ``rerun.experimental.ViewerClient`` (open the file, move the
time cursor to a frame, take screenshots) and checks that the 3D view and
both camera views have content.

The camera views are checked on the log of an H.264 recording (the committed
demo sample's videos, as perception logs them): the native viewer decodes
H.264 only through an ``ffmpeg`` executable, which a fresh machine does not
have. PATH is stripped of any ``ffmpeg`` and given the one ``handover view``
provides (:func:`replay.view.viewer_env`: the pinned imageio-ffmpeg build);
each camera view must then hold the decoded frame itself — the screenshot
correlates with PyAV's decode of that frame — and not the "Failed to decode:
Couldn't find an installation of the FFmpeg executable" placeholder
(``data/view1_no_ffmpeg.png``, a screenshot of it, fails the same check).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from replay.view import rerun_binary
from tests.replay.handover_cases import Faults, write_case

LAVAPIPE = Path("/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
FRAME = 60
DEMO = Path(__file__).resolve().parents[2] / "recordings" / "demo"
NO_FFMPEG_SHOT = Path(__file__).with_name("data") / "view1_no_ffmpeg.png"


def _missing() -> str | None:
    if shutil.which("Xvfb") is None:
        return "Xvfb is not installed (apt-get install xvfb; .ci/run does it)"
    if not LAVAPIPE.exists():
        return "Mesa lavapipe Vulkan is not installed (apt-get install mesa-vulkan-drivers)"
    if rerun_binary() is None:
        return "no rerun binary in the venv"
    return None


pytestmark = pytest.mark.skipif(_missing() is not None, reason=str(_missing()))


def _decoded_frame(view: int, index: int) -> np.ndarray:
    """Frame ``index`` of the demo's view ``view`` decoded by PyAV, RGB."""
    import av

    from replay.dataset import resolve_recording

    with av.open(str(resolve_recording(DEMO).video(view))) as box:
        for i, frame in enumerate(box.decode(video=0)):
            if i == index:
                return frame.to_ndarray(format="rgb24")
    raise AssertionError(f"no frame {index}")


def picture_match(shot_png: Path, frame_rgb: np.ndarray) -> float:
    """Correlation (grey levels) between a camera view's screenshot and a video frame fitted
    into it (aspect kept, centred, as the 2D view shows an image; best of ±4 px shifts):
    ~1 when the view shows that picture, ~0 for an error placeholder or an empty view."""
    from PIL import Image

    shot = np.asarray(Image.open(shot_png).convert("L"), dtype=np.float64)
    h, w = shot.shape
    scale = min(w / frame_rgb.shape[1], h / frame_rgb.shape[0])
    rw, rh = int(round(frame_rgb.shape[1] * scale)), int(round(frame_rgb.shape[0] * scale))
    ref = np.asarray(Image.fromarray(frame_rgb).convert("L").resize((rw, rh), Image.BILINEAR),
                     dtype=np.float64).ravel()
    x0, y0 = (w - rw) // 2, (h - rh) // 2
    best = -1.0
    for dy in range(-4, 5):
        for dx in range(-4, 5):
            ya, xa = y0 + dy, x0 + dx
            if ya >= 0 and xa >= 0 and ya + rh <= h and xa + rw <= w:
                crop = shot[ya:ya + rh, xa:xa + rw].ravel()
                if crop.std() > 0:
                    best = max(best, float(np.corrcoef(crop, ref)[0, 1]))
    return best


@pytest.fixture
def fresh_path(tmp_path, monkeypatch) -> str:
    """PATH as on a fresh machine (no ffmpeg), plus the ffmpeg ``handover view`` provides."""
    from replay.view import viewer_env

    dirs = [d for d in os.environ.get("PATH", "").split(os.pathsep)
            if d and not (Path(d) / "ffmpeg").exists()]
    monkeypatch.setenv("PATH", os.pathsep.join(dirs))
    env = viewer_env(tmp_path / "view-work", {"PATH": os.pathsep.join(dirs)})
    assert (Path(env["PATH"].split(os.pathsep)[0]) / "ffmpeg").exists(), "no bundled ffmpeg"
    return env["PATH"]


def test_picture_check_rejects_the_no_ffmpeg_placeholder():
    """The check the camera views must pass fails on the viewer's decode-error view."""
    assert picture_match(NO_FFMPEG_SHOT, _decoded_frame(1, FRAME)) < 0.3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def xvfb(tmp_path, monkeypatch):
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1280x800x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as fh:
            display = fh.readline().strip()
        assert display, "Xvfb did not report a display"
        runtime = tmp_path / "xdg"
        runtime.mkdir(mode=0o700)
        monkeypatch.setenv("DISPLAY", f":{display}")
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        monkeypatch.setenv("WGPU_BACKEND", "vulkan")
        monkeypatch.setenv("VK_ICD_FILENAMES", str(LAVAPIPE))
        monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
        yield f":{display}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _content(png: Path) -> tuple[float, NDArrayLike]:
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    flat = img.reshape(-1, 3)
    colors, counts = np.unique(flat, axis=0, return_counts=True)
    background = colors[np.argmax(counts)]
    differs = np.abs(flat - background).sum(axis=1) > 30
    return float(differs.mean()), img


NDArrayLike = np.ndarray


def _open(client, path: Path, views: set[str]) -> str:
    """Open ``path``; wait until the blueprint's ``views`` exist; returns the store id."""
    opened = client.open(str(path))
    (store,) = [s for s in opened.store_ids if s.startswith("Recording")]
    deadline = time.monotonic() + 90
    while True:
        state = client.get_state()
        names = {v.name for v in state.views}
        if views <= names and not state.loading:
            return str(store)
        assert time.monotonic() < deadline, f"views never appeared: {names}"
        time.sleep(0.5)


def test_viewer_shows_scene_and_both_h264_cameras_at_a_frame(xvfb, fresh_path, tmp_path,
                                                            monkeypatch):  # fmt: skip
    from rerun.experimental import ViewerClient

    sample = write_case(tmp_path, "sample", Faults(images=True), formats=("rrd",),
                        video_of=DEMO)["rrd"]  # fmt: skip
    from replay.log import read_episode

    ep = read_episode(sample, include_heavy=True)
    assert {ep.channels[f"world/cameras/{v}/video"].info["codec"] for v in ("view1", "view2")} \
        == {"h264"}
    monkeypatch.setenv("PATH", fresh_path)  # the viewer inherits it
    client = ViewerClient.spawn(port=_free_port(), hide_welcome_screen=True,
                                executable_path=rerun_binary())
    try:
        store = _open(client, sample, {"scene", "view1", "view2"})
        client.set_time("frame", sequence=FRAME, play_state="paused", recording=store)
        time.sleep(1.0)
        (rec,) = [r for r in client.get_state().recordings if r.store_id == store]
        assert rec.current_timeline == "frame" and rec.current_time == FRAME
        time.sleep(2.0)  # let the software renderer draw the decoded frame
        whole = tmp_path / "viewer.png"
        client.save_screenshot(str(whole))
        fraction, _ = _content(whole)
        assert fraction > 0.05, "the viewer window is almost uniform"
        shots = {}
        for view in client.get_state().views:
            if view.name in ("scene", "view1", "view2"):
                shots[view.name] = tmp_path / f"{view.name}.png"
                client.save_screenshot(str(shots[view.name]), view_id=view.view_id)
        # another frame shows another picture: the time cursor really drives the views
        client.set_time("frame", sequence=5, play_state="paused", recording=store)
        time.sleep(2.0)
        (view1,) = [v for v in client.get_state().views if v.name == "view1"]
        early = tmp_path / "view1_frame5.png"
        client.save_screenshot(str(early), view_id=view1.view_id)
    finally:
        client.quit()
    _, at_frame = _content(shots["view1"])
    _, at_early = _content(early)
    assert at_frame.shape == at_early.shape
    assert np.abs(at_frame - at_early).sum(axis=2).astype(bool).mean() > 0.001, (
        "view1 looks the same at frames 5 and 60")
    fraction, _ = _content(shots["scene"])
    assert fraction > 0.01, f"3D view has no content ({fraction:.4f} of pixels differ)"
    for v, cam in enumerate(("view1", "view2"), start=1):
        fraction, _ = _content(shots[cam])
        assert fraction > 0.2, f"{cam}: camera view has no image ({fraction:.3f})"
        match = picture_match(shots[cam], _decoded_frame(v, FRAME))
        assert match > 0.9, f"{cam}: the view does not show the H.264 frame {FRAME} ({match:.2f})"


def test_side_by_side_view_has_both_runs_and_overlaid_scores(xvfb, tmp_path):
    """``handover view A B``'s combined recording opens with the comparison layout."""
    from rerun.experimental import ViewerClient

    from replay.view import prepare

    a = write_case(tmp_path, "a", Faults(images=True), formats=("rrd",))["rrd"]
    b = write_case(tmp_path, "b", Faults(slip=True), formats=("mcap",))["mcap"]
    (combined,) = prepare([a, b], tmp_path / "view")
    wanted = {"a: scene", "a: view1", "b: scene", "contact forces (a vs b)", "scores (a vs b)"}
    client = ViewerClient.spawn(port=_free_port(), hide_welcome_screen=True,
                                executable_path=rerun_binary())
    try:
        store = _open(client, combined, wanted)
        client.set_time("frame", sequence=120, play_state="paused", recording=store)
        time.sleep(2.0)
        (forces,) = [v for v in client.get_state().views if v.name == "contact forces (a vs b)"]
        shot = tmp_path / "forces.png"
        client.save_screenshot(str(shot), view_id=forces.view_id)
        whole = tmp_path / "combined.png"
        client.save_screenshot(str(whole))
    finally:
        client.quit()
    fraction, _ = _content(shot)
    assert fraction > 0.02, "the overlaid contact-force plot is empty"


def test_handover_view_spawns_the_viewer_at_a_frame(xvfb, tmp_path, capsys, monkeypatch):
    """``handover view LOG --frame F`` with a display and no ffmpeg on PATH: a real viewer,
    paused at frame F, whose H.264 camera view decodes (``handover view`` gave it ffmpeg)."""
    from rerun.experimental import ViewerClient

    from replay.cli import main

    dirs = [d for d in os.environ.get("PATH", "").split(os.pathsep)
            if d and not (Path(d) / "ffmpeg").exists()]
    monkeypatch.setenv("PATH", os.pathsep.join(dirs))  # a fresh machine: no ffmpeg
    sample = write_case(tmp_path, "sample", Faults(images=True), formats=("mcap",),
                        video_of=DEMO)["mcap"]  # fmt: skip
    assert main(["view", str(sample), "--frame", "42", "--work-dir", str(tmp_path / "w")]) == 0
    out = capsys.readouterr().out
    words = out.split("viewer: ")[1].split()
    url, pid = words[0], int(words[2])
    try:
        client = ViewerClient.connect(url)
        state = client.get_state()
        (rec,) = state.recordings
        assert rec.current_timeline == "frame" and rec.current_time == 42
        assert {"scene", "view1", "view2"} <= {v.name for v in state.views}
        deadline = time.monotonic() + 60
        while client.get_state().loading and time.monotonic() < deadline:
            time.sleep(0.5)
        time.sleep(3.0)
        (view1,) = [v for v in client.get_state().views if v.name == "view1"]
        shot = tmp_path / "view1_at_42.png"
        client.save_screenshot(str(shot), view_id=view1.view_id)
        match = picture_match(shot, _decoded_frame(1, 42))
        assert match > 0.9, f"view1 does not show the H.264 frame 42 ({match:.2f})"
    finally:
        os.kill(pid, signal.SIGTERM)  # the detached viewer this test started
