"""Benchmark: log a synthetic episode into .rrd + .mcap, then read its scalar channels back.

The episode of issue #2: 300 frames (10 s at 30 Hz) of two 1280×720 views as
AV1 access units (encoded with SVT-AV1 *before* timing — the benchmark times
logging, not encoding; ``--images jpeg`` uses pre-encoded JPEG bytes
instead), 42 hand keypoints in 3D (2 hands × 21) plus their 2D projections in
both views, a 2,000-point cloud, 32 scalar channels per frame, and 2,400
physics steps of robot state (6 joints, gripper 3, 15 link poses, 4 contact
forces) plus a SCORES row per frame.

Reports, in one process: wall time with logging off (``formats=()``, the
caller's own loop), per format and both at once; episode-duration / wall
time (target ≥ 10×); bytes per episode-second; and the time to read the
scalar channels back from each file against the write time (target ≥ 50×).

Run: ``.venv/bin/python benchmarks/bench_logging.py [--images av1|jpeg] [--repeat 3]
[--read-repeat 20]``
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

from replay import schema as s
from replay.calibration import from_world_from_camera
from replay.log import RunLog, read_episode

N_FRAMES = 300
N_STEPS = N_FRAMES * s.STEPS_PER_FRAME
EPISODE_S = N_FRAMES / s.FRAME_RATE_HZ
W, H = 1280, 720
SCALAR_ENTITIES = [s.CONTAINER_DIMENSIONS, s.FILLING_PROBS, s.MASS_ESTIMATE,
                   *(s.entity(s.FILLING_PROBS_VIEW, view=v) for v in s.VIEWS)]  # fmt: skip
ROBOT_SCALARS = [s.ROBOT_JOINTS, s.GRIPPER, s.CONTACT_FORCES, s.SCORES]


def _frames(view: int) -> list[np.ndarray]:
    """Synthetic 720p frames: a gradient with a moving box (cheap to make, real to encode)."""
    base = np.zeros((H, W, 3), np.uint8)
    base[..., 0] = np.linspace(0, 200, W, dtype=np.uint8)[None, :]
    base[..., 1] = np.linspace(0, 120, H, dtype=np.uint8)[:, None]
    out = []
    for f in range(N_FRAMES):
        img = base.copy()
        x = (4 * f + 200 * view) % (W - 160)
        img[300:460, x : x + 160] = (240, 240, 40)
        out.append(img)
    return out


def encode_av1(view: int) -> list[bytes]:
    """One AV1 access unit per frame (SVT-AV1 low-delay, preset 12), made before timing."""
    import av

    ctx = av.CodecContext.create("libsvtav1", "w")
    ctx.width, ctx.height, ctx.pix_fmt = W, H, "yuv420p"
    ctx.time_base, ctx.framerate = Fraction(1, s.FRAME_RATE_HZ), Fraction(s.FRAME_RATE_HZ)
    ctx.options = {"preset": "12", "svtav1-params": "pred-struct=1:lp=2", "crf": "40"}
    packets: list[bytes] = []
    for i, img in enumerate(_frames(view)):
        frame = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="yuv420p")
        frame.pts = i
        packets += [bytes(p) for p in ctx.encode(frame)]
    packets += [bytes(p) for p in ctx.encode(None)]
    return packets[:N_FRAMES]


def encode_jpeg(view: int) -> list[bytes]:
    """One JPEG (quality 85) per frame, made before timing."""
    from PIL import Image

    out = []
    for img in _frames(view):
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="JPEG", quality=85)
        out.append(buf.getvalue())
    return out


def make_data(images: str, rng: np.random.Generator) -> dict[str, object]:
    """Everything the episode logs, prepared up front (no generation inside the timed loop)."""
    enc = encode_av1 if images == "av1" else encode_jpeg
    return {
        "images": [enc(v) for v in range(2)],
        "kp3d": rng.normal(size=(N_FRAMES, 2, 21, 3)),
        "kp2d": rng.random(size=(N_FRAMES, 2, 2, 21, 3)) * [W, H, 1],
        "cloud": rng.normal(size=(N_FRAMES, 2000, 3)) * 0.05,
        "dims": rng.random((N_FRAMES, 5)),
        "probs": rng.random((N_FRAMES, 3, 8)),
        "mass": rng.random((N_FRAMES, 3)),
        "joints": rng.normal(size=(N_STEPS, 6)),
        "gripper": rng.random((N_STEPS, 3)),
        "links": rng.normal(size=(N_STEPS, 15, 7)),
        "forces": rng.random((N_STEPS, 4)),
        "scores": rng.random((N_FRAMES, 5)),
    }


def log_episode(out: Path, formats: tuple[str, ...], d: dict, images: str) -> tuple[float, float]:
    """Log the episode; returns (wall, process CPU) seconds, RunLog open to close."""
    kind = s.CAMERA_VIDEO if images == "av1" else s.CAMERA_IMAGE
    cams = [s.entity(kind, view=v) for v in s.VIEWS]
    kp3 = [s.entity(s.HAND_KEYPOINTS, side=x) for x in s.SIDES]
    kp2 = [[s.entity(s.HAND_KEYPOINTS_2D, view=v, side=x) for x in s.SIDES] for v in s.VIEWS]
    probs = [s.entity(s.FILLING_PROBS_VIEW, view=v) for v in s.VIEWS] + [s.FILLING_PROBS]
    imgs, k3, k2, cloud = d["images"], d["kp3d"], d["kp2d"], d["cloud"]
    t0, c0 = time.perf_counter(), time.process_time()
    with RunLog(out, recording_id="C1/bench", seed=0, formats=formats) as log:
        for view in s.VIEWS:
            log.log_static(s.entity(s.CAMERA, view=view),
                           from_world_from_camera(np.eye(3), np.eye(4), W, H))  # fmt: skip
        if images == "av1":
            for cam in cams:
                log.log_static(cam, "av1")
        for f in range(N_FRAMES):
            for v in range(2):
                log.log(cams[v], imgs[v][f], frame=f)
                for h in range(2):
                    log.log(kp2[v][h], k2[f, v, h], frame=f)
            for h in range(2):
                log.log(kp3[h], k3[f, h], frame=f)
            log.log(s.CONTAINER_SHAPE, cloud[f], frame=f)
            log.log(s.CONTAINER_DIMENSIONS, d["dims"][f], frame=f)
            for i, e in enumerate(probs):
                log.log(e, d["probs"][f, i], frame=f)
            log.log(s.MASS_ESTIMATE, d["mass"][f], frame=f)
            for st in range(f * s.STEPS_PER_FRAME, (f + 1) * s.STEPS_PER_FRAME):
                log.log(s.ROBOT_JOINTS, d["joints"][st], step=st)
                log.log(s.GRIPPER, d["gripper"][st], step=st)
                log.log(s.ROBOT_LINKS, d["links"][st], step=st)
                log.log(s.CONTACT_FORCES, d["forces"][st], step=st)
            log.log(s.SCORES, d["scores"][f], step=f * s.STEPS_PER_FRAME)
    return time.perf_counter() - t0, time.process_time() - c0


def heavy_skip(tmp: Path, repeat: int) -> dict[str, float]:
    """Read the joints of a log that also holds 60 MB of images, then the images: the first
    must not pay for the second (the readers skip media chunks)."""
    rng = np.random.default_rng(1)
    img = s.entity(s.CAMERA_IMAGE, view="view1")
    with RunLog(tmp / "heavy", formats=("rrd", "mcap")) as log:
        for f in range(60):
            log.log(img, b"\xff\xd8\xff" + rng.bytes(1_000_000), frame=f)
            for st in range(8 * f, 8 * f + 8):
                log.log(s.ROBOT_JOINTS, rng.normal(size=6), step=st)
    out: dict[str, float] = {}
    for fmt in ("rrd", "mcap"):
        path = tmp / "heavy" / f"run.{fmt}"
        for label, entities in (("joints", [s.ROBOT_JOINTS.path]), ("images", [img.path])):
            best = float("inf")
            for _ in range(max(repeat, 3)):
                t = time.perf_counter()
                read_episode(path, entities=entities)
                best = min(best, time.perf_counter() - t)
            out[f"heavy_file_read_{label}_{fmt}_s"] = round(best, 4)
    return out


def main() -> int:
    """Run the benchmark and print a JSON summary plus a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", choices=("av1", "jpeg"), default="av1")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for each write timing")
    ap.add_argument("--read-repeat", type=int, default=20,
                    help="best of N for each read timing (a read takes ~10 ms, so one time "
                         "slice lost to another process shows; the median is reported too)")
    args = ap.parse_args()
    t = time.perf_counter()
    data = make_data(args.images, np.random.default_rng(0))
    prep_s = time.perf_counter() - t
    res: dict[str, object] = {"images": args.images, "episode_s": EPISODE_S,
                              "prepare_s (untimed)": round(prep_s, 2)}  # fmt: skip
    scalars = [e.path for e in SCALAR_ENTITIES + ROBOT_SCALARS]
    with tempfile.TemporaryDirectory() as tmp:
        for label, formats in (("off", ()), ("rrd", ("rrd",)), ("mcap", ("mcap",)),
                               ("both", ("rrd", "mcap"))):  # fmt: skip
            runs = [log_episode(Path(tmp) / label, formats, data, args.images)
                    for _ in range(args.repeat)]  # fmt: skip
            wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
            res[f"write_{label}_wall_s"] = round(wall, 3)
            res[f"write_{label}_cpu_s"] = round(cpu, 3)
            res[f"realtime_x_{label}_wall"] = round(EPISODE_S / wall, 1)
            res[f"realtime_x_{label}_cpu"] = round(EPISODE_S / cpu, 1)
        both = Path(tmp) / "both"
        for fmt in ("rrd", "mcap"):
            size = (both / f"run.{fmt}").stat().st_size
            res[f"bytes_per_episode_s_{fmt}"] = int(size / EPISODE_S)
            walls, cpus = [], []
            read_episode(both / f"run.{fmt}", entities=scalars)  # warm: imports, page cache
            for _ in range(max(args.read_repeat, 3)):
                t, c = time.perf_counter(), time.process_time()
                ep = read_episode(both / f"run.{fmt}", entities=scalars)
                walls.append(time.perf_counter() - t)
                cpus.append(time.process_time() - c)
            assert ep.channels["robot/joints"].values.shape == (N_STEPS, 6)
            assert np.array_equal(ep.channels["robot/joints"].values, data["joints"])
            res[f"read_scalars_{fmt}_wall_s"] = round(min(walls), 4)
            res[f"read_scalars_{fmt}_wall_median_s"] = round(float(np.median(walls)), 4)
            res[f"read_scalars_{fmt}_cpu_s"] = round(min(cpus), 4)
            res[f"write_both_over_read_{fmt}_wall"] = round(
                float(res["write_both_wall_s"]) / min(walls), 1)  # fmt: skip
            res[f"write_both_over_read_{fmt}_cpu"] = round(
                float(res["write_both_cpu_s"]) / min(cpus), 1)  # fmt: skip
        res["scalar_rows_read"] = sum(len(c) for c in ep.channels.values())
        res.update(heavy_skip(Path(tmp), args.repeat))
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
