"""``handover lode PHOTO``: a container's height and widths from one photo.

One photo has no depth, so it gives a container's proportions, not its size: the mask is
measured as a solid of revolution's silhouette (:mod:`perception.single_view`: turned
upright, and where its rim's top arc shows, the height corrected for the camera's
elevation), and one length in mm sets the scale. That length is the container's known
widest diameter, or its known height, or a British £1 coin standing beside it, as in
CORSMAL's product photos (:mod:`perception.coin`). This is how the real-container
benchmarks measure our masks (``benchmarks/eval_real_segmentation.py``,
``benchmarks/eval_real_products.py``), so a user's photo is measured the same way.

>>> import numpy as np
>>> m = np.zeros((120, 80), bool); m[10:100, 20:60] = True  # a side view, 90 x 40 px
>>> d = photo_dimensions(m, width_mm=80.0)
>>> round(d.height_mm), round(d.width_max_mm), d.scale
(180, 80, 'width')
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception.container_masks import REAL_FOOTAGE_REFINE
from perception.single_view import radius_profile_px, silhouette_geometry, upright
from replay.containers import volume_from_profile_ml
from replay.errors import InputError

SCALES: tuple[str, ...] = ("width", "height", "coin")
"""What sets a photo's scale: the known widest diameter, the known height, a £1 coin."""


@dataclasses.dataclass(frozen=True)
class PhotoDimensions:
    """A container's size from one photo, mm.

    ``height_mm``: the solid's height (elevation corrected); ``width_max_mm``: its widest
    diameter; ``width_bottom_mm``: the widest row of its bottom 15 %; ``volume_ml``: the
    solid's outer volume from its radius profile
    (:func:`perception.single_view.radius_profile_px`); ``sin_elevation``:
    the camera's elevation over the rim the top arc shows (0: none seen, a side view);
    ``tilt_deg``: the container's lean in the image that was undone; ``mm_per_px``: the
    scale; ``scale``: which of :data:`SCALES` set it. NaN sizes for an empty mask."""

    height_mm: float
    width_max_mm: float
    width_bottom_mm: float
    volume_ml: float
    sin_elevation: float
    tilt_deg: float
    mm_per_px: float
    scale: str


def photo_dimensions(mask: NDArray[np.bool_], *, width_mm: float | None = None,
                     height_mm: float | None = None, mm_per_px: float | None = None
                     ) -> PhotoDimensions:  # fmt: skip
    """The container's size (mm) from its mask in one photo, with exactly one of: its known
    widest diameter ``width_mm``, its known height ``height_mm``, or the photo's scale
    ``mm_per_px`` at the container (a coin beside it). The known length comes back as
    given; the others follow from the silhouette's proportions
    (:func:`perception.single_view.silhouette_geometry`, turned upright). Pure."""
    given = [v is not None for v in (width_mm, height_mm, mm_per_px)]
    if sum(given) != 1:
        raise ValueError("give exactly one of width_mm, height_mm, mm_per_px")
    up, tilt = upright(np.asarray(mask, bool))
    g = dataclasses.replace(silhouette_geometry(up), tilt=tilt)
    hp, wp, bp = g.solid_height_px, g.width_px, g.base_width_px
    nan = float("nan")
    if not (np.isfinite(hp) and hp > 0 and wp > 0):
        scale = SCALES[given.index(True)]
        return PhotoDimensions(nan, nan, nan, nan, nan, nan, nan, scale)
    # the known length times a ratio of px, in that order: the real-image benchmarks'
    # figures stay what they were to the last digit
    if width_mm is not None:
        h, w, b, s, name = width_mm * hp / wp, width_mm, width_mm * bp / wp, width_mm / wp, "width"
    elif height_mm is not None:
        h, w, b, s, name = height_mm, height_mm * wp / hp, height_mm * bp / hp, height_mm / hp, \
            "height"
    else:
        s = float(mm_per_px or 0.0)
        h, w, b, name = hp * s, wp * s, bp * s, "coin"
    z_px, r_px = radius_profile_px(up, g)
    volume = volume_from_profile_ml(z_px * s / 1000.0, r_px * s / 1000.0)  # mm -> m
    return PhotoDimensions(float(h), float(w), float(b), volume, float(g.sin_elevation),
                           math.degrees(math.atan(g.tilt)), float(s), name)


def portrait(frame_bgr: NDArray[np.uint8]) -> bool:
    """Whether a photo is taller than wide: then it is taken to show one container, close,
    and is segmented in a canvas (:func:`perception.frame_masks.crop_container_masks`). The
    network learnt containers at the size they have in a landscape CCM frame (a fifth to a
    quarter of its height in the real ones); in a tight crop, or a close photo of one
    container, it finds only a part (the real crops segmented as frames: 3–32 % of the
    crop's height found). Pure."""
    return bool(frame_bgr.shape[0] > frame_bgr.shape[1])


def edges_touched(mask: NDArray[np.bool_]) -> tuple[str, ...]:
    """The photo's edges (``top``, ``bottom``, ``left``, ``right``) that ``mask`` touches:
    there the container may be cut, and its sizes with it. Pure."""
    m = np.asarray(mask, bool)
    sides = (("top", m[0]), ("bottom", m[-1]), ("left", m[:, 0]), ("right", m[:, -1]))
    return tuple(name for name, line in sides if line.any())


def _without(frame_bgr: NDArray[np.uint8], mask: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """The photo with ``mask`` (grown by 3 px) painted over from its surroundings (OpenCV's
    Telea inpainting): the segmenter then cannot take a coin for the container."""
    import cv2

    grown = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8))
    return np.asarray(cv2.inpaint(frame_bgr, grown, 5, cv2.INPAINT_TELEA), np.uint8)


def _overlay_png(frame_bgr: NDArray[np.uint8], mask: NDArray[np.bool_],
                 coin_mask: NDArray[np.bool_] | None, d: PhotoDimensions) -> bytes:
    """The photo with the container's outline (green), the coin's (blue) and the sizes."""
    import cv2

    img = np.array(frame_bgr, np.uint8)
    for m, colour in ((mask, (0, 200, 0)), (coin_mask, (255, 80, 0))):
        if m is None:
            continue
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, contours, -1, colour, max(1, img.shape[1] // 400))
    text = (f"h {d.height_mm:.0f} mm, w {d.width_max_mm:.0f} mm, "
            f"base {d.width_bottom_mm:.0f} mm, {d.volume_ml:.0f} mL ({d.scale})")
    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), _ = cv2.getTextSize(text, font, 1.0, 1)
    size = min(img.shape[1] / 1600 + 0.3, (img.shape[1] - 8) / tw)  # fits the photo's width
    for colour, thick in (((0, 0, 0), 3), ((255, 255, 255), 1)):
        cv2.putText(img, text, (4, 4 + int(round(th * size))), font, size, colour, thick,
                    cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise InputError("could not encode the overlay PNG")
    return bytes(buf.tobytes())


def lode_photo(image: Path, *, width_mm: float | None = None, height_mm: float | None = None,
               coin: bool = False, mask: Path | None = None, crop: bool | None = None,
               segmentation_weights: Path | None = None,
               mask_refine: str = REAL_FOOTAGE_REFINE, overlay: Path | None = None
               ) -> dict[str, Any]:  # fmt: skip
    """Measure the container in one photo (:func:`photo_dimensions`); a JSON-ready dict.

    The scale: ``width_mm`` or ``height_mm`` (the container's known widest diameter or
    height), or ``coin`` (a £1 coin beside it, :func:`perception.coin.find_coin`; its
    pixels are never the container's). The mask: ``mask`` (a binary PNG), else segmented
    as ``handover lode`` segments a view (weights by the scene, ``mask_refine``), the
    photo first placed in a canvas when ``crop`` (a photo cut tight around the container,
    :func:`perception.frame_masks.crop_container_masks`; None: when the photo is taller than
    wide, :func:`portrait`). ``overlay``: a PNG of the photo
    with the outlines and the sizes, written atomically. ``warnings`` in the result: a
    container touching the photo's edge (:func:`edges_touched`). :class:`InputError` for
    what cannot be measured."""
    import cv2

    from perception.lode_cli import read_image, read_mask, segment_views
    from replay.files import atomic_write_bytes

    for flag, v in (("--known-width-mm", width_mm), ("--known-height-mm", height_mm)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"{flag} {v}: not a length; give the container's size in mm (> 0)")
    if sum((width_mm is not None, height_mm is not None, coin)) != 1:
        raise InputError(f"{image}: one photo needs one known length for its scale: give "
                         "--known-width-mm, --known-height-mm or --coin")
    frame = read_image(image, cv2.IMREAD_COLOR)
    found = None
    if coin:
        from perception.coin import find_coin

        found = find_coin(frame)
        if found is None:
            raise InputError(f"{image}: no coin found for the scale; give "
                             "--known-width-mm or --known-height-mm instead")
    used: Path | None = None
    if mask is not None:
        container, source = read_mask(mask, frame), "given"
    else:
        seen = frame if found is None else _without(frame, found.mask)
        crop = portrait(frame) if crop is None else crop
        (container,), used = segment_views([seen], segmentation_weights, mask_refine, crop)
        source = "segmented"
    if found is not None:
        container = container & ~found.mask
        if not container.any():
            raise InputError(f"{image}: the only container found is the coin; give --mask1")
    d = photo_dimensions(container, width_mm=width_mm, height_mm=height_mm,
                         mm_per_px=found.mm_per_px() if found is not None else None)
    if not math.isfinite(d.height_mm):
        raise InputError(f"{image}: the container's mask cannot be measured (too small)")
    warnings = []
    if cut := edges_touched(container):
        warnings.append(f"the container touches the photo's {' and '.join(cut)} edge: it may "
                        "be cut, and its sizes with it")
    if overlay is not None:
        atomic_write_bytes(overlay, _overlay_png(frame, container,
                                                 None if found is None else found.mask, d))
    return {
        "masks": source,
        "segmentation_weights": None if used is None else used.name,
        "mask_refine": None if used is None else mask_refine,
        "canvas": None if used is None else bool(crop),
        "scale": d.scale,
        "mm_per_px": d.mm_per_px,
        "dimensions": {"height_mm": d.height_mm, "width_max_mm": d.width_max_mm,
                       "width_bottom_mm": d.width_bottom_mm, "volume_ml": d.volume_ml},
        "sin_elevation": d.sin_elevation,
        "tilt_deg": d.tilt_deg,
        "coin_diameter_px": None if found is None else found.diameter_px,
        "warnings": warnings,
    }
