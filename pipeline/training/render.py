"""A small PyBullet (TinyRenderer, CPU) scene of one container with its filling.

Our own quick renderer of training crops and test clips, independent of the
full recording generator in ``sim/synth``: a table, one container of
``replay.containers.CONTAINERS`` as a shape of revolution (the true
profiles of :mod:`replay.container_shape`), its
filling (pasta, rice or water up to 50 % / 90 % of the height, each with its
own texture from :mod:`sim.synth.looks`), a jug, a torso and fingers as
distractors, seen from the synthetic recordings' two CCM-like cameras.
Transparent containers are composited: the scene is rendered once without
the container wall (the filling and background show) and once with it, and
blended with the wall's opacity (edges more opaque) inside the wall's mask;
water is blended with what is behind it the same way.

>>> import numpy as np
>>> with MiniScene(seed=0) as scene:                            # doctest: +SKIP
...     img, seg = scene.render(SceneParams("C3", "water", 0.5), np.random.default_rng(0))
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from types import TracebackType
from typing import cast

import cv2
import numpy as np

# isort: off
import sim  # noqa: F401 - imported first: its hook silences pybullet's build-time banner
import pybullet as pb
# isort: on
from numpy.typing import NDArray

from replay.container_shape import container_shape, filling_profile
from replay.containers import CONTAINERS
from sim.container_mesh import revolve
from sim.synth import cameras, looks

FILLINGS: tuple[str, ...] = ("pasta", "rice", "water")

SEG_BACKGROUND, SEG_CONTAINER, SEG_JUG = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class SceneParams:
    """What to render: container id, filling type (``none``/pasta/rice/water) and level."""

    container_id: str
    filling_type: str
    level: float


def profile_m(container_id: str) -> NDArray[np.float64]:
    """Outer profile (n, 2) rows (radius_m, z_m) from the base (z = 0) to the rim,
    from the true shapes of :mod:`replay.container_shape`."""
    shape = container_shape(container_id)
    return np.stack([shape.outer_r_m, shape.outer_z_m], axis=1)


def filling_profile_m(container_id: str, level: float) -> NDArray[np.float64]:
    """Profile (radius_m, z_m) of the content at ``level`` (empty array when none)."""
    z, r = filling_profile(container_shape(container_id), level)
    return np.stack([np.maximum(r * 0.985 - 0.0003, 0.0), z], axis=1)


def _revolve(prof: NDArray[np.float64], path: Path) -> Path:
    mesh = revolve(np.concatenate([[prof[0, 1]], prof[:, 1], [prof[-1, 1]]]),
                   np.concatenate([[0.0], prof[:, 0], [0.0]]), sections=32)
    mesh.export(path)
    return path


class MiniScene:
    """A PyBullet DIRECT client with the static parts; use as a context manager.

    The world is the board frame of the synthetic recordings (table top at
    z = 0, person at -y, cameras at +y, :mod:`sim.synth.cameras`); colours and
    textures are those of :mod:`sim.synth.looks`.
    """

    def __init__(self, seed: int = 0) -> None:
        self.client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="handover_mini_")
        self._bodies: list[int] = []
        self._shapes: dict[str, int] = {}
        c = self.client
        tmp = Path(self._tmp.name)
        self._textures = {
            name: pb.loadTexture(str(looks.write_texture(img, tmp / f"{name}.png")),
                                 physicsClientId=c)
            for name, img in (("wood0", looks.wood(variant=0)), ("wood1", looks.wood(variant=1)),
                              ("wall0", looks.wall(variant=0)), ("wall1", looks.wall(variant=1)),
                              *((f, looks.filling_texture(f)) for f in FILLINGS))
        }
        table = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.6, 0.4, 0.02],
                                     physicsClientId=c)
        self.table = pb.createMultiBody(0, baseVisualShapeIndex=table,
                                        basePosition=[0, -0.05, -0.02], physicsClientId=c)
        wall = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[3, 0.01, 1.5], physicsClientId=c)
        self.wall = pb.createMultiBody(0, baseVisualShapeIndex=wall,
                                       basePosition=[0, -1.3, 0.5], physicsClientId=c)
        torso = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.2, 0.1, 0.3], physicsClientId=c)
        self.torso = pb.createMultiBody(0, baseVisualShapeIndex=torso,
                                        basePosition=[0, -0.55, 0.35], physicsClientId=c)
        finger = pb.createVisualShape(pb.GEOM_CAPSULE, radius=0.009, length=0.07,
                                      physicsClientId=c)
        self._finger_shape = finger

    def __enter__(self) -> MiniScene:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect and remove the temporary meshes."""
        if self.client >= 0:
            pb.disconnect(self.client)
            self.client = -1
        self._tmp.cleanup()

    def _mesh_body(self, prof: NDArray[np.float64], name: str, rgba: tuple[float, ...],
                   pos: NDArray[np.float64], texture: int | None = None) -> int:
        """A static body of a mesh of revolution; the visual shape is created once per
        ``name`` (PyBullet caches meshes by file name, so names must be unique per shape)."""
        vis = self._shapes.get(name)
        if vis is None:
            path = _revolve(prof, Path(self._tmp.name) / f"{name}.obj")
            vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(path),
                                       physicsClientId=self.client)
            self._shapes[name] = vis
        body = pb.createMultiBody(0, baseVisualShapeIndex=vis, basePosition=list(pos),
                                  physicsClientId=self.client)
        pb.changeVisualShape(body, -1, rgbaColor=list(rgba), physicsClientId=self.client)
        if texture is not None:
            pb.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=self.client)
        self._bodies.append(body)
        return int(body)  # pybullet is untyped: its body ids are ints

    def _clear(self) -> None:
        for b in self._bodies:
            pb.removeBody(b, physicsClientId=self.client)
        self._bodies = []

    def _shot(self, view: list[float], proj: list[float], w: int, h: int,
              light: list[float]) -> tuple[NDArray[np.uint8], NDArray[np.int32]]:
        _, _, rgba, _, seg = pb.getCameraImage(
            w, h, view, proj, lightDirection=light, shadow=0,
            renderer=pb.ER_TINY_RENDERER, physicsClientId=self.client)
        rgb = np.asarray(rgba, np.uint8).reshape(h, w, 4)[:, :, 2::-1]
        return np.ascontiguousarray(rgb), np.asarray(seg, np.int32).reshape(h, w)

    def render(self, params: SceneParams, rng: np.random.Generator, width: int = 112,
               height: int = 112, crop: bool = True
               ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Render one image (BGR uint8 H×W×3) and labels (H×W uint8: 0 bg, 1 container, 2 jug).

        The camera is one of the two CCM-like views (jittered). ``crop=True``
        renders a ``width``×``height`` window of that view centred on the
        container at a random image scale (like a tracker's crop of a 1280×720
        frame, 0.35–0.9 of full resolution); otherwise the whole view at
        ``width``×``height``.
        """
        self._clear()
        c = self.client
        spec = CONTAINERS[params.container_id]
        look = looks.CONTAINER_LOOKS[params.container_id]
        shape = container_shape(params.container_id)
        held = rng.random() < 0.6
        base = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.2, 0.05),
                         rng.uniform(0.03, 0.3) if held else 0.0])
        v = int(rng.integers(2))
        pb.changeVisualShape(self.table, -1, textureUniqueId=self._textures[f"wood{v % 2}"],
                             physicsClientId=c)
        pb.changeVisualShape(self.wall, -1,
                             textureUniqueId=self._textures[f"wall{int(rng.integers(2))}"],
                             physicsClientId=c)
        pb.changeVisualShape(self.torso, -1, rgbaColor=list(
            looks.SHIRT_RGBA[int(rng.integers(len(looks.SHIRT_RGBA)))]), physicsClientId=c)
        fill_body = None
        fill = params.filling_type if params.filling_type in FILLINGS else None
        level = params.level
        if fill is not None and level > 0:
            q = round(level * 20) / 20
            fill_body = self._mesh_body(filling_profile_m(spec.id, q), f"fill_{spec.id}_{q:.2f}",
                                        looks.FILLING_RGBA[fill], base, self._textures[fill])
        wall = self._mesh_body(profile_m(spec.id), f"wall_{spec.id}", look.rgba, base)
        jug = self._mesh_body(np.array([[0.043, 0.0], [0.039, 0.15]]), "jug", looks.JUG_RGBA,
                              base + [rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.1),
                                      rng.uniform(-0.05, 0.2)])
        if held or rng.random() < 0.3:  # fingers wrapped around the container
            skin = looks.SKIN_RGBA[int(rng.integers(len(looks.SKIN_RGBA)))]
            gz = rng.uniform(0.2, 0.8) * shape.height_m
            r = float(shape.outer_radius_at(gz)) + 0.009
            a0 = rng.uniform(0, 2 * np.pi)
            for finger in range(4):
                a = a0 + 0.5 * finger
                pos = base + [r * np.cos(a), r * np.sin(a), gz - 0.018 * finger]
                orn = pb.getQuaternionFromEuler([0, np.pi / 2, a + np.pi / 2])
                b = pb.createMultiBody(0, baseVisualShapeIndex=self._finger_shape,
                                       basePosition=list(pos), baseOrientation=orn,
                                       physicsClientId=c)
                pb.changeVisualShape(b, -1, rgbaColor=list(skin), physicsClientId=c)
                self._bodies.append(b)
        jitter = rng.normal(0, 0.04, (2, 3))
        cam = cameras.ccm_views(1280, 720, jitter)[v]
        centre = base + [0, 0, shape.centroid_z_m]
        if crop:
            s = rng.uniform(0.35, 0.9)
            k = cameras.intrinsics(int(1280 * s), int(720 * s))
            rot, t = cam.camera_from_world[:3, :3], cam.camera_from_world[:3, 3]
            pc = rot @ centre + t
            u = k @ pc
            ux, uy = u[0] / u[2] + rng.normal(0, 4), u[1] / u[2] + rng.normal(0, 4)
            k = cameras.crop_intrinsics(k, int(ux - width / 2), int(uy - height / 2))
        else:
            k = cameras.intrinsics(width, height)
        view = cameras.pybullet_view_matrix(cam.camera_from_world)
        proj = cameras.pybullet_projection_matrix(k, width, height)
        light = [float(x) for x in rng.uniform(-1, 1, 3) + np.array([0, 0, 2])]
        img, seg = self._shot(view, proj, width, height, light)
        container = (seg == wall) | ((seg == fill_body) if fill_body is not None else False)
        if look.transparent or fill == "water":
            # what is behind the wall (and behind the water)
            pb.changeVisualShape(wall, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
            inside, seg_in = self._shot(view, proj, width, height, light)
            out = img.astype(np.float32)
            if fill == "water" and fill_body is not None:
                pb.changeVisualShape(fill_body, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
                behind, _ = self._shot(view, proj, width, height, light)
                water = seg_in == fill_body
                a = looks.WATER_ALPHA
                inside = np.where(water[:, :, None], a * inside + (1 - a) * behind.astype(
                    np.float32), inside).astype(np.uint8)
                container |= water
            if look.transparent:
                wall_px = seg == wall
                edge = wall_px & ~cv2.erode(wall_px.astype(np.uint8), np.ones((3, 3))).astype(bool)
                alpha = np.where(edge, look.edge_alpha, look.alpha)[:, :, None]
                out = np.where(wall_px[:, :, None], alpha * out + (1 - alpha) * inside, inside)
            img = np.clip(out, 0, 255).astype(np.uint8)
        labels = np.zeros((height, width), np.uint8)
        labels[seg == jug] = SEG_JUG
        labels[container] = SEG_CONTAINER
        noise = rng.normal(0, 2.5, img.shape)
        img = np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
        # cv2's stub returns MatLike; a blurred uint8 image is uint8
        img = cast(NDArray[np.uint8], cv2.GaussianBlur(img, (3, 3), rng.uniform(0.3, 0.9)))
        return img, labels
