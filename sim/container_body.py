"""The simulated container: LoDE point cloud → watertight mesh → convex parts → PyBullet body.

* :func:`profile_from_points` — the rotationally symmetric profile (z, r) of
  a LoDE cloud (circumferences at different heights, container frame).
* :func:`mesh_from_points` — a watertight solid of revolution of that profile.
* :func:`convex_parts` — one convex hull when the mesh is (nearly) convex,
  else a CoACD decomposition (stemmed glasses), cached on disk by content
  hash so a shape is decomposed once.
* :func:`create_container_body` — a PyBullet body of those parts with the
  TRUE mass (container + filling) and the mesh's real inertia (uniform
  density), centre of mass at the mesh's.

>>> import numpy as np
>>> z = np.repeat(np.linspace(-0.06, 0.06, 9), 12)
>>> a = np.tile(np.linspace(0, 2 * np.pi, 12, endpoint=False), 9)
>>> pts = np.stack([0.04 * np.cos(a), 0.04 * np.sin(a), z], axis=1)
>>> m = mesh_from_points(pts)
>>> bool(m.is_watertight), round(m.volume * 1e6)  # mL, a 4 cm × 12 cm cylinder
(True, 596)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

from replay.dataset import atomic_write_bytes
from replay.errors import InputError
from sim.portable_linalg import matmul

FloatArray = NDArray[np.float64]

CONCAVITY_RATIO = 1.15
"""Hull volume / mesh volume above which a mesh is decomposed with CoACD. Real LoDE clouds
of the CCM cups C1–C4 (``shared/corsmal``) give 1.06–1.13 (a jagged but convex profile),
the stemmed glasses C5/C6 1.27/1.43 (synthetic C5/C6/C8: 1.40/2.51/3.29)."""
COACD_THRESHOLD = 0.05
SPINNING_FRICTION_M = 0.02
"""Torsional friction of the container surface (a soft pad contact patch, m)."""
COLLISION_MARGIN_M = 0.001
"""PyBullet's margin around a convex mesh shape: contacts and rays meet the hull this far
out (measured: a 40 mm-radius prism is hit at 41 mm). The body is that much wider."""
DEFAULT_CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "handover"


@dataclasses.dataclass(frozen=True)
class ConvexParts:
    """Convex pieces of a container mesh (container frame, m) plus the mesh they came from."""

    parts: tuple[tuple[FloatArray, NDArray[np.int64]], ...]  # (vertices, faces) per hull
    mesh: trimesh.Trimesh
    decomposed: bool  # True when CoACD was used
    files: tuple[Path, ...] = ()  # one Wavefront .obj per hull (compound bodies need files)


def profile_from_points(points_m: FloatArray, max_slices: int = 48) -> FloatArray:
    """Rows (z_m, radius_m) of the cloud's profile, z increasing, container frame.

    Points are grouped into at most ``max_slices`` height slices; a slice's
    radius is the largest horizontal distance from the axis (the mean x, y of
    the cloud). InputError-free: returns (0, 2) for an empty cloud.
    """
    q = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    q = q[np.all(np.isfinite(q), axis=1)]
    if q.shape[0] < 3:
        return np.zeros((0, 2))
    axis = q[:, :2].mean(axis=0)
    radius = np.linalg.norm(q[:, :2] - axis, axis=1)
    z = q[:, 2]
    levels = np.unique(np.round(z, 4))
    if levels.size > max_slices:
        edges = np.linspace(z.min(), z.max(), max_slices + 1)
        idx = np.clip(np.searchsorted(edges, z, side="right") - 1, 0, max_slices - 1)
    else:
        idx = np.searchsorted(levels, np.round(z, 4))
    rows = []
    for k in np.unique(idx):
        sel = idx == k
        rows.append((float(z[sel].mean()), float(radius[sel].max())))
    return np.asarray(rows, dtype=np.float64)


def mesh_from_profile(profile_m: FloatArray, sections: int = 24) -> trimesh.Trimesh:
    """Watertight solid of revolution of a (z, r) profile, closed at both ends."""
    prof = np.asarray(profile_m, dtype=np.float64)
    z = np.concatenate([[prof[0, 0]], prof[:, 0], [prof[-1, 0]]])
    r = np.concatenate([[0.0], np.maximum(prof[:, 1], 1e-4), [0.0]])
    theta = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    rings = [np.stack([ri * np.cos(theta), ri * np.sin(theta), np.full(sections, zi)], 1)
             for zi, ri in zip(z[1:-1], r[1:-1], strict=True)]  # fmt: skip
    verts = np.concatenate([[[0.0, 0.0, z[0]]], *rings, [[0.0, 0.0, z[-1]]]])
    n_rings = len(rings)
    faces = []
    for j in range(sections):
        j2 = (j + 1) % sections
        faces.append([0, 1 + j2, 1 + j])  # bottom cap
        top = 1 + (n_rings - 1) * sections
        faces.append([len(verts) - 1, top + j, top + j2])
        for k in range(n_rings - 1):
            a, b = 1 + k * sections, 1 + (k + 1) * sections
            faces.append([a + j, a + j2, b + j2])
            faces.append([a + j, b + j2, b + j])
    mesh = trimesh.Trimesh(verts, np.asarray(faces, np.int64), process=True)
    trimesh.repair.fix_normals(mesh)  # type: ignore[no-untyped-call]  # trimesh: untyped
    return mesh


def mesh_from_points(points_m: FloatArray, sections: int = 24) -> trimesh.Trimesh:
    """Watertight mesh (container frame, m) of a LoDE cloud; InputError when it is unusable."""
    prof = profile_from_points(points_m)
    if prof.shape[0] < 2 or np.ptp(prof[:, 0]) < 1e-3 or prof[:, 1].max() < 1e-3:
        raise InputError(
            "estimates.shape_points_m: empty or degenerate container shape; "
            "re-run perception or give a shape"
        )
    return mesh_from_profile(prof, sections)


def _cache_key(mesh: trimesh.Trimesh) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(mesh.vertices, 7)).tobytes())
    h.update(np.ascontiguousarray(mesh.faces.astype(np.int64)).tobytes())
    h.update(f"coacd-{COACD_THRESHOLD}".encode())
    return h.hexdigest()[:24]


def convex_parts(mesh: trimesh.Trimesh, cache_dir: Path | None = None) -> ConvexParts:
    """Convex pieces of ``mesh``: its hull when nearly convex, else CoACD (cached by hash)."""
    hull = mesh.convex_hull
    if hull.volume <= CONCAVITY_RATIO * max(mesh.volume, 1e-12):
        part = (np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int64))
        return ConvexParts((part,), mesh, False)
    folder = Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE_DIR
    path = folder / "coacd" / f"{_cache_key(mesh)}.npz"
    if path.exists():
        with np.load(path) as data:
            n = int(data["n"])
            parts = tuple(
                (np.array(data[f"v{i}"], np.float64), np.array(data[f"f{i}"], np.int64))
                for i in range(n)
            )
        return ConvexParts(parts, mesh, True, _hull_files(path, parts))
    import coacd  # heavy, only when needed

    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=COACD_THRESHOLD,
        max_convex_hull=16,
        seed=0,
    )
    parts = tuple((np.asarray(v, np.float64), np.asarray(f, np.int64)) for v, f in result)
    import io

    buf = io.BytesIO()
    arrays: dict[str, NDArray[np.float64] | NDArray[np.int64]] = {
        f"v{i}": v for i, (v, _) in enumerate(parts)}
    arrays.update({f"f{i}": f for i, (_, f) in enumerate(parts)})
    # numpy's stub lets **kwds fill allow_pickle (bool); these are all arrays
    np.savez_compressed(buf, n=np.array(len(parts)), **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(path, buf.getvalue())
    info = {"parts": len(parts), "faces": len(mesh.faces)}
    atomic_write_bytes(path.with_suffix(".json"), json.dumps(info).encode())
    return ConvexParts(parts, mesh, True, _hull_files(path, parts))


def _hull_files(
    path: Path, parts: tuple[tuple[FloatArray, NDArray[np.int64]], ...]
) -> tuple[Path, ...]:
    files = []
    for i, (v, f) in enumerate(parts):
        obj = path.with_name(f"{path.stem}_{i}.obj")
        if not obj.exists():
            lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
            lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
            atomic_write_bytes(obj, ("\n".join(lines) + "\n").encode())
        files.append(obj)
    return tuple(files)


def _slab_radii(
    vertices: FloatArray, edges: NDArray[np.int64], z_lo: FloatArray, z_hi: FloatArray
) -> FloatArray:
    """Per slab ``z_lo[k] <= z <= z_hi[k]``: the largest distance from the z axis of a convex
    polytope (its vertices and edges) within it, m (NaN when the slab misses it). A slab's
    section is the convex polytope of the vertices inside and the edges' crossings of both
    planes; the (convex) distance from the axis is largest at one of those points."""
    vz, vr = vertices[:, 2], np.hypot(vertices[:, 0], vertices[:, 1])
    inside = (vz[None, :] >= z_lo[:, None]) & (vz[None, :] <= z_hi[:, None])
    best = np.where(inside, vr[None, :], -np.inf).max(axis=1)
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    dz = b[:, 2] - a[:, 2]
    for plane in (z_lo, z_hi):
        da = a[None, :, 2] - plane[:, None]
        cross = da * (b[None, :, 2] - plane[:, None]) < 0
        s = np.where(cross, -da / np.where(dz == 0, 1.0, dz)[None, :], 0.0)
        x = a[None, :, 0] + s * (b[None, :, 0] - a[None, :, 0])
        y = a[None, :, 1] + s * (b[None, :, 1] - a[None, :, 1])
        best = np.maximum(best, np.where(cross, np.hypot(x, y), -np.inf).max(axis=1))
    return np.where(np.isfinite(best), best, np.nan)


def band_radius_profile(parts: ConvexParts, band_m: float, step_m: float = 0.001) -> FloatArray:
    """Rows (z_m, radius_m), z increasing, container frame: for pads ``band_m`` tall centred
    at height z, the largest distance from the container's axis of the simulated body within
    the pads' height (every convex part, plus :data:`COLLISION_MARGIN_M`).

    This is what a parallel gripper closing at z meets and must open beyond to let go —
    wider than the estimated width profile at z alone where the container widens within the
    pads' height, and where the convex parts fill the profile's concavities.

    >>> import numpy as np
    >>> z = np.repeat([-0.05, 0.05], 12)
    >>> a = np.tile(np.linspace(0, 2 * np.pi, 12, endpoint=False), 2)
    >>> r = np.where(z < 0, 0.03, 0.04)   # a cone from 3 cm to 4 cm radius
    >>> pts = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
    >>> prof = band_radius_profile(convex_parts(mesh_from_points(pts)), band_m=0.02)
    >>> round(float(np.interp(0.0, prof[:, 0], prof[:, 1])), 4)   # r(+1 cm) + margin
    0.037
    """
    hulls = []
    for v, f in parts.parts:
        faces = np.asarray(f, dtype=np.int64)
        e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        hulls.append((np.asarray(v, dtype=np.float64), np.unique(np.sort(e, axis=1), axis=0)))
    z_all = np.concatenate([h[0][:, 2] for h in hulls])
    z = np.arange(float(z_all.min()), float(z_all.max()) + step_m / 2, step_m, dtype=np.float64)
    # the margin is a sphere swept over the hull: it reaches this far above and below, too
    half = band_m / 2 + COLLISION_MARGIN_M
    lo, hi = np.asarray(z - half, np.float64), np.asarray(z + half, np.float64)
    radii = np.stack([_slab_radii(v, e, lo, hi) for v, e in hulls])
    keep = np.isfinite(radii).any(axis=0)
    r = np.nanmax(np.where(np.isfinite(radii), radii, -np.inf), axis=0)
    return np.stack([z[keep], r[keep] + COLLISION_MARGIN_M], axis=1)


def mass_properties(mesh: trimesh.Trimesh, mass_kg: float) -> tuple[FloatArray, FloatArray]:
    """Centre of mass (3,) m and principal-axis-aligned inertia diagonal (3,) kg·m² of the
    solid ``mesh`` with uniform density and total ``mass_kg`` (container frame)."""
    m = mesh.copy()
    m.density = mass_kg / max(m.volume, 1e-12)
    inertia = np.asarray(m.moment_inertia, dtype=np.float64)
    return np.asarray(m.center_mass, dtype=np.float64), np.diag(inertia).copy()


@dataclasses.dataclass(frozen=True)
class ContainerBody:
    """A container body in PyBullet. Its base frame is the centre of mass, ``com_m`` in the
    container frame (centroid); :meth:`com_pose` / :meth:`centroid_pose` convert."""

    client: int
    body_id: int
    com_m: FloatArray

    def com_position(self, centroid_m: FloatArray, orientation_xyzw: FloatArray) -> FloatArray:
        """World position of the centre of mass for a container pose (centroid, quaternion)."""
        return np.asarray(centroid_m, np.float64) + matmul(_rot(orientation_xyzw), self.com_m)

    def centroid_pose(self) -> tuple[FloatArray, FloatArray]:
        """Current container pose: centroid (3,) m and quaternion xyzw (4,)."""
        import pybullet as p

        pos, q = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        qa = np.asarray(q, np.float64)
        return np.asarray(pos, np.float64) - matmul(_rot(qa), self.com_m), qa


def _rot(q: FloatArray) -> FloatArray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def create_container_body(
    client: int,
    parts: ConvexParts,
    mass_kg: float,
    position_m: FloatArray,
    orientation_xyzw: FloatArray,
    friction: float = 1.0,
    rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.2, 1.0),
) -> ContainerBody:
    """A dynamic PyBullet body of the convex ``parts`` with the given true mass and the
    mesh's inertia; its base frame is the container frame (centroid), placed at the pose."""
    import pybullet as p

    com, inertia = mass_properties(parts.mesh, mass_kg)
    mesh = parts.mesh
    vis = p.createVisualShape(
        p.GEOM_MESH,
        vertices=(np.asarray(mesh.vertices) - com).tolist(),
        indices=np.asarray(mesh.faces).ravel().tolist(),
        rgbaColor=rgba,
        physicsClientId=client,
    )
    if not parts.files:
        verts = parts.parts[0][0] - com
        col = p.createCollisionShape(p.GEOM_MESH, vertices=verts.tolist(), physicsClientId=client)
    else:
        n = len(parts.files)
        col = p.createCollisionShapeArray(
            [p.GEOM_MESH] * n,
            fileNames=[str(f) for f in parts.files],
            meshScales=[[1.0, 1.0, 1.0]] * n,
            collisionFramePositions=[(-com).tolist()] * n,
            physicsClientId=client,
        )
    # Base frame = centre of mass; we keep the container-frame offset for pose I/O.
    pos = np.asarray(position_m, np.float64)
    rot = _rot(np.asarray(orientation_xyzw, np.float64))
    body = p.createMultiBody(
        mass_kg, col, vis, (pos + matmul(rot, com)).tolist(), list(orientation_xyzw),
        physicsClientId=client,
    )  # fmt: skip
    p.changeDynamics(
        body, -1, localInertiaDiagonal=inertia.tolist(), lateralFriction=friction,
        spinningFriction=SPINNING_FRICTION_M, rollingFriction=0.0,
        physicsClientId=client,
    )  # fmt: skip
    return ContainerBody(client, body, com)
