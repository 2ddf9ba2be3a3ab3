"""The colours both viewers draw the entities with (Foxglove scene primitives and
annotations, Rerun meshes and boxes), so the two show the same scene.

>>> color_of("world/gt/jug/pose/mesh")
(1.0, 0.2, 0.8, 1.0)
"""

from __future__ import annotations

RGBA = tuple[float, float, float, float]
COLORS: tuple[tuple[str, RGBA], ...] = (
    ("/gt/jug/", (1.0, 0.2, 0.8, 1.0)),          # ground-truth jug: magenta
    ("/gt/container/", (0.0, 0.8, 1.0, 1.0)),    # ground-truth container: cyan
    ("/gt/hands/", (0.9, 0.9, 0.9, 1.0)),        # ground-truth hands: white
    ("/sim/container/", (0.6, 0.8, 1.0, 0.7)),   # simulated container mesh: light blue
    ("/perception/container/", (0.1, 0.9, 0.2, 0.7)),  # LoDE mesh: green, see-through
    ("/container/", (0.1, 0.9, 0.2, 1.0)),       # tracked container (mask, box): green
    ("keypoints_raw", (1.0, 0.6, 0.1, 1.0)),     # triangulated hands: orange
    ("/sim/hands/", (0.3, 0.5, 1.0, 1.0)),       # the simulated hands: blue
    ("/hands/", (1.0, 0.85, 0.1, 1.0)),          # filtered / 2D hand keypoints: yellow
    ("/sim/tables", (0.55, 0.42, 0.30, 1.0)),    # the tables: wood brown
    ("/sim/person/", (0.80, 0.52, 0.42, 0.45)),  # the person's body: see-through terracotta
)  # fmt: skip
"""Colour (r, g, b, a in 0..1) of an entity: the first pattern its path contains."""
DEFAULT_COLOR: RGBA = (0.8, 0.8, 0.8, 1.0)
ARM_COLOR: RGBA = (0.62, 0.66, 0.72, 1.0)
GRIPPER_COLOR: RGBA = (0.25, 0.25, 0.3, 1.0)


SEE_THROUGH: tuple[str, ...] = ("/sim/person/",)
"""Box entities drawn see-through (a filled outline) so what they hide stays visible: the
person's body stands between the usual viewpoints and the hands."""


def color_of(path: str) -> RGBA:
    """The colour an entity is drawn with in both viewers (see :data:`COLORS`)."""
    return next((c for key, c in COLORS if key in path), DEFAULT_COLOR)


def rgba8(rgba: RGBA) -> tuple[int, int, int, int]:
    """``rgba`` as 0..255 integers (Rerun's colour components)."""
    r, g, b, a = (int(round(255 * min(max(v, 0.0), 1.0))) for v in rgba)
    return (r, g, b, a)
