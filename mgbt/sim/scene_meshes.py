"""A scene as triangle meshes (base frame) with their instance ids: rigid objects' meshes
(:func:`object_mesh`), then every towel in lying order -- its cloth mesh, or its surface draped
over what lies beneath it, found by rays cast straight down (:func:`support_function`) -- and
which objects a cloth mesh lies over (:func:`cloth_covers`).

open3d is imported here on first use only (``mgbt --help`` stays fast): :func:`load_open3d`.
Instance ids: -1 table, object k -> k, towel j -> 1000 + j (:data:`TOWEL_ID0`); distractor d -> 2000 + d,
the floor, walls and blocks beyond a finite table from 3000 (:mod:`mgbt.sim.world_records`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mgbt.sim.world_meshes import UNIT_BOX_T, UNIT_BOX_V, distractor_mesh, world_meshes

from mgbt.sim.scene_records import RigidObject, Scene
from mgbt.sim.towel import DEFAULT_CELL_M, SupportFn, TowelSurface, build_towel, mesh_surface

__all__ = [
    "TOWEL_ID0", "COVER_SAMPLE_M", "COVER_MIN_SAMPLES", "load_open3d", "object_mesh", "vertex_normals",
    "raycasting_scene", "support_function", "SceneGeometry", "cloth_covers", "build_geometry",
]


TOWEL_ID0 = 1000
#: cloth_covers: spacing of the xy samples over an object, and how many of them must see the
#: cloth above the object (an absolute count, so that any lap of the cloth over an object
#: counts whatever its size, as build_towel's 4 grid vertices do; more than one or two, so
#: that a ray grazing the object's outline or a mesh seam does not)
COVER_SAMPLE_M = 0.002
COVER_MIN_SAMPLES = 3


def load_open3d():
    import open3d as o3d  # heavy: import on first use

    return o3d


# ----------------------------------------------------------------------------- meshes


def object_mesh(obj: RigidObject, segments: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float32 base-frame vertices and (T, 3) int32 triangles of a rigid object.

    Boxes: 8 vertices. Cylinders (lying, axis = length axis): ``segments`` around, capped.
    """
    if obj.shape == "box":
        local = UNIT_BOX_V * obj.size
        tris = UNIT_BOX_T
    else:
        L, r = obj.size[0], 0.5 * obj.size[1]
        a = np.linspace(0, 2 * math.pi, segments, endpoint=False)
        ring = np.stack([np.cos(a) * r, np.sin(a) * r], 1)
        left = np.concatenate([np.full((segments, 1), -L / 2), ring], 1)
        right = np.concatenate([np.full((segments, 1), L / 2), ring], 1)
        local = np.concatenate([left, right, [[-L / 2, 0, 0], [L / 2, 0, 0]]])
        i = np.arange(segments)
        j = (i + 1) % segments
        side = np.concatenate([np.stack([i, j, j + segments], 1), np.stack([i, j + segments, i + segments], 1)])
        cl = np.stack([np.full(segments, 2 * segments), j, i], 1)
        cr = np.stack([np.full(segments, 2 * segments + 1), i + segments, j + segments], 1)
        tris = np.concatenate([side, cl, cr]).astype(np.int32)
    verts = obj.center + local @ obj.rotation.T
    return verts.astype(np.float32), tris


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit normals at the vertices of a surface seen from above: the area-weighted mean of the
    normals of the triangles around each, every triangle's turned up (+z) first, so that a
    triangle soup of any winding (a simulator's cloth) gives the same.

    Args:
        vertices: (V, 3) float.
        triangles: (T, 3) int indices below V.

    Returns:
        (V, 3) float32 unit normals; +z for a vertex no triangle of positive area touches.
    """
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64).reshape(-1, 3)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])  # (T, 3), length = 2 * area
    fn *= np.where(fn[:, 2:3] < 0, -1.0, 1.0)
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, t[:, k], fn)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    out = np.where(norm > 1e-15, acc / np.maximum(norm, 1e-300), np.array([0.0, 0.0, 1.0]))
    return out.astype(np.float32)


def raycasting_scene(meshes: list[tuple[np.ndarray, np.ndarray]]):
    o3d = load_open3d()
    sc = o3d.t.geometry.RaycastingScene()
    ids = []
    for v, t in meshes:
        ids.append(
            sc.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(v, np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(t, np.uint32)),
            )
        )
    return sc, ids


def support_function(meshes: list[tuple[np.ndarray, np.ndarray]], instance_ids: list[int]) -> SupportFn:
    """What lies beneath a base-frame xy: rays cast straight down onto ``meshes``."""
    if not meshes:
        def flat(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.zeros(len(xy), np.float32), np.full(len(xy), -1, np.int64)

        return flat
    o3d = load_open3d()
    sc, gids = raycasting_scene(meshes)
    lut = np.full(max(gids) + 2, -1, np.int64)
    for g, inst in zip(gids, instance_ids):
        lut[g] = inst
    top = 2.0

    def fn(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rays = np.zeros((len(xy), 6), np.float32)
        rays[:, 0:2] = xy
        rays[:, 2] = top
        rays[:, 5] = -1.0
        r = sc.cast_rays(o3d.core.Tensor(rays))
        t = r["t_hit"].numpy()
        g = r["geometry_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t)
        h = np.where(hit, top - np.where(hit, t, 0.0), 0.0).astype(np.float32)
        inst = np.where(hit, lut[np.clip(g, 0, len(lut) - 1)], -1)
        return np.maximum(h, 0.0), inst

    return fn


@dataclass
class SceneGeometry:
    """Meshes of a scene (base frame) with their instance ids, and the towel surfaces."""

    meshes: list[tuple[np.ndarray, np.ndarray]]
    instance_ids: list[int]
    towels: list[TowelSurface]


def cloth_covers(
    objects: list[tuple[np.ndarray, np.ndarray]],
    cloth: tuple[np.ndarray, np.ndarray],
    spacing: float = COVER_SAMPLE_M,
    min_samples: int = COVER_MIN_SAMPLES,
) -> list[int]:
    """Which rigid objects a cloth mesh lies over.

    Rays cast straight down on a grid of ``spacing`` over each object's xy extent: where the
    first object they meet is object k (k's top as seen from above, in any pose), the cloth
    lies over k when the cloth, not k, is the first thing they meet with the cloth added.
    k is covered when that holds at ``min_samples`` points or more. Other towels are left
    out (towel-on-towel does not count), and a cloth lying under an object is not over it.

    Args:
        objects: per object k, (V, 3) vertices and (T, 3) triangles (:func:`object_mesh`).
        cloth: the cloth's (V, 3) vertices and (T, 3) triangles, as drawn.
        spacing: grid spacing, metres.
        min_samples: samples that must see the cloth above the object.

    Returns:
        The indices k of the covered objects, ascending.
    """
    cv = np.asarray(cloth[0], np.float64)
    if not objects or not len(cv) or not len(cloth[1]):
        return []
    ids = list(range(len(objects)))
    tops = support_function(objects, ids)
    with_cloth = support_function(objects + [cloth], ids + [TOWEL_ID0])
    c_lo, c_hi = cv[:, :2].min(0), cv[:, :2].max(0)
    out = []
    for k, (v, _) in enumerate(objects):
        lo, hi = v[:, :2].min(0), v[:, :2].max(0)
        if np.any(hi < c_lo) or np.any(lo > c_hi):
            continue  # the cloth is nowhere above it
        gx = np.arange(lo[0] + 0.5 * spacing, hi[0], spacing)
        gy = np.arange(lo[1] + 0.5 * spacing, hi[1], spacing)
        xy = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
        xy = xy[tops(xy)[1] == k]
        if len(xy) >= min_samples and int((with_cloth(xy)[1] == TOWEL_ID0).sum()) >= min_samples:
            out.append(k)
    return out


def build_geometry(scene: Scene, cell: float = DEFAULT_CELL_M) -> SceneGeometry:
    """Object meshes, then every towel in order: its cloth mesh, or draped over what lies beneath it."""
    meshes = [object_mesh(o) for o in scene.objects]
    ids = list(range(len(scene.objects)))
    footprints = [o.footprint() for o in scene.objects]
    surfaces: list[TowelSurface] = []
    for j, towel in enumerate(scene.towels):
        if towel.mesh is None:
            surf = build_towel(towel, support_function(meshes, ids), footprints, cell=cell)
        else:
            surf = mesh_surface(towel)
            surf = replace(surf, covers=cloth_covers(meshes[: len(scene.objects)], (surf.vertices, surf.triangles)))
        surfaces.append(surf)
        meshes.append((surf.vertices, surf.triangles))
        ids.append(TOWEL_ID0 + j)
    # issue 35's world after the towels (the towels lie on the table, never on it), so that the
    # meshes and ids of a scene without it are what they were
    if scene.distractors or scene.world is not None:
        from mgbt.sim.world_records import DISTRACTOR_ID0

        for d, dis in enumerate(scene.distractors):
            meshes.append(distractor_mesh(dis))
            ids.append(DISTRACTOR_ID0 + d)
        if scene.world is not None:
            for v, t, iid in world_meshes(scene.world):
                meshes.append((v, t))
                ids.append(iid)
    return SceneGeometry(meshes=meshes, instance_ids=ids, towels=surfaces)
