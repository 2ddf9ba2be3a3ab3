"""Meshes of the true container shapes (trimesh): solids of revolution of the
profiles in :mod:`replay.container_shape`, for the simulator's bodies and the
synthetic renderer. Lengths in metres; frames as in :mod:`replay.container_shape`.
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import NDArray

from replay.container_shape import ContainerShape, filling_profile, shell_profile

FloatArray = NDArray[np.float64]


def revolve(z_m: FloatArray, r_m: FloatArray, sections: int = 48) -> trimesh.Trimesh:
    """Mesh of revolution about the z axis of a closed (r, z) polyline.

    The polyline must start and end on the axis (r = 0) so the surface is
    closed; consecutive points form rings of ``sections`` vertices.
    """
    z = np.asarray(z_m, float)
    r = np.asarray(r_m, float)
    theta = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    cos, sin = np.cos(theta), np.sin(theta)
    vertices: list[FloatArray] = []
    ring_index: list[NDArray[np.int64]] = []
    count = 0
    for zi, ri in zip(z, r, strict=True):
        if ri <= 1e-9:
            vertices.append(np.array([[0.0, 0.0, zi]]))
            ring_index.append(np.full(sections, count, np.int64))
            count += 1
        else:
            vertices.append(np.stack([ri * cos, ri * sin, np.full(sections, zi)], axis=1))
            ring_index.append(count + np.arange(sections, dtype=np.int64))
            count += sections
    faces: list[list[int]] = []
    for a, b in zip(ring_index[:-1], ring_index[1:], strict=True):
        for j in range(sections):
            j2 = (j + 1) % sections
            if a[j] != a[j2]:
                faces.append([int(a[j]), int(a[j2]), int(b[j2])])
            if b[j] != b[j2]:
                faces.append([int(a[j]), int(b[j2]), int(b[j])])
    mesh = trimesh.Trimesh(np.concatenate(vertices), np.array(faces, np.int64), process=True)
    trimesh.repair.fix_normals(mesh)  # type: ignore[no-untyped-call]  # trimesh: untyped
    return mesh


def container_mesh(
    shape: ContainerShape, sections: int = 48, centred: bool = True
) -> trimesh.Trimesh:
    """Watertight mesh of the container wall (hollow), container frame when ``centred``."""
    z, r = shell_profile(shape)
    mesh = revolve(z, r, sections)
    if centred:
        mesh.apply_translation([0.0, 0.0, -shape.centroid_z_m])
    return mesh


def outer_solid_mesh(
    shape: ContainerShape, sections: int = 48, centred: bool = True
) -> trimesh.Trimesh:
    """Watertight mesh of the outer envelope closed at the rim (no cavity)."""
    z = np.concatenate([[0.0], shape.outer_z_m, [shape.height_m]])
    r = np.concatenate([[0.0], shape.outer_r_m, [0.0]])
    mesh = revolve(z, r, sections)
    if centred:
        mesh.apply_translation([0.0, 0.0, -shape.centroid_z_m])
    return mesh


def filling_mesh(
    shape: ContainerShape, level: float, sections: int = 48, centred: bool = True
) -> trimesh.Trimesh | None:
    """Watertight mesh of the filling at level λ (slightly inside the cavity); None if empty."""
    z, r = filling_profile(shape, level)
    if z.size == 0:
        return None
    r = np.maximum(r * 0.985 - 0.0003, 0.0)
    z = np.concatenate([[z[0]], z, [z[-1]]])
    r = np.concatenate([[0.0], r, [0.0]])
    mesh = revolve(z, r, sections)
    if centred:
        mesh.apply_translation([0.0, 0.0, -shape.centroid_z_m])
    return mesh
