"""Recordings: both CCM layouts resolve, frames decode in lockstep, packets re-mux."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from perception.recording import iter_frames, open_recording
from replay.dataset import RecordingPaths
from replay.errors import InputError
from replay.video_packets import iter_packets
from tests.perception.conftest import N_FRAMES, H, W, make_recording


def test_old_layout_opens_and_decodes(tiny_recording: RecordingPaths) -> None:
    rec = open_recording(tiny_recording.video(1))
    assert rec.recording_id == "C1/s0_fi3_fu2_b0_l0" and rec.container_id == "C1"
    assert (rec.n_frames, rec.width_px, rec.height_px, rec.codec) == (N_FRAMES, W, H, "h264")
    assert rec.calibrations[0].width_px == W and rec.ground_truth_path is not None
    frames = list(iter_frames(rec, start=2, stop=5))
    assert [f[0] for f in frames] == [2, 3, 4]
    assert frames[0][1].shape == (H, W, 3) and frames[0][1].dtype == np.uint8
    # the bright container is where the ground-truth mask says
    gt = rec.ground_truth(masks=True)
    assert gt is not None
    img, mask = frames[0][2], gt.container_masks[2, 1]
    assert img[mask].mean() > 150 > img[~mask].mean()


def test_new_layout_opens(tiny_recording: RecordingPaths, tmp_path: Path) -> None:
    split = tmp_path / "train"
    for v in (1, 2):
        (split / f"view{v}" / "rgb").mkdir(parents=True)
        (split / f"view{v}" / "calib").mkdir(parents=True)
        shutil.copy(tiny_recording.video(v), split / f"view{v}" / "rgb" / "000007.mp4")
        shutil.copy(tiny_recording.calibration(v), split / f"view{v}" / "calib" / "000007.pickle")
    for arg in (split, split / "000007", split / "view2" / "rgb" / "000007.mp4"):
        rec = open_recording(arg)
        assert rec.recording_id == "train/000007" and rec.n_frames == N_FRAMES
    assert len(list(iter_frames(rec))) == N_FRAMES


def test_h264_packets_are_annexb_and_decode(tiny_recording: RecordingPaths) -> None:
    import av

    pkts = list(iter_packets(tiny_recording.video(1)))
    assert len(pkts) == N_FRAMES and pkts[0][2]
    assert pkts[0][1][:4] == b"\x00\x00\x00\x01" or pkts[0][1][:3] == b"\x00\x00\x01"
    ctx = av.CodecContext.create("h264", "r")
    n = sum(len(ctx.decode(av.Packet(data))) for _, data, _ in pkts) + len(ctx.decode(None))
    assert n == N_FRAMES
    assert sorted(f for f, _, _ in pkts) == list(range(N_FRAMES))


def test_av1_recording_packets_carry_a_sequence_header(tmp_path: Path) -> None:
    import av

    rec = make_recording(tmp_path, codec="libsvtav1")
    opened = open_recording(rec.root)
    assert opened.codec in ("av1", "libdav1d")
    pkts = list(iter_packets(rec.video(2)))
    ctx = av.CodecContext.create("libdav1d", "r")
    n = sum(len(ctx.decode(av.Packet(data))) for _, data, _ in pkts) + len(ctx.decode(None))
    assert n == N_FRAMES


def test_bad_arguments_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        open_recording(tmp_path / "nothing" / "here")
    with pytest.raises(InputError, match="not a recording"):
        open_recording(tmp_path)


def test_views_of_different_lengths_are_said_never_dropped_silently(
    tiny_recording: RecordingPaths, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A view cut short is an error (one line naming both lengths); a frame or two less, as a
    real camera may drop at the end, is a warning saying how many frames are dropped."""
    from tests.perception.conftest import write_video

    for cut, ok in ((N_FRAMES - 1, True), (N_FRAMES // 3, False)):
        root = tmp_path / f"cut{cut}"
        shutil.copytree(tiny_recording.root, root)
        rec = RecordingPaths(root, tiny_recording.container_id, tiny_recording.stem)
        frames = [np.full((H, W, 3), 40, np.uint8) for _ in range(cut)]
        write_video(rec.video(2), frames, "libx264")
        if ok:
            assert open_recording(rec.video(1)).n_frames == cut
            err = capsys.readouterr().err
            assert "warning" in err and f"view 2 has {cut}" in err and "1 dropped" in err
        else:
            with pytest.raises(InputError, match=f"view 1 has {N_FRAMES}, view 2 has {cut}"):
                open_recording(rec.video(1))
