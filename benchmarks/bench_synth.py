"""Benchmark the synthetic-recording renderer: frames/s per view and the 112-recording estimate.

Usage::

    .venv/bin/python benchmarks/bench_synth.py [--frames 30] [--sizes 640x360 1280x720]

For each size it renders ``--frames`` frames of two representative scenes
(an opaque cup, C1 rice; a transparent glass with water, C5 water 90 %: the
worst case, three render passes) in both views and reports, per view, the
full per-frame cost (render + compositing + masks + keypoint visibility) and
the encode cost in both codecs of ``handover synth --codec`` (H.264, the
default, and AV1: CPU and wall seconds per frame, bytes per frame), next to a
baseline in the same process: one render of
the static set (table, walls, person) in the same camera, which a one-pass
renderer would pay on every frame and ours pays once per recording. Times are
the process's CPU time (``time.process_time``): the renderer is
single-threaded, so CPU time is what a dedicated core would take even when
other jobs share the machine; the load average is printed beside them. The
112-recording estimate multiplies the measured per-frame cost of the mix of
the paper set (2 opaque, 6 transparent containers; 6/7 with a filling) by the
default length and divides by the worker count (one process per core).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def bench_scene(cid: str, filling: str, level: float, size: tuple[int, int], frames: int) -> dict:
    """Seconds per view-frame for rendering and for encoding one scene at one size."""
    import pybullet as p

    from replay.container_shape import container_shape, surface_points
    from sim.synth.cameras import ccm_views
    from sim.synth.motion import build_motion, sample_params
    from sim.synth.render import _render, render_background, render_view
    from sim.synth.scene import build_render_scene, pose_scene
    from sim.synth.writer import VideoWriter

    rng = np.random.default_rng(0)
    motion = build_motion(sample_params(cid, 2, filling, level, 210, rng))
    shape = container_shape(cid)
    cams = ccm_views(*size)
    pts = surface_points(shape)
    client = p.connect(p.DIRECT)
    static = p.connect(p.DIRECT)
    try:
        bodies = build_render_scene(client, shape, motion, 0, rng, static_client=static)
        backgrounds = [render_background(bodies, cam, 0) for cam in cams]
        picks = np.linspace(motion.params.timing[2], motion.params.timing[3], frames) * 209
        t_render = 0.0
        images = []
        for f in picks.astype(int):
            pose_scene(bodies, motion, int(f))
            for v, cam in enumerate(cams):
                t0 = time.process_time()
                world = pts + motion.container_pose[f, :3]
                out = render_view(bodies, cam, 0, motion.hands_m[f], world, backgrounds[v])
                t_render += time.process_time() - t0
                images.append(out.rgb)
        # baseline: one full render of the static set, what every frame would cost on top
        # if the scene were rendered in one pass (the background is rendered once instead)
        t0 = time.process_time()
        for _ in range(frames):
            _render(static, cams[0], 0, cams[0].k, *size)
        t_bare = (time.process_time() - t0) / frames
    finally:
        p.disconnect(client)
        p.disconnect(static)
    import tempfile
    from pathlib import Path

    encode = {}
    with tempfile.TemporaryDirectory() as d:
        for codec in ("h264", "av1"):
            t0, w0 = time.process_time(), time.perf_counter()
            with VideoWriter(Path(d) / f"{codec}.mp4", *size, codec) as vw:
                for img in images:
                    vw.write(img)
            encode[codec] = {
                "cpu_s": (time.process_time() - t0) / len(images),
                "wall_s": (time.perf_counter() - w0) / len(images),
                "bytes": (Path(d) / f"{codec}.mp4").stat().st_size / len(images),
            }
    t_encode = encode["h264"]["cpu_s"]
    per_view = t_render / len(images)
    return {
        "scene": f"{cid} {filling} {level}",
        "size": f"{size[0]}x{size[1]}",
        "render_s_per_view_frame": round(per_view, 4),
        "render_fps_per_view": round(1.0 / per_view, 1),
        "static_set_render_s": round(t_bare, 4),
        "ratio_to_static_set_render": round(per_view / t_bare, 2),
        "encode_s_per_view_frame": round(t_encode, 4),
        **{f"{c}_{k}": round(v, 4 if k != "bytes" else 0) for c, e in encode.items()
           for k, v in e.items()},
    }


def main() -> None:
    """Run the benchmark and print a JSON summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--sizes", nargs="+", type=_size, default=[(640, 360), (1280, 720)])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--length", type=int, default=240, help="frames per recording")
    args = parser.parse_args()
    results = []
    for size in args.sizes:
        opaque = bench_scene("C1", "rice", 0.9, size, args.frames)
        glass = bench_scene("C5", "water", 0.9, size, args.frames)
        # the paper set: 2 opaque + 6 transparent containers
        mix = (2 * opaque["render_s_per_view_frame"] + 6 * glass["render_s_per_view_frame"]) / 8
        enc = (opaque["encode_s_per_view_frame"] + glass["encode_s_per_view_frame"]) / 2
        per_rec = args.length * 2 * (mix + enc) + 2.0  # + scene set-up and GT writing
        est = {
            "size": f"{size[0]}x{size[1]}",
            "per_recording_s": round(per_rec, 1),
            "paper_112_min": round(112 * per_rec / args.workers / 60, 1),
            "workers": args.workers,
            "frames_per_recording": args.length,
        }
        est["load_average_1min"] = round(os.getloadavg()[0], 2)
        results += [opaque, glass, est]
        for r in (opaque, glass, est):
            print(json.dumps(r))


if __name__ == "__main__":
    main()
