"""Perception benchmark: 1280×720 stereo throughput and LoDE alone.

    .venv/bin/python benchmarks/bench_perception.py [--recording REC] [--frames 60]
                                                    [--source synth|silhouette|real]
                                                    [--hands auto|mediapipe|...]

Without ``--recording`` it makes a 1280×720 stereo recording in a temp folder:
``--source synth`` (default) renders one with the recording generator
(``handover synth --size 1280x720``: a person pouring into a C4 glass and
handing it over, the scenes the segmenter is trained for, so the tracker
tracks and LoDE runs as on a real recording); ``--source silhouette`` writes
an H.264 one of a container silhouette over a textured background (real CCM
calibrations when ``../shared/corsmal`` is present), where the segmenter finds
nothing — it times the stages without LoDE runs; ``--source real`` writes an H.264
one from two real CCM frames (``../shared/corsmal/real/frames/ccm_s2.png`` in view 1,
``ccm_s3.png`` in view 2, two hands each, panned sideways a few pixels per frame; real
calibrations), which has no keypoint files and no ground truth: ``--hands auto`` then
runs the real hand detector on it, tracking the hands as on a real recording.

With ``--stages`` the log-on tracker run also reports where the time goes per stage
(wall time and thread CPU time inside each stage's function, summed over the run; the
main thread's CPU; decoding). Each configuration is warmed up on two frames with the same
log formats, timed ``--repeat`` times (best wall time), and summed up in one line::

    RESULT real 1280x720, 60 pairs, hands auto, best of 3: tracker masks, log on:
    N pairs/s wall (M ms/pair), C CPU ms/pair | per-stage CPU ms/pair: ... (load average ...)

``--code DIR`` times another checkout's ``perception``/``replay`` with this benchmark
(before/after comparisons on one machine state).

Measured in one process (wall time, this machine):

* decode only (PyAV, both views in lockstep) — the baseline;
* perceive with the tracker (segmentation + tracking + filling + LoDE +
  hands) when the pixels helper's weights are present, else with
  ground-truth masks; without and with logging (.rrd + .mcap);
* LoDE alone on 720p masks of the six real CORSMAL profiles, vectorised vs a
  per-height loop of the same search (ratio).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# --code DIR: time another checkout's code (e.g. the main branch) with this benchmark
CODE = Path(sys.argv[sys.argv.index("--code") + 1]).resolve() if "--code" in sys.argv else ROOT
sys.path.insert(0, str(CODE))

from perception import lode  # noqa: E402
from perception.silhouette import render_revolution_mask  # noqa: E402
from replay.calibration import from_extrinsics, load_calibration, write_ccm_pickle  # noqa: E402
from replay.schema import FRAME_RATE_HZ  # noqa: E402

SHARED = ROOT.parent / "shared" / "corsmal"
W, H = 1280, 720


def _cameras() -> list:  # type: ignore[type-arg]
    real = SHARED / "calibration"
    if (real / "c1_calib.pickle").exists():
        return [load_calibration(real / f"c{i}_calib.pickle") for i in (1, 2)]
    k = np.array([[923.6, 0, 640], [0, 923.6, 360], [0, 0, 1.0]])
    out = []
    for az in (-0.6, 0.6):
        eye = np.array([1.6 * np.sin(az), -1.6 * np.cos(az), 0.5])
        out.append(from_extrinsics(k, *lode.look_at(eye, np.array([0, 0, 0.06]))))
    return out


def write_h264(path: Path, frames_bgr: Iterable[np.ndarray]) -> None:
    """Encode W×H BGR frames to an H.264 file at the schema's frame rate (the benchmark's
    recordings: veryfast, CRF 23, no B-frames)."""
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as box:
        s = box.add_stream("libx264", rate=FRAME_RATE_HZ)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"preset": "veryfast", "crf": "23", "bf": "0"}
        for img in frames_bgr:
            for pkt in s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                box.mux(pkt)
        for pkt in s.encode():
            box.mux(pkt)


def _rendered(prof: np.ndarray, cent_m: np.ndarray, cam: object, bg: np.ndarray,
              masks_out: np.ndarray) -> Iterator[np.ndarray]:
    """The frames of one view: the revolution body over ``bg``, its masks kept in
    ``masks_out`` (n_frames, H, W) as they are drawn."""
    for f, c in enumerate(cent_m):
        m = render_revolution_mask(prof, c, cam)
        masks_out[f] = m
        img = bg.copy()
        img[m] = (190, 200, 210)
        yield img


def make_recording(root: Path, n_frames: int) -> Path:
    """A 720p stereo recording in the CCM old layout; returns the dataset root."""
    from replay.dataset import GroundTruth, RecordingPaths

    rec = RecordingPaths(root, "C1", "s0_fi3_fu2_b0_l0")
    cams = _cameras()
    prof = np.array([[-0.0595, 0.0305], [0.0595, 0.049]])
    rng = np.random.default_rng(0)
    bg = [rng.integers(30, 120, (H, W, 3), dtype=np.uint8) for _ in range(2)]
    cent = np.stack([np.linspace(-0.05, 0.05, n_frames), np.zeros(n_frames),
                     np.full(n_frames, 0.0595)], axis=1)  # fmt: skip
    masks = np.zeros((n_frames, 2, H, W), bool)
    for v, cam in enumerate(cams):
        r = cam.camera_from_world[:3, :3]
        write_ccm_pickle(rec.calibration(v + 1), cam.k, r, cam.camera_from_world[:3, 3])
        write_h264(rec.video(v + 1), _rendered(prof, cent, cam, bg[v], masks[:, v]))
    pose = np.zeros((n_frames, 7))
    pose[:, :3], pose[:, 6] = cent, 1.0
    gt = GroundTruth(pose, pose.copy(), np.full((n_frames, 2, 21, 3), np.nan),
                     np.full((n_frames, 2, 2, 21, 2), np.nan),
                     np.zeros((n_frames, 2, 2, 21), bool),
                     masks, np.zeros_like(masks), np.zeros((0, 3)), prof)  # fmt: skip
    gt.save(rec.ground_truth)
    return root


def real_recording(root: Path, n_frames: int) -> Path:
    """A 1280×720 H.264 stereo recording from two real CCM frames, panned sideways."""
    import cv2

    from replay.dataset import RecordingPaths

    rec = RecordingPaths(root, "C1", "s1_fi0_fu0_b0_l0")
    frames_dir = SHARED / "real" / "frames"
    cams = _cameras()
    for v, (cam, name) in enumerate(zip(cams, ("ccm_s2.png", "ccm_s3.png"), strict=True)):
        img = cv2.imread(str(frames_dir / name))
        if img is None:
            raise SystemExit(f"error: {frames_dir / name}: absent (--source real needs it)")
        write_ccm_pickle(rec.calibration(v + 1), cam.k, cam.camera_from_world[:3, :3],
                         cam.camera_from_world[:3, 3])  # fmt: skip
        shifts = (np.float32([[1, 0, 12.0 * np.sin(2 * np.pi * f / 60)], [0, 1, 0]])
                  for f in range(n_frames))  # fmt: skip
        write_h264(rec.video(v + 1), (cv2.warpAffine(img, m, (W, H),
                                                     borderMode=cv2.BORDER_REPLICATE)
                                      for m in shifts))  # fmt: skip
    return root


class StageTimer:
    """Wall time spent inside named functions (patched for the benchmark's duration)."""

    def __init__(self) -> None:
        from perception import lode as lode_mod
        from perception import perceive_log
        from perception.filling.model import FillingClassifier
        from perception.mediapipe_hands import HandModels

        try:
            from perception.container_masks import ContainerMasker

            masker: object = ContainerMasker
        except ImportError:  # older code (--code DIR): the masker lived in perceive
            from perception import perceive

            masker = perceive._Masker
        self.targets = {
            "hands: palm model (incl. letterbox)": (HandModels, "palms"),
            "hands: landmark model (incl. crops; batched)": (
                HandModels, "landmarks_batch" if hasattr(HandModels, "landmarks_batch")
                else "landmarks"),  # (older code: one run per crop)
            "container masks (segmenter, tracker, fine boxes)": (masker, "step"),
            "filling CNN": (FillingClassifier, "predict"),
            "LoDE": (lode_mod, "estimate"),
            "logging per frame (video packets, masks, boxes)": (perceive_log._Logger, "frame"),
            "logging at the end (keypoints, tracks, ...)": (perceive_log._Logger, "finish"),
        }
        self.decode = "decode + colour conversion (PyAV, calling thread)"
        names = [*self.targets, self.decode]
        self.total: dict[str, float] = {k: 0.0 for k in names}
        self.cpu: dict[str, float] = {k: 0.0 for k in names}  # thread CPU time
        self.calls: dict[str, int] = {k: 0 for k in names}
        self._saved: dict[str, object] = {}

    def _timed_frames(self, fn):  # type: ignore[no-untyped-def]
        """``iter_frames`` whose every step is timed in the thread that runs it."""

        def frames(*a, **k):  # type: ignore[no-untyped-def]
            it = fn(*a, **k)
            try:
                while True:
                    t, c = time.perf_counter(), time.thread_time()
                    try:
                        item = next(it)
                    except StopIteration:
                        return
                    finally:
                        self.total[self.decode] += time.perf_counter() - t
                        self.cpu[self.decode] += time.thread_time() - c
                    self.calls[self.decode] += 1
                    yield item
            finally:
                it.close()

        return frames

    def __enter__(self) -> StageTimer:
        from perception import perceive

        self._saved["iter_frames"] = perceive.iter_frames
        perceive.iter_frames = self._timed_frames(perceive.iter_frames)
        for name, (owner, attr) in self.targets.items():
            fn = getattr(owner, attr)
            self._saved[name] = fn

            def timed(*a, _fn=fn, _name=name, **k):  # type: ignore[no-untyped-def]
                t, c = time.perf_counter(), time.thread_time()
                try:
                    return _fn(*a, **k)
                finally:
                    self.total[_name] += time.perf_counter() - t
                    self.cpu[_name] += time.thread_time() - c
                    self.calls[_name] += 1

            setattr(owner, attr, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        from perception import perceive

        for name, (owner, attr) in self.targets.items():
            setattr(owner, attr, self._saved[name])
        perceive.iter_frames = self._saved["iter_frames"]


def synth_recording(root: Path, n_frames: int) -> Path:
    """A 1280×720 recording rendered by ``handover synth``; returns the dataset root."""
    import subprocess

    cmd = [str(Path(sys.executable).parent / "handover"), "synth", "--out", str(root),
           "--containers", "C4", "--fillings", "water50", "--scenarios", "1",
           "--size", "1280x720", "--frames", str(n_frames), "--seed", "3", "--no-progress"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return root


def bench_decode(rec_arg: Path) -> tuple[float, int]:
    from perception.recording import iter_frames, open_recording

    rec = open_recording(rec_arg)
    t = time.perf_counter()
    n = sum(1 for _ in iter_frames(rec))
    return time.perf_counter() - t, n


def untrained_segmenter(path: Path) -> Path:
    """A randomly initialised (seeded) segmenter of the same architecture: timing only."""
    import torch

    from perception.segmentation import ContainerSegmenter, SegNet

    torch.manual_seed(0)
    path.write_bytes(ContainerSegmenter(SegNet(), {"untrained": True}).save_bytes())
    return path


def bench_perceive(
    rec_arg: Path, masks: str, log: bool, out: Path, weights: str | None = None,
    hands: str = "auto", stages: StageTimer | None = None, hands_parallel: bool = True,
    landmark_model: str = "full", decode_ahead: int = 2, repeat: int = 1,
    cues: str | None = None, mask_refine: str | None = None,
) -> tuple[float, int, dict]:  # type: ignore[type-arg]
    """Best wall time of ``repeat`` timed runs (after a 2-frame warm-up), frame count and
    the run's ``extra`` with ``cpu_s`` (process CPU time of that run, all threads)."""
    import contextlib
    import shutil

    from perception.mediapipe_hands import HandDetectorConfig
    from perception.perceive import PerceptionConfig
    from perception.perceive_log import perceive_to_dir

    det = HandDetectorConfig(landmark_model=landmark_model)
    fields = {f.name for f in dataclasses.fields(PerceptionConfig)}
    ahead = {"decode_ahead": decode_ahead} if "decode_ahead" in fields else {}  # older code
    if cues is not None:
        if "cues" not in fields:
            raise SystemExit("error: --cues: this code has no cues (PerceptionConfig.cues)")
        ahead["cues"] = cues
    if mask_refine is not None:
        ahead["mask_refine"] = mask_refine
    cfg = PerceptionConfig(masks=masks, segmentation_weights=weights, hands=hands,
                           hands_in_parallel=hands_parallel, hand_detector=det,
                           **ahead)  # fmt: skip
    fmts = ("rrd", "mcap") if log else ()
    # warm up (imports of the models and of the log writers, weights) on two frames with
    # the same formats, then time the whole recording
    perceive_to_dir(rec_arg, out / "warm", dataclasses.replace(cfg, max_frames=2),
                    formats=fmts, progress=False)  # fmt: skip
    best: tuple[float, int, dict] | None = None  # type: ignore[type-arg]
    for k in range(repeat):
        timer = stages if k == repeat - 1 else None  # stages: the last run only
        with timer if timer is not None else contextlib.nullcontext():
            run_out = out / f"run{k}"
            t, cpu, main = time.perf_counter(), time.process_time(), time.thread_time()
            res, _ = perceive_to_dir(rec_arg, run_out, cfg, formats=fmts, progress=False)
            wall = time.perf_counter() - t
        extra = dict(res.estimates.extra, cpu_s=time.process_time() - cpu,
                     main_cpu_s=time.thread_time() - main)  # fmt: skip
        shutil.rmtree(run_out, ignore_errors=True)
        if best is None or wall < best[0]:
            best = (wall, res.estimates.n_frames, extra)
        if timer is not None:
            extra_last = extra
    assert best is not None
    if stages is not None:
        best[2]["cpu_s_stages_run"] = extra_last["cpu_s"]
        best[2]["main_cpu_s_stages_run"] = extra_last["main_cpu_s"]
    return best


def bench_lode(repeats: int) -> list[tuple[str, float, float, float]]:
    cams = _cameras()
    rows = []
    for cid in ("C1", "C2", "C3", "C4", "C5", "C6"):
        f = SHARED / "containers" / cid / "width_profile.txt"
        if not f.exists():
            continue
        prof = np.loadtxt(f, delimiter=",", comments="#")[:, 1:]
        center = np.array([0.0, 0.0, -prof[0, 0]])
        m = [render_revolution_mask(prof, center, c) for c in cams]
        p = [c.projection for c in cams]
        cen = center + [0.002, -0.002, (prof[0, 0] + prof[-1, 0]) / 2]
        ts, cpu = [], []
        for _ in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            lode.estimate(m[0], m[1], p[0], p[1], cen)
            ts.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        # baseline: the same radius search, one height at a time
        cfg = lode.LodeConfig()
        z = cen[2] - cfg.half_range_m + cfg.dz_m * np.arange(151)
        t = time.perf_counter()
        for zi in z:
            lode.fit_radii(m[0], m[1], p[0], p[1], cen[:2], np.array([zi]), cfg)
        loop = time.perf_counter() - t
        t = time.perf_counter()
        lode.fit_radii(m[0], m[1], p[0], p[1], cen[:2], z, cfg)
        vec = time.perf_counter() - t
        rows.append((cid, statistics.median(ts) * 1000, statistics.median(cpu) * 1000,
                     loop / max(vec, 1e-9)))  # fmt: skip
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--recording", type=Path, help="a 1280x720 recording (default: generated)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--source", choices=("synth", "silhouette", "real"), default="synth",
                    help="the recording made when --recording is not given")
    ap.add_argument("--hands", default="auto", help="--hands of perceive (default auto)")
    ap.add_argument("--stages", action="store_true", help="time per stage (tracker, log on)")
    ap.add_argument("--skip-gt", action="store_true", help="only the tracker runs")
    ap.add_argument("--landmark-model", choices=("full", "lite"), default="full")
    ap.add_argument("--hands-serial", action="store_true",
                    help="the real hand detector in the main thread (default: a worker)")
    ap.add_argument("--decode-ahead", type=int, default=2,
                    help="frame pairs decoded ahead in a thread (0: in the loop)")
    ap.add_argument("--cues", default=None,
                    help="--cues of perceive (default: the code's default, hands,stereo)")
    ap.add_argument("--code", type=Path, default=None,
                    help="time the code of another checkout (its perception/, replay/)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="timed runs per configuration; the best wall time is reported")
    ap.add_argument("--lode-repeats", type=int, default=20)
    ap.add_argument("--segmentation-weights", default=None,
                    help="segmenter .pt of perceive (default: the code's, chosen by footage)")
    ap.add_argument("--mask-refine", default=None,
                    help="--mask-refine of perceive (default: the code's, chosen by footage)")
    ap.add_argument("--skip-lode", action="store_true")
    args = ap.parse_args()
    import os

    load0 = os.getloadavg()
    summary: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        make = {"synth": synth_recording, "silhouette": make_recording,
                "real": real_recording}[args.source]  # fmt: skip
        rec = args.recording or make(Path(tmp) / "ds", args.frames)
        have_weights = (ROOT / "perception" / "models" / "segmentation.pt").exists()
        dec, n = bench_decode(rec)
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; code {CODE}")
        print(f"decode only (baseline)      : {n / dec:6.1f} pairs/s  "
              f"({dec / n * 1000:.1f} ms/pair)")  # fmt: skip
        weights = args.segmentation_weights if have_weights else \
            str(untrained_segmenter(Path(tmp) / "seg.pt"))
        if not have_weights:
            print("no perception/models/segmentation.pt: tracker timed with untrained weights")
        for masks in ("tracker",) if args.skip_gt or args.source == "real" else ("tracker", "gt"):
            for log in (False, True):
                timer = StageTimer() if args.stages and log and masks == "tracker" else None
                t, n, extra = bench_perceive(rec, masks, log, Path(tmp) / f"out_{masks}_{log}",
                                             weights if masks == "tracker" else None,
                                             args.hands, timer, not args.hands_serial,
                                             args.landmark_model, args.decode_ahead,
                                             args.repeat, args.cues,
                                             args.mask_refine)  # fmt: skip
                det = extra.get("hand_detector")
                runs = (f", hand model runs palm {det['palm_runs']} landmark "
                        f"{det['landmark_runs']}" if det else "")  # fmt: skip
                cpu_ms = extra["cpu_s"] / n * 1000
                print(f"perceive masks={masks:7s} log={'on ' if log else 'off'}: {n / t:6.1f} "
                      f"pairs/s  ({t / n * 1000:.1f} ms/pair, {dec / t:.2f}x decode speed; "
                      f"lode runs {extra['lode_runs']}, "
                      f"filling clf {extra['filling_classifier']}, "
                      f"hands {extra['hands_source']}{runs}); CPU of all threads "
                      f"{cpu_ms:.1f} ms/pair")  # fmt: skip
                line = (f"{masks} masks, log {'on' if log else 'off'}: {n / t:.1f} pairs/s wall"
                        f" ({t / n * 1000:.1f} ms/pair), {cpu_ms:.1f} CPU ms/pair")
                if timer is not None:
                    inside = cpu_in = 0.0
                    parts = []
                    for name, tot in timer.total.items():
                        inside += tot
                        cpu_in += timer.cpu[name]
                        print(f"    {name:50s}: {tot / n * 1000:6.1f} ms/pair wall, "
                              f"{timer.cpu[name] / n * 1000:6.1f} ms/pair CPU "
                              f"({timer.calls[name]} calls)")  # fmt: skip
                        parts.append(f"{name.split(' (')[0]} {timer.cpu[name] / n * 1000:.1f}")
                    rest = (extra["cpu_s_stages_run"] - cpu_in) / n * 1000
                    print(f"    {'the rest (decoder threads, filters, ...)':50s}: "
                          f"{rest:6.1f} ms/pair CPU")  # fmt: skip
                    parts.append(f"rest {rest:.1f}")
                    main_ms = extra["main_cpu_s_stages_run"] / n * 1000
                    print(f"    {'main thread (all its stages)':50s}: {main_ms:6.1f} ms/pair CPU; "
                          f"the other threads (hands, decode, log writers): "
                          f"{extra['cpu_s_stages_run'] / n * 1000 - main_ms:.1f}")  # fmt: skip
                    parts.append(f"main thread {main_ms:.1f}")
                    line += " | per-stage CPU ms/pair: " + ", ".join(parts)
                summary.append(line)
    load1 = os.getloadavg()
    for line in summary:
        what = f"recording {args.recording}" if args.recording else f"{args.source} {W}x{H}"
        what += "" if CODE == ROOT else f", code {CODE}"
        print(f"RESULT {what}, {n} pairs, hands {args.hands}"
              f"{' serial' if args.hands_serial else ''}"
              f"{'' if args.cues is None else f', cues {args.cues}'}, "
              f"best of {args.repeat}: {line} "
              f"(load average {load0[0]:.1f} -> {load1[0]:.1f}, {os.cpu_count()} cores)")
    for cid, ms, cpu, ratio in [] if args.skip_lode else bench_lode(args.lode_repeats):
        print(f"LoDE {cid} 720p masks        : {ms:6.1f} ms/frame wall, {cpu:5.1f} ms CPU "
              f"(medians); vectorised radii {ratio:.1f}x a per-height loop")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
