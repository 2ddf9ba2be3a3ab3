"""The logged jug mesh: a closed, outward-wound triangle list whose size is the catalog's."""

from __future__ import annotations

from collections import Counter

import numpy as np

from replay import jug, schema
from replay.log.validate import normalize


def _directed_edges(triangles: np.ndarray) -> Counter[tuple[int, int]]:
    edges: Counter[tuple[int, int]] = Counter()
    for a, b, c in triangles.tolist():
        edges.update(((a, b), (b, c), (c, a)))
    return edges


def test_jug_mesh_is_closed_and_wound_outwards() -> None:
    mesh = jug.jug_mesh()
    v, t = np.asarray(mesh.vertices_m), np.asarray(mesh.triangles)
    assert t.dtype == np.int64 and t.min() >= 0 and t.max() < len(v)
    edges = _directed_edges(t)
    # closed and consistently wound: every edge once in each direction
    assert all(n == 1 and edges[(b, a)] == 1 for (a, b), n in edges.items())
    a, b, c = (v[t[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    assert area.min() > 1e-9  # no degenerate triangle
    volume_ml = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0 * 1e6
    assert 100 < volume_ml < 400  # walls, handle and spout: outward normals give volume > 0
    normalize(schema.GT_JUG_MESH, mesh)  # a valid MESH value


def test_jug_mesh_has_the_catalog_size() -> None:
    v = np.asarray(jug.jug_mesh().vertices_m)
    lo, hi = v.min(axis=0), v.max(axis=0)
    # body: JUG_HEIGHT_M tall about the centroid, the spout's top above the rim
    assert lo[2] == -0.5 * jug.JUG_HEIGHT_M
    spout_top = jug.JUG_SPOUT_M[2] - jug.JUG_SPOUT_DROP_M + jug.JUG_SPOUT_RADIUS_M
    np.testing.assert_allclose(hi[2], spout_top, atol=1e-12)
    assert 0.5 * jug.JUG_HEIGHT_M < hi[2] < 0.5 * jug.JUG_HEIGHT_M + 0.02
    # width across y: the bottom diameter; along x: from the handle's back to the spout tip
    np.testing.assert_allclose([lo[1], hi[1]], [-jug.JUG_RADIUS_BOTTOM_M, jug.JUG_RADIUS_BOTTOM_M],
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(lo[0], jug.JUG_HANDLE_X_M - jug.JUG_HANDLE_RADIUS_M, atol=1e-12)
    np.testing.assert_allclose(hi[0], jug.JUG_SPOUT_M[0], atol=1e-12)
    assert 0.12 < hi[0] - lo[0] < 0.14 and 0.15 < hi[2] - lo[2] < 0.17  # a ~1 L jug, in metres
