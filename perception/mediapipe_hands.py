"""The real hand detector: MediaPipe's palm and 21-landmark models, tracked across frames.

Per view, a :class:`HandTracker` keeps up to ``max_hands`` hand regions: each frame, the
landmark model runs on a 224×224 crop of every tracked region (rotated so the hand
points up, :mod:`perception.hand_geometry`); a hand whose presence score falls under
``min_presence`` is lost. The palm model (192×192 letterbox of the whole frame) runs
only when fewer than ``max_hands`` hands are tracked, at most every
``redetect_every`` frames (every frame while none is tracked); a palm whose region
overlaps a tracked hand is skipped. Landmarks come back in image pixels in our OpenPose
order (:data:`perception.hand_geometry.MEDIAPIPE_TO_OPENPOSE`), with the presence score
as confidence and the model's handedness as P(right hand of the person).

The models run with LiteRT (``ai-edge-litert``, the TFLite runtime, one thread, XNNPACK),
from the files :mod:`perception.hand_models` caches at install time.

Left/right across the two views (:func:`assign_sides`): the hands of view 1 and view 2
are paired by the reprojection error of their triangulated palm points, each pair (or
single hand) is called left or right by the sum of its views' handedness log-odds, and
two hands never get the same side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception import hand_geometry as hg
from perception.hand_models import model_path

FloatArray = NDArray[np.float64]
N_KP = 21


@contextlib.contextmanager
def _native_stderr_to_null() -> Iterator[None]:
    """File descriptor 2 to /dev/null for the block: LiteRT's C++ runtime writes an INFO line
    ("Created TensorFlow Lite XNNPACK delegate for CPU.") there when it allocates, which
    would break the one-line output of our commands. Python's own errors are exceptions
    and pass through."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class TfliteModel:
    """One .tflite model on the LiteRT interpreter (float32 NHWC input, named outputs)."""

    def __init__(self, path: Path, threads: int = 1, batch: int = 1) -> None:
        from ai_edge_litert.interpreter import Interpreter

        self.interpreter = Interpreter(model_path=str(path), num_threads=threads)
        self.input_index = self.interpreter.get_input_details()[0]["index"]
        if batch != 1:  # the files are made for batch 1; LiteRT resizes the graph
            shape = self.interpreter.get_input_details()[0]["shape"]
            self.interpreter.resize_tensor_input(self.input_index, [batch, *shape[1:]])
        with _native_stderr_to_null():
            self.interpreter.allocate_tensors()
        self.batch = batch
        self.outputs = {d["name"]: d["index"] for d in self.interpreter.get_output_details()}

    def run(self, x: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        """Outputs by tensor name for one input batch (``batch``, H, W, 3) float32 in [0, 1]."""
        self.interpreter.set_tensor(self.input_index, x)
        self.interpreter.invoke()
        return {k: self.interpreter.get_tensor(i) for k, i in self.outputs.items()}


@dataclasses.dataclass(frozen=True)
class HandDetectorConfig:
    """Parameters of the hand detector and tracker."""

    max_hands: int = 2
    min_palm_score: float = 0.4  # (0.5 in MediaPipe: misses a real CCM hand at 0.49)
    palm_nms_iou: float = 0.3
    min_presence: float = 0.5  # landmark model's hand-presence score to keep a hand
    redetect_every: int = 10  # frames between palm searches while < max_hands are tracked
    duplicate_iou: float = 0.3  # two hands whose landmark boxes overlap this much are one
    threads: int = 1
    landmark_model: str = "full"  # "full" | "lite" (MediaPipe's smaller landmark model)
    side_memory: float = 0.8  # weight of a track's past handedness log-odds per frame


@dataclasses.dataclass(frozen=True)
class Hand2D:
    """One hand found in one image."""

    keypoints_px: FloatArray  # (21, 3) x_px, y_px, z (relative depth, px), OpenPose order
    presence: float  # landmark model's hand presence score in [0, 1]
    p_right: float  # P(the person's right hand), from the model's handedness
    roi: hg.HandRoi  # the crop the landmarks came from
    detected: bool  # True when the crop came from the palm model this frame


class HandModels:
    """The two models, loaded once (checksums verified by :func:`model_path`)."""

    def __init__(self, folder: Path | None = None, threads: int = 1,
                 landmark_model: str = "full") -> None:  # fmt: skip
        if landmark_model not in ("full", "lite"):
            from replay.errors import InputError

            raise InputError(f"hand landmark model {landmark_model!r}: not full or lite")
        self.threads = threads
        self.palm = TfliteModel(model_path("palm_detection_full.tflite", folder), threads)
        self._landmark_path = model_path(f"hand_landmark_{landmark_model}.tflite", folder)
        self.landmark = TfliteModel(self._landmark_path, threads)
        self._batched: dict[int, TfliteModel] = {1: self.landmark}
        self.anchors = hg.ssd_anchors()
        names = sorted(self.landmark.outputs)  # Identity..Identity_3
        self._lm_names = names

    def palms(self, bgr: NDArray[np.uint8], config: HandDetectorConfig
              ) -> list[tuple[float, FloatArray, FloatArray]]:  # fmt: skip
        """Palms in a BGR image: (score, box (4,) px, keypoints (7, 2) px), best first."""
        import cv2

        h, w = bgr.shape[:2]
        lb = hg.Letterbox.fit(w, h)
        size = hg.PALM_INPUT_PX
        inp = cv2.warpAffine(bgr, lb.affine(), (size, size), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))  # fmt: skip
        x = (inp[None, :, :, ::-1].astype(np.float32)) / 255.0
        out = self.palm.run(np.ascontiguousarray(x))
        boxes = next(v for v in out.values() if v.shape[-1] == 18)
        scores = next(v for v in out.values() if v.shape[-1] == 1)
        s, b, k = hg.decode_palms(boxes[0], scores[0], self.anchors, config.min_palm_score)
        dets = hg.weighted_nms(s, b, k, config.palm_nms_iou)
        res = []
        for d in dets:
            corners = lb.to_image(d.box.reshape(2, 2)).ravel()
            res.append((d.score, corners, lb.to_image(d.keypoints)))
        return res

    def landmarks(self, bgr: NDArray[np.uint8], roi: hg.HandRoi
                  ) -> tuple[FloatArray, float, float]:  # fmt: skip
        """Landmarks of the hand in ``roi``: (21, 3) image px (OpenPose order), presence,
        P(right hand of the person)."""
        return self.landmarks_batch([(bgr, roi)])[0]

    def landmarks_batch(self, items: list[tuple[NDArray[np.uint8], hg.HandRoi]]
                        ) -> list[tuple[FloatArray, float, float]]:  # fmt: skip
        """:meth:`landmarks` of several (BGR image, region) pairs in one model run (a
        batch of that size: one interpreter per batch size, made on first use); the
        results are those of one run per crop, bit for bit (tested)."""
        import cv2

        n = len(items)
        if n == 0:
            return []
        size = hg.LANDMARK_INPUT_PX
        x = np.empty((n, size, size, 3), np.float32)
        for i, (bgr, roi) in enumerate(items):
            crop = cv2.warpAffine(bgr, hg.crop_affine(roi, size), (size, size),
                                  flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=(0, 0, 0))  # fmt: skip
            np.divide(crop[:, :, ::-1], np.float32(255.0), out=x[i], dtype=np.float32)
        model = self._batched.get(n)
        if model is None:
            model = self._batched[n] = TfliteModel(self._landmark_path, self.threads, n)
        out = model.run(x)
        lm_name, flag_name, hand_name = self._lm_names[0], self._lm_names[1], self._lm_names[2]
        res = []
        for i, (_, roi) in enumerate(items):
            lm = out[lm_name][i].reshape(N_KP, 3).astype(np.float64)
            presence = float(out[flag_name][i].ravel()[0])
            handed = float(out[hand_name][i].ravel()[0])
            pts = hg.landmarks_to_image(lm, roi, size)[hg.MEDIAPIPE_TO_OPENPOSE]
            # on unmirrored camera images (the person facing the camera) this score is
            # high for the person's right hand (checked on the real CCM frames)
            res.append((pts, presence, handed))
        return res


class HandTracker:
    """Hands of one view across frames (see the module docstring)."""

    def __init__(self, models: HandModels, config: HandDetectorConfig | None = None) -> None:
        self.models = models
        self.config = config or HandDetectorConfig()
        self.tracked: list[Hand2D] = []
        self.since_search = math.inf
        self.palm_runs = 0
        self.landmark_runs = 0

    def track_rois(self) -> list[hg.HandRoi]:
        """This frame's regions of the tracked hands (from the last frame's landmarks)."""
        return [hg.roi_from_landmarks(h.keypoints_px) for h in self.tracked]

    def step(self, bgr: NDArray[np.uint8],
             tracked: list[tuple[FloatArray, float, float]] | None = None,
             rois: list[hg.HandRoi] | None = None) -> list[Hand2D]:
        """The hands in this frame (BGR image), best presence first. ``tracked``: the
        landmark model's results on :meth:`track_rois` when already run (batched with
        the other view by :class:`StereoHands`, which passes those ``rois`` too), else
        they are run here."""
        c = self.config
        found: list[Hand2D] = []
        rois = self.track_rois() if rois is None else rois
        if tracked is None:
            tracked = self.models.landmarks_batch([(bgr, r) for r in rois])
        if len(tracked) != len(rois):
            raise ValueError(f"{len(tracked)} landmark results for {len(rois)} tracked hands")
        for h, roi, (kp, pres, pr) in zip(self.tracked, rois, tracked, strict=True):
            self.landmark_runs += 1
            if pres >= c.min_presence and not _duplicate(kp, found, c.duplicate_iou):
                # handedness is a property of the track: its log-odds are smoothed
                # along it, so a hand's side does not flip on one unsure frame
                lo = c.side_memory * _logit(h.p_right) + (1 - c.side_memory) * _logit(pr)
                found.append(Hand2D(kp, pres, _sigmoid(lo), roi, False))
        self.since_search += 1
        if len(found) < c.max_hands and (not found or self.since_search >= c.redetect_every):
            self.since_search = 0
            self.palm_runs += 1
            for _, box, kps in self.models.palms(bgr, c):
                if len(found) >= c.max_hands:
                    break
                centre = (box[:2] + box[2:]) / 2
                if any(_inside(centre, hg.landmark_box(h.keypoints_px)) for h in found):
                    continue  # a palm of a hand already tracked
                roi = hg.roi_from_palm(box, kps)
                kp, pres, pr = self.models.landmarks(bgr, roi)
                self.landmark_runs += 1
                if pres >= c.min_presence and not _duplicate(kp, found, c.duplicate_iou):
                    found.append(Hand2D(kp, pres, pr, roi, True))
        found.sort(key=lambda h: -h.presence)
        self.tracked = found
        return found


def hands_in_image(models: HandModels, bgr: NDArray[np.uint8],
                   config: HandDetectorConfig | None = None) -> FloatArray | None:
    """The hands of one still image (BGR): a palm search, then one tracking step from it
    (the landmarks refined on their own regions, as in a recording's second frame);
    their 2D keypoints (n, 21, 2) px, best presence first, or None when none is found."""
    tracker = HandTracker(models, config)
    tracker.step(bgr)
    found = tracker.step(bgr)
    return np.stack([h.keypoints_px[:, :2] for h in found]) if found else None


SCENE_MIN_PALM = 0.1
SCENE_MIN_PRESENCE = 0.2
"""A hand is taken to be in view, for telling a scene with a person from a table top
(:func:`hand_in_view`), at a palm score and a landmark presence well below the detector's
own (0.4, 0.5: those keep hands to track): on the real CCM frames a blurred hand holding a
box gives 0.34 / 0.34 and the others 0.79–1.00, the real table-top crops and product photos
at most 0.09 presence (benchmarks/README.md "The tabletop weights"; chosen on those images)."""


def hand_in_view(models: HandModels, bgr: NDArray[np.uint8], max_palms: int = 3) -> bool:
    """Whether a hand is probably in this image (BGR), a person with it: one of its best
    ``max_palms`` palms scores at least :data:`SCENE_MIN_PALM` and its landmarks' presence
    at least :data:`SCENE_MIN_PRESENCE`."""
    config = HandDetectorConfig(min_palm_score=SCENE_MIN_PALM)
    for _, box, kps in models.palms(bgr, config)[:max_palms]:
        if models.landmarks(bgr, hg.roi_from_palm(box, kps))[1] >= SCENE_MIN_PRESENCE:
            return True
    return False


def person_in_view(models: HandModels, images: Sequence[NDArray[np.uint8]],
                   hands: Sequence[FloatArray | None]) -> bool:
    """Whether a person is in any of ``images`` (BGR): one of the ``hands`` found in them
    (:func:`hands_in_image`, one entry per image), else a hand probably there
    (:func:`hand_in_view`, run only then)."""
    return any(h is not None for h in hands) or any(hand_in_view(models, im) for im in images)


def _inside(p: FloatArray, box: FloatArray) -> bool:
    return bool(box[0] <= p[0] <= box[2] and box[1] <= p[1] <= box[3])


def _duplicate(kp: FloatArray, others: list[Hand2D], iou: float) -> bool:
    """True when landmarks ``kp`` overlap one of ``others`` by box IoU > ``iou``."""
    box = hg.landmark_box(kp)
    return any(hg.box_iou(box, hg.landmark_box(h.keypoints_px))[0] > iou for h in others)


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def _logit(p: float) -> float:
    q = min(max(p, 1e-4), 1 - 1e-4)
    return math.log(q / (1 - q))


def _pair_error_px(a: Hand2D, b: Hand2D, p1: FloatArray, p2: FloatArray) -> float:
    """Mean over the views of the median reprojection error (px) of the wrist and finger
    bases of two hands triangulated as one."""
    from perception.triangulation import project, triangulate

    idx = [0, 5, 9, 13, 17]  # wrist and finger bases: stable between views
    xyz = triangulate(p1, p2, a.keypoints_px[idx, :2], b.keypoints_px[idx, :2],
                      gate_px=None)  # fmt: skip
    if not np.isfinite(xyz).all():
        return math.inf
    err = 0.0
    for p, h in ((p1, a), (p2, b)):
        uv, depth = project(p, xyz)
        if (depth <= 0).any():
            return math.inf
        err += float(np.median(np.linalg.norm(uv - h.keypoints_px[idx, :2], axis=1)))
    return err / 2


def assign_sides(
    view1: list[Hand2D], view2: list[Hand2D], p1: FloatArray, p2: FloatArray,
    max_pair_error_px: float = 40.0,
) -> FloatArray:  # fmt: skip
    """Left/right hands of one stereo frame → (2 views, 2 sides (left, right), 21, 3)
    x_px, y_px, confidence (NaN and 0 where a side is not seen in a view).

    Hands of the two views are paired when their palm points triangulate with a median
    reprojection error under ``max_pair_error_px`` (the pairing of least total error);
    each pair or lone hand gets a side by its summed handedness log-odds, the more
    confident one first, and the other hand the other side.
    """
    out = np.full((2, 2, N_KP, 3), np.nan)
    out[..., 2] = 0.0
    pairs: list[tuple[Hand2D | None, Hand2D | None]] = []
    used2: set[int] = set()
    cands = sorted(
        ((_pair_error_px(a, b, p1, p2), i, j) for i, a in enumerate(view1)
         for j, b in enumerate(view2)), key=lambda t: t[0])  # fmt: skip
    used1: set[int] = set()
    for err, i, j in cands:
        if err > max_pair_error_px or i in used1 or j in used2:
            continue
        used1.add(i)
        used2.add(j)
        pairs.append((view1[i], view2[j]))
    pairs += [(a, None) for i, a in enumerate(view1) if i not in used1]
    pairs += [(None, b) for j, b in enumerate(view2) if j not in used2]
    scored = []
    for a, b in pairs:
        lo = sum(_logit(h.p_right) for h in (a, b) if h is not None)
        scored.append((abs(lo), lo, a, b))
    scored.sort(key=lambda t: -t[0])
    taken: set[int] = set()
    for _, lo, a, b in scored:
        side = 1 if lo > 0 else 0
        if side in taken:
            side = 1 - side
        if side in taken:
            break  # more than two hands: keep the two most confident
        taken.add(side)
        for v, h in enumerate((a, b)):
            if h is not None:
                out[v, side, :, :2] = h.keypoints_px[:, :2]
                out[v, side, :, 2] = h.presence
    return out


@dataclasses.dataclass
class StereoHands:
    """Both views' trackers and the side assignment; one :meth:`step` per frame pair."""

    models: HandModels
    projections: tuple[FloatArray, FloatArray]
    config: HandDetectorConfig = dataclasses.field(default_factory=HandDetectorConfig)

    def __post_init__(self) -> None:
        self.trackers = [HandTracker(self.models, self.config) for _ in range(2)]
        self.last: list[list[Hand2D]] = [[], []]

    def step(self, img1: NDArray[np.uint8], img2: NDArray[np.uint8]) -> FloatArray:
        """Keypoints (2 views, 2 sides, 21, 3) of one frame pair (BGR images). The tracked
        hands of both views go through the landmark model in one batch (one run instead
        of up to four: the same results, less time per crop)."""
        rois = [t.track_rois() for t in self.trackers]
        res = self.models.landmarks_batch([(img, r) for img, rs in zip((img1, img2), rois,
                                                                      strict=True)
                                           for r in rs])  # fmt: skip
        n1 = len(rois[0])
        h1 = self.trackers[0].step(img1, res[:n1], rois[0])
        h2 = self.trackers[1].step(img2, res[n1:], rois[1])
        self.last = [h1, h2]
        return assign_sides(h1, h2, *self.projections)

    def counts(self) -> dict[str, Any]:
        """Model runs so far, per view."""
        return {"palm_runs": [t.palm_runs for t in self.trackers],
                "landmark_runs": [t.landmark_runs for t in self.trackers]}  # fmt: skip
