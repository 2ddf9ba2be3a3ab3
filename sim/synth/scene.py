"""The PyBullet scene of a synthetic recording: bodies built once, re-posed per frame.

Bodies are visual-only (no physics is stepped): a textured table, floor and
back wall, a seated person (torso, head, arms), the container (true shape
from :mod:`replay.container_shape`), one filling body per displayed level
(parked out of sight when not shown), the jug, the pour stream and the two
hands (:class:`sim.hand_body.HandBody`, the simulator's hand model).

Meshes are written as OBJ files (with texture coordinates for the fillings)
into a per-process cache folder.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import trimesh
from numpy.typing import NDArray

from replay import jug as jug_spec
from replay.container_shape import ContainerShape, filling_profile
from sim.container_mesh import container_mesh, revolve
from sim.hand_body import HandBody
from sim.person_body import (
    FOREARM_M,
    FOREARM_RADIUS_M,
    HEAD_CENTRE_M,
    HEAD_RADIUS_M,
    TORSO_CENTRE_M,
    TORSO_HALF_M,
    UPPER_ARM_M,
    UPPER_ARM_RADIUS_M,
    arm_points,
    segment_pose,
)
from sim.synth import looks
from sim.synth.motion import Motion

FloatArray = NDArray[np.float64]
PARK = (0.0, 0.0, -50.0)  # far below the floor: out of every view
N_LEVEL_MESHES = 10
TABLE_HALF_M = (0.75, 0.48, 0.02)
TABLE_CENTRE_XY_M = (0.0, -0.05)
STREAM_LENGTH_M = 0.055


def write_obj_uv(path: Path, z_m: FloatArray, r_m: FloatArray, sections: int = 40) -> Path:
    """OBJ of a closed surface of revolution with cylindrical texture coordinates.

    The (z, r) polyline should start and end on the axis; the texture seam gets
    duplicated vertices so it does not smear.
    """
    z = np.asarray(z_m, float)
    r = np.asarray(r_m, float)
    theta = np.linspace(0.0, 2 * np.pi, sections + 1)
    span = max(float(z.max() - z.min()), 1e-6)
    lines = []
    vt = []
    for zi, ri in zip(z, r, strict=True):
        for j, th in enumerate(theta):
            lines.append(f"v {ri * np.cos(th):.6f} {ri * np.sin(th):.6f} {zi:.6f}")
            vt.append(f"vt {j / sections:.5f} {(zi - z.min()) / span * 0.6 + ri * 4:.5f}")
    faces = []
    cols = sections + 1
    for i in range(len(z) - 1):
        for j in range(sections):
            a, b = i * cols + j + 1, i * cols + j + 2
            c, d = (i + 1) * cols + j + 1, (i + 1) * cols + j + 2
            faces.append(f"f {a}/{a} {b}/{b} {d}/{d}")
            faces.append(f"f {a}/{a} {d}/{d} {c}/{c}")
    path.write_text("\n".join(lines + vt + faces) + "\n")
    return path


def jug_mesh() -> trimesh.Trimesh:
    """The jug in its frame (origin at the centroid, spout at +x, handle at -x), from the
    catalog numbers of :mod:`replay.jug` (whose ``jug_mesh`` is the logged twin of this one)."""
    js = jug_spec
    h, rb, rt, wall, base = (js.JUG_HEIGHT_M, js.JUG_RADIUS_BOTTOM_M, js.JUG_RADIUS_TOP_M,
                             js.JUG_WALL_M, js.JUG_BASE_M)  # fmt: skip
    z = np.array([0.0, 0.0, h, h, base, base]) - 0.5 * h
    r = np.array([0.0, rb, rt, rt - wall, rb - wall, 0.0])
    body = revolve(z, r, 40)
    spout = trimesh.creation.cone(radius=js.JUG_SPOUT_RADIUS_M, height=js.JUG_SPOUT_LENGTH_M,
                                  sections=16)  # fmt: skip
    spout.apply_transform(
        trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])  # type: ignore[no-untyped-call]
        @ trimesh.transformations.translation_matrix([0, 0, 0])  # type: ignore[no-untyped-call]
    )
    spout.apply_translation([js.JUG_SPOUT_M[0] - js.JUG_SPOUT_LENGTH_M, 0.0,
                             js.JUG_SPOUT_M[2] - js.JUG_SPOUT_DROP_M])  # fmt: skip
    handle = trimesh.creation.cylinder(radius=js.JUG_HANDLE_RADIUS_M,
                                       height=js.JUG_HANDLE_LENGTH_M, sections=12)  # fmt: skip
    handle.apply_translation([js.JUG_HANDLE_X_M, 0.0, 0.0])
    top = trimesh.creation.box(list(js.JUG_HANDLE_ARM_M))
    top.apply_translation([js.JUG_HANDLE_ARM_X_M, 0.0, js.JUG_HANDLE_ARM_Z_M])
    bottom = top.copy()
    bottom.apply_translation([0.0, 0.0, -2 * js.JUG_HANDLE_ARM_Z_M])
    jug = trimesh.util.concatenate([body, spout, handle, top, bottom])
    assert isinstance(jug, trimesh.Trimesh)  # meshes concatenate to a mesh
    return jug


@dataclasses.dataclass
class SceneBodies:
    """Body ids of a built scene and what is needed to re-pose it."""

    client: int
    container: int
    fillings: list[int]  # one per displayed level, ascending
    filling_levels: FloatArray
    water: bool
    jug: int
    stream: int
    hands: tuple[HandBody, HandBody]  # left, right
    forearms: tuple[int, int]
    upper_arms: tuple[int, int]
    transparent: bool
    look: looks.ContainerLook
    static_client: int  # the client holding the static set (== client: one-pass rendering)

    @property
    def hand_ids(self) -> set[int]:
        """Every body of both hands."""
        return {b for h in self.hands for b in h.body_ids}

    @property
    def moving_ids(self) -> list[int]:
        """Every body re-posed per frame (everything but the static set)."""
        fills = [b for b in self.fillings if b >= 0]
        return [self.container, *fills, self.jug, self.stream, *sorted(self.hand_ids),
                *self.forearms, *self.upper_arms]  # fmt: skip


def _mesh_body(
    client: int, path: Path, rgba: tuple[float, ...], pos: tuple[float, ...] = PARK
) -> int:
    vis = p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=list(rgba),
                              specularColor=[0.4, 0.4, 0.4], physicsClientId=client)  # fmt: skip
    return int(p.createMultiBody(0.0, -1, vis, list(pos), physicsClientId=client))


def _box(client: int, half: tuple[float, float, float], pos: tuple[float, float, float],
         rgba: tuple[float, ...]) -> int:  # fmt: skip
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba),
                              physicsClientId=client)  # fmt: skip
    return int(p.createMultiBody(0.0, -1, vis, list(pos), physicsClientId=client))


def _capsule(client: int, radius: float, length: float, rgba: tuple[float, ...]) -> int:
    vis = p.createVisualShape(p.GEOM_CAPSULE, radius=radius, length=length,
                              rgbaColor=list(rgba), physicsClientId=client)  # fmt: skip
    return int(p.createMultiBody(0.0, -1, vis, list(PARK), physicsClientId=client))


def _texture(client: int, image: looks.UInt8Image, cache: Path, name: str) -> int:
    path = looks.write_texture(image, cache / f"{name}.png")
    return int(p.loadTexture(str(path), physicsClientId=client))


def _static_set(
    client: int, background: int, rng: np.random.Generator, cache: Path
) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
    """Table, legs, floor, walls and the person's torso and head; returns (shirt, skin)."""
    tx, ty = TABLE_CENTRE_XY_M
    table = _box(client, TABLE_HALF_M, (tx, ty, -TABLE_HALF_M[2]), (1, 1, 1, 1))
    p.changeVisualShape(table, -1, textureUniqueId=_texture(
        client, looks.wood(variant=background), cache, f"wood{background}"),
        physicsClientId=client)  # fmt: skip
    for sx in (-1, 1):
        for sy in (-1, 1):
            _box(client, (0.025, 0.025, 0.3),
                 (tx + sx * (TABLE_HALF_M[0] - 0.05), ty + sy * (TABLE_HALF_M[1] - 0.05), -0.34),
                 (0.25, 0.2, 0.16, 1))  # fmt: skip
    floor = (0.42, 0.42, 0.45, 1)
    _box(client, (1.6, 0.06, 0.01), (0.0, 0.49, -0.635), floor)
    for sx in (-1, 1):
        _box(client, (0.42, 0.95, 0.01), (sx * 1.18, -0.40, -0.635), floor)
    wall_rgba = looks.WALL_RGBA[background % 2]
    _box(client, (1.6, 0.01, 0.85), (0.0, -1.35, 0.50), wall_rgba)
    for sx in (-1, 1):  # side walls: the views look diagonally across the room
        _box(client, (0.01, 0.95, 0.85), (sx * 1.6, -0.40, 0.50), wall_rgba)
    shirt = looks.SHIRT_RGBA[int(rng.integers(len(looks.SHIRT_RGBA)))]
    skin = looks.SKIN_RGBA[int(rng.integers(len(looks.SKIN_RGBA)))]
    _box(client, TORSO_HALF_M, TORSO_CENTRE_M, shirt)
    head = p.createVisualShape(p.GEOM_SPHERE, radius=HEAD_RADIUS_M, rgbaColor=list(skin),
                               physicsClientId=client)  # fmt: skip
    p.createMultiBody(0.0, -1, head, list(HEAD_CENTRE_M), physicsClientId=client)
    return shirt, skin


def build_render_scene(
    client: int,
    shape: ContainerShape,
    motion: Motion,
    background: int,
    rng: np.random.Generator,
    cache: Path | None = None,
    static_client: int | None = None,
) -> SceneBodies:
    """Create the bodies of a recording in ``client`` (posed at frame 0).

    With ``static_client`` the static set (table, floor, walls, the person's
    torso and head) goes there instead: it never moves, so it is rendered once
    per view (:func:`sim.synth.render.render_background`) and each frame renders
    only the moving bodies over it (TinyRenderer's cost grows with the pixels it
    covers). Without it everything is in ``client`` and each render draws it all
    (any camera, e.g. random crops for training).
    """
    cache = Path(tempfile.mkdtemp(prefix="synth-")) if cache is None else cache
    cache.mkdir(parents=True, exist_ok=True)
    prm = motion.params
    cid = shape.container_id
    static_client = client if static_client is None else static_client
    shirt, skin = _static_set(static_client, background, rng, cache)
    forearms = (_capsule(client, FOREARM_RADIUS_M, FOREARM_M, shirt),
                _capsule(client, FOREARM_RADIUS_M, FOREARM_M, shirt))  # fmt: skip
    uppers = (_capsule(client, UPPER_ARM_RADIUS_M, UPPER_ARM_M, shirt),
              _capsule(client, UPPER_ARM_RADIUS_M, UPPER_ARM_M, shirt))  # fmt: skip

    # container and fillings
    look = looks.CONTAINER_LOOKS[cid]
    cont_path = cache / f"{cid}_container.obj"
    container_mesh(render_shape(shape), sections=40, centred=True).export(cont_path)
    container = _mesh_body(client, cont_path, look.rgba)
    fillings: list[int] = []
    levels = np.zeros(0)
    if prm.filling != "none" and prm.level > 0:
        levels = prm.level * np.arange(1, N_LEVEL_MESHES + 1) / N_LEVEL_MESHES
        tex = _texture(client, looks.filling_texture(prm.filling), cache, prm.filling)
        for i, lv in enumerate(levels):
            z, r = filling_profile(shape, float(lv))
            if z.size == 0:
                fillings.append(-1)
                continue
            keep = np.unique(np.linspace(0, z.size - 1, 14).round().astype(int))
            z, r = z[keep], r[keep]
            r = np.maximum(r * 0.985 - 0.0003, 0.0)
            z = np.concatenate([[z[0]], z, [z[-1]]]) - shape.centroid_z_m
            r = np.concatenate([[0.0], r, [0.0]])
            path = write_obj_uv(cache / f"{cid}_{prm.filling}_{i}.obj", z, r, sections=28)
            body = _mesh_body(client, path, looks.FILLING_RGBA[prm.filling])
            p.changeVisualShape(body, -1, textureUniqueId=tex, physicsClientId=client)
            fillings.append(body)
    # jug and stream
    jug_path = cache / "jug.obj"
    jug_mesh().export(jug_path)
    jug = _mesh_body(client, jug_path, looks.JUG_RGBA)
    stream_r = {"pasta": 0.009, "rice": 0.006, "water": 0.005}.get(prm.filling, 0.005)
    stream_vis = p.createVisualShape(
        p.GEOM_CYLINDER, radius=stream_r, length=STREAM_LENGTH_M,
        rgbaColor=list(looks.STREAM_RGBA.get(prm.filling, (1, 1, 1, 1))), physicsClientId=client,
    )  # fmt: skip
    stream = int(p.createMultiBody(0.0, -1, stream_vis, list(PARK), physicsClientId=client))
    # hands
    hands = tuple(HandBody.build(client, motion.hands_m[0, i], rgba=skin) for i in range(2))
    bodies = SceneBodies(
        client, container, fillings, levels, prm.filling == "water", jug, stream,
        (hands[0], hands[1]), forearms, uppers, look.transparent, look, static_client,
    )  # fmt: skip
    pose_scene(bodies, motion, 0)
    return bodies


def render_shape(shape: ContainerShape, n: int = 36) -> ContainerShape:
    """The same shape with profiles resampled to ``n`` points each (fewer triangles to draw);
    the wall and the bowl are kept where they bend (arc-length resampling)."""

    def resample(z: FloatArray, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        if z.size <= n:
            return z, r
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(z), np.diff(r)))])
        s = np.linspace(0.0, arc[-1], n)
        return np.interp(s, arc, z), np.interp(s, arc, r)

    oz, orr = resample(shape.outer_z_m, shape.outer_r_m)
    iz, ir = resample(shape.inner_z_m, shape.inner_r_m)
    return dataclasses.replace(shape, outer_z_m=oz, outer_r_m=orr, inner_z_m=iz, inner_r_m=ir)


def pose_scene(bodies: SceneBodies, motion: Motion, frame: int) -> None:
    """Re-pose every moving body to ``frame``."""
    c = bodies.client
    cp = motion.container_pose[frame]
    p.resetBasePositionAndOrientation(bodies.container, cp[:3].tolist(), cp[3:].tolist(),
                                      physicsClientId=c)  # fmt: skip
    shown = -1
    if bodies.fillings:
        lv = float(motion.level[frame])
        idx = int(np.searchsorted(bodies.filling_levels, lv + 1e-9)) - 1
        shown = bodies.fillings[idx] if idx >= 0 else -1
    for body in bodies.fillings:
        if body < 0:
            continue
        pos = cp[:3].tolist() if body == shown else list(PARK)
        p.resetBasePositionAndOrientation(body, pos, cp[3:].tolist(), physicsClientId=c)
    jp = motion.jug_pose[frame]
    p.resetBasePositionAndOrientation(bodies.jug, jp[:3].tolist(), jp[3:].tolist(),
                                      physicsClientId=c)  # fmt: skip
    st = motion.stream_m[frame]
    if np.all(np.isfinite(st)):
        # fixed-length cylinder hanging from the spout (the spout stays 4.5 cm above the rim)
        down = np.array([0.0, 0.0, -STREAM_LENGTH_M])
        pos, q = segment_pose(st[0] + down, st[0])
        p.resetBasePositionAndOrientation(bodies.stream, pos, q, physicsClientId=c)
    else:
        p.resetBasePositionAndOrientation(bodies.stream, list(PARK), [0, 0, 0, 1],
                                          physicsClientId=c)  # fmt: skip
    for i, side in enumerate(("left", "right")):
        kp = motion.hands_m[frame, i]
        bodies.hands[i].pose(kp)
        wrist, elbow, shoulder = arm_points(side, kp)
        pos, q = segment_pose(wrist, elbow)
        p.resetBasePositionAndOrientation(bodies.forearms[i], pos, q, physicsClientId=c)
        pos, q = segment_pose(shoulder, elbow)
        p.resetBasePositionAndOrientation(bodies.upper_arms[i], pos, q, physicsClientId=c)


def hide(bodies: SceneBodies, ids: list[int]) -> list[tuple[list[float], list[float]]]:
    """Park bodies out of sight; returns their poses for :func:`restore`."""
    saved = []
    for b in ids:
        pos, q = p.getBasePositionAndOrientation(b, physicsClientId=bodies.client)
        saved.append((list(pos), list(q)))
        p.resetBasePositionAndOrientation(b, list(PARK), [0, 0, 0, 1],
                                          physicsClientId=bodies.client)  # fmt: skip
    return saved


def restore(
    bodies: SceneBodies, ids: list[int], saved: list[tuple[list[float], list[float]]]
) -> None:
    """Put bodies parked by :func:`hide` back."""
    for b, (pos, q) in zip(ids, saved, strict=True):
        p.resetBasePositionAndOrientation(b, pos, q, physicsClientId=bodies.client)
