"""A coin as a scale reference: find it in a photo and measure its diameter in px.

The CORSMAL product photos (``../shared/corsmal/real/products/``) show each container on a
white background with a coin standing on its edge beside it, face to the camera. The coin
is a British £1 (the 12-sided bimetallic coin of 2017: a gold-coloured nickel-brass outer
ring, a silver-coloured centre, the rose/leek/thistle/shamrock crown on the reverse, as
seen in every one of those photos). The Royal Mint gives its diameter as 23.43 mm *point
to point* (its 12 corners); across its flats it is 23.43·cos 15° = 22.63 mm. At the
photos' 20–50 px a coin the corners are not resolved, so its diameter is measured by area
(:func:`find_coin`: the blob's equivalent-circle diameter), which for a regular
dodecagon of circumdiameter D is D·sqrt(3/π) = :data:`GBP1_AREA_DIAMETER_MM`.

>>> import numpy as np, cv2
>>> img = np.full((200, 200, 3), 235, np.uint8)
>>> _ = cv2.circle(img, (120, 150), 20, (40, 150, 190), -1)
>>> c = find_coin(img)
>>> round(c.center_px[0]), round(c.center_px[1]), round(c.diameter_px)
(120, 150, 40)
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
from numpy.typing import NDArray

GBP1_POINT_TO_POINT_MM = 23.43
"""The 12-sided £1 coin's maximum diameter (corner to corner), Royal Mint."""

GBP1_AREA_DIAMETER_MM = GBP1_POINT_TO_POINT_MM * math.sqrt(3.0 / math.pi)
"""The diameter of the circle of the coin's area (a regular dodecagon of circumradius R
has area 3R²): 22.90 mm. What :attr:`Coin.diameter_px` measures."""


@dataclasses.dataclass(frozen=True)
class Coin:
    """A coin found in an image: ``center_px`` (x, y), ``diameter_px`` (its blob's
    equivalent-circle diameter), ``hough_diameter_px`` (the circle that found it), and
    ``mask`` (H, W) of its pixels."""

    center_px: tuple[float, float]
    diameter_px: float
    hough_diameter_px: float
    mask: NDArray[np.bool_]

    def mm_per_px(self, area_diameter_mm: float = GBP1_AREA_DIAMETER_MM) -> float:
        """The scale at the coin (mm per px) for a coin of that area diameter (mm)."""
        return float(area_diameter_mm / self.diameter_px)


def find_coin(image_bgr: NDArray[np.uint8], min_frac: float = 0.04,
              max_frac: float = 0.15) -> Coin | None:
    """The most salient circle of diameter ``2·min_frac``–``2·max_frac`` × the image's
    shorter side (OpenCV's gradient Hough transform on the grey image blurred by a
    Gaussian of σ 1 px), then its pixels: within 1.25 × the circle's radius, those whose
    Lab colour is farther from the background's (the median of the ring 1.3–1.6 radii
    out) than an Otsu threshold of those distances, or than half the median distance of
    the coin's outer ring (0.75–0.95 radii: the edge at its 50 % level) when higher; the
    connected part holding the centre, holes filled. None when no circle is found. Pure."""
    img = np.asarray(image_bgr, np.uint8)
    grey = cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), (5, 5), 1.0)
    side = min(grey.shape)
    circles = cv2.HoughCircles(grey, cv2.HOUGH_GRADIENT, dp=1, minDist=side / 4,
                               param1=120, param2=20, minRadius=int(min_frac * side),
                               maxRadius=int(max_frac * side))
    if circles is None:
        return None
    cx, cy, r = (float(v) for v in circles[0][0])
    h, w = grey.shape
    yy, xx = np.mgrid[0:h, 0:w]
    dist = np.hypot(xx - cx, yy - cy)
    lab = cv2.cvtColor(img, cv2.COLOR_BGR2LAB).astype(np.float64)
    ring = (dist >= 1.3 * r) & (dist <= 1.6 * r)
    inside = dist <= 1.25 * r
    if not ring.any():
        return None
    bg = np.median(lab[ring], axis=0)
    d = np.linalg.norm(lab - bg, axis=2)
    vals = np.clip(d[inside], 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(vals.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    # the edge at half-way between the background and the coin's outer (brass) ring, so
    # that the blob's area counts the pixels more than half covered (Otsu's split of
    # the distances alone lies nearer the background: edge pixels would count whole)
    band = (dist >= 0.75 * r) & (dist <= 0.95 * r) & (d > thr)
    if band.any():
        thr = max(float(thr), 0.5 * float(np.median(d[band])))
    fg = ((d > thr) & inside).astype(np.uint8)
    n, lbl = cv2.connectedComponents(fg, connectivity=8)
    c = lbl[int(round(min(max(cy, 0), h - 1))), int(round(min(max(cx, 0), w - 1)))]
    if c == 0:  # the centre itself is background-coloured: take the largest part
        if n < 2:
            return None
        c = 1 + int(np.argmax(np.bincount(lbl[lbl > 0].ravel())[1:]))
    blob = (lbl == c).astype(np.uint8)
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(blob)
    cv2.drawContours(filled, contours, -1, 1, -1)
    mask = filled > 0
    ys, xs = np.nonzero(mask)
    return Coin((float(xs.mean()), float(ys.mean())),
                float(2.0 * math.sqrt(mask.sum() / math.pi)), 2.0 * r, mask)
