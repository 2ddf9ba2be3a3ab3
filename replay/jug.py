"""The jug of the synthetic recordings: its catalog numbers and its mesh (pure numpy).

The jug frame has its origin at the centroid (the axis at half height), z up, the spout
at +x and the handle at -x. The synthetic renderer (``sim.synth``) draws the jug from
these numbers, and the logs carry :func:`jug_mesh` as ``world/gt/jug/pose/mesh`` so
both viewers show it at its ground-truth pose.

>>> mesh = jug_mesh()
>>> round(float(mesh.vertices_m[:, 2].min()), 3), round(float(mesh.vertices_m[:, 2].max()), 3)
(-0.075, 0.085)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from replay.schema import Mesh

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

JUG_HEIGHT_M = 0.15
JUG_RADIUS_BOTTOM_M = 0.043
JUG_RADIUS_TOP_M = 0.039
JUG_WALL_M = 0.003
"""Wall thickness; the inner bottom is JUG_BASE_M above the outer one."""
JUG_BASE_M = 0.008
JUG_SPOUT_M = np.array([0.052, 0.0, 0.5 * JUG_HEIGHT_M + 0.006])
"""Where the pour leaves the jug: the spout's tip, m (jug frame)."""
JUG_SPOUT_RADIUS_M = 0.016
JUG_SPOUT_LENGTH_M = 0.03
JUG_SPOUT_DROP_M = 0.012
"""The spout's axis runs along +x this far below JUG_SPOUT_M."""
JUG_HANDLE_X_M = -0.068
JUG_HANDLE_RADIUS_M = 0.011
JUG_HANDLE_LENGTH_M = 0.10
JUG_HANDLE_ARM_M = (0.035, 0.016, 0.012)
"""Full sizes x, y, z of the two bars joining the handle to the body."""
JUG_HANDLE_ARM_X_M = JUG_HANDLE_X_M + 0.022
JUG_HANDLE_ARM_Z_M = 0.045
"""Centre x of the handle's bars and their height (±) above and below the centroid."""


def _orient_outward(vertices: FloatArray, triangles: IntArray) -> IntArray:
    """The triangles of a closed mesh wound so its signed volume is positive (normals out)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    return triangles if volume >= 0 else triangles[:, ::-1].copy()


def revolve(z_m: FloatArray, r_m: FloatArray, sections: int) -> tuple[FloatArray, IntArray]:
    """Closed surface of revolution about z of an (r, z) polyline that starts and ends on the
    axis (r = 0): rings of ``sections`` vertices (one vertex where r = 0), outward-wound."""
    theta = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    vertices: list[FloatArray] = []
    rings: list[IntArray] = []
    count = 0
    for z, r in zip(np.asarray(z_m, float), np.asarray(r_m, float), strict=True):
        if r <= 1e-12:
            vertices.append(np.array([[0.0, 0.0, z]]))
            rings.append(np.full(sections, count, np.int64))
            count += 1
        else:
            vertices.append(np.column_stack([r * ring, np.full(sections, z)]))
            rings.append(count + np.arange(sections, dtype=np.int64))
            count += sections
    faces: list[IntArray] = []
    nxt = (np.arange(sections) + 1) % sections
    for a, b in zip(rings[:-1], rings[1:], strict=True):
        first = np.stack([a, a[nxt], b[nxt]], axis=1)
        second = np.stack([a, b[nxt], b], axis=1)
        faces.append(first[a != a[nxt]])  # a pole ring has no first triangles
        faces.append(second[b != b[nxt]])
    v = np.concatenate(vertices)
    return v, _orient_outward(v, np.concatenate(faces))


def _cone_x(base_x: float, z: float, radius: float, length: float,
            sections: int) -> tuple[FloatArray, IntArray]:  # fmt: skip
    """Closed cone along +x: base disc centred at (base_x, 0, z), apex ``length`` further."""
    v, t = revolve(np.array([0.0, 0.0, length]), np.array([0.0, radius, 0.0]), sections)
    v = np.column_stack([v[:, 2] + base_x, v[:, 1], v[:, 0] + z])  # z axis -> x axis
    return v, _orient_outward(v, t)


def _cylinder_z(x: float, radius: float, length: float,
                sections: int) -> tuple[FloatArray, IntArray]:  # fmt: skip
    """Closed vertical cylinder centred at (x, 0, 0)."""
    h = 0.5 * length
    v, t = revolve(np.array([-h, -h, h, h]), np.array([0.0, radius, radius, 0.0]), sections)
    v[:, 0] += x
    return v, t


def _box(centre: tuple[float, float, float],
         size: tuple[float, float, float]) -> tuple[FloatArray, IntArray]:  # fmt: skip
    """Closed axis-aligned box (8 vertices, 12 triangles)."""
    corners = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)])
    v = corners * np.asarray(size, float) + np.asarray(centre, float)
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))
    t = np.array([tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))], np.int64)
    return v, _orient_outward(v, t)


def jug_mesh(sections: int = 40) -> Mesh:
    """The jug's surface in the jug frame (m): the walled body as a surface of revolution,
    the spout (a cone along +x below JUG_SPOUT_M), the handle (a vertical cylinder at
    JUG_HANDLE_X_M) and its two bars. Every part is a closed, outward-wound triangle mesh."""
    hz = 0.5 * JUG_HEIGHT_M
    body = revolve(
        np.array([0.0, 0.0, JUG_HEIGHT_M, JUG_HEIGHT_M, JUG_BASE_M, JUG_BASE_M]) - hz,
        np.array([0.0, JUG_RADIUS_BOTTOM_M, JUG_RADIUS_TOP_M, JUG_RADIUS_TOP_M - JUG_WALL_M,
                  JUG_RADIUS_BOTTOM_M - JUG_WALL_M, 0.0]),  # fmt: skip
        sections,
    )
    spout = _cone_x(float(JUG_SPOUT_M[0]) - JUG_SPOUT_LENGTH_M,
                    float(JUG_SPOUT_M[2]) - JUG_SPOUT_DROP_M, JUG_SPOUT_RADIUS_M,
                    JUG_SPOUT_LENGTH_M, 16)  # fmt: skip
    handle = _cylinder_z(JUG_HANDLE_X_M, JUG_HANDLE_RADIUS_M, JUG_HANDLE_LENGTH_M, 12)
    bars = [_box((JUG_HANDLE_ARM_X_M, 0.0, z), JUG_HANDLE_ARM_M)
            for z in (JUG_HANDLE_ARM_Z_M, -JUG_HANDLE_ARM_Z_M)]
    vertices: list[FloatArray] = []
    triangles: list[IntArray] = []
    offset = 0
    for v, t in (body, spout, handle, *bars):
        vertices.append(v)
        triangles.append(t + offset)
        offset += len(v)
    return Mesh(vertices_m=np.concatenate(vertices), triangles=np.concatenate(triangles))
