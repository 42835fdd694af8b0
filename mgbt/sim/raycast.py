"""The camera's rays cast on a scene's meshes and the table plane z = 0: per pixel the first hit's
depth (camera z), instance id and unit normal facing the camera (:func:`cast_camera_rays`).
A simulated cloth's normals are interpolated from its vertices' (:func:`~mgbt.sim.scene_meshes.vertex_normals`),
so its coarse triangles shade smoothly, as a real towel does, instead of as facets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgbt.sim.scene_meshes import SceneGeometry, load_open3d, raycasting_scene, vertex_normals
from mgbt.sim.scene_records import Scene

__all__ = ["Hits", "cast_camera_rays"]


@dataclass
class Hits:
    """First hits of the camera rays, planar (3, H, W) float32 arrays for speed."""

    o: np.ndarray  # (3,) camera position, base frame
    D: np.ndarray  # (3, H, W) ray directions, base frame, camera z = 1
    t: np.ndarray  # (H, W) depth (ray parameter)
    N: np.ndarray  # (3, H, W) unit normals facing the camera, base frame
    inst: np.ndarray  # (H, W) int32

    def points(self, rows=slice(None), cols=slice(None)) -> np.ndarray:
        """(3, h, w) base-frame hit points of a window (basic slices)."""
        t = self.t[rows, cols]
        return self.o[:, None, None] + t[None] * self.D[:, rows, cols]


def cast_camera_rays(scene: Scene, geo: SceneGeometry) -> tuple[Hits, object | None]:
    """First hits of the rays of every pixel of ``scene.camera`` on ``geo`` (``build_geometry``
    of the scene) and the table plane.

    Returns:
        ``(Hits, the open3d RaycastingScene of the meshes or None when there are none)``; the
        shading and the depth sensors cast their shadow rays on the same raycasting scene.
    """
    o3d = load_open3d()
    f32 = np.float32
    cam = scene.camera
    H, W = cam.height, cam.width
    o = cam.position.astype(f32)
    K = cam.K
    y = ((np.arange(H) - K[1, 2]) / K[1, 1]).astype(f32)[:, None]
    x = ((np.arange(W)[None, :] - K[0, 2] - K[0, 1] * y) / K[0, 0]).astype(f32)
    R = cam.R_bc.astype(f32)
    D = np.empty((3, H, W), f32)
    for i in range(3):
        D[i] = R[i, 0] * x + R[i, 1] * y + R[i, 2]
    with np.errstate(divide="ignore"):
        t_table = np.where(D[2] < -1e-9, -o[2] / D[2], np.inf).astype(f32)
    if scene.world is not None:  # a finite table: past its edge the rays go on to the floor's meshes
        ext = scene.world.extent
        with np.errstate(invalid="ignore"):
            on = ext.contains(np.stack([o[0] + t_table * D[0], o[1] + t_table * D[1]], -1))
        t_table = np.where(on, t_table, np.inf).astype(f32)
    inst = np.full((H, W), -1, np.int32)
    N = np.zeros((3, H, W), f32)
    N[2] = 1.0
    t = t_table
    sc = None
    if geo.meshes:
        rays = np.empty((H, W, 6), f32)
        for i in range(3):
            rays[..., i] = o[i]
            rays[..., 3 + i] = D[i]
        sc, gids = raycasting_scene(geo.meshes)
        r = sc.cast_rays(o3d.core.Tensor(rays))
        th = r["t_hit"].numpy()
        g = r["geometry_ids"].numpy()
        hit = th < t_table  # inf (miss) compares False
        lut = np.full(max(gids) + 2, -1, np.int32)
        for gid, iid in zip(gids, geo.instance_ids):
            lut[gid] = iid
        inst = np.where(hit, lut[np.minimum(g, len(lut) - 1)], -1).astype(np.int32)
        pn = r["primitive_normals"].numpy()  # zero for rays that miss
        n_obj = len(scene.objects)
        for j, surf in enumerate(geo.towels):
            if scene.towels[j].mesh is None:
                continue
            # a simulated cloth's ~2 cm triangles shaded flat read as facets and terraces that no
            # real towel shows: its normals are interpolated from the vertices' (Phong shading)
            m = hit & (g == gids[n_obj + j])
            if m.any():
                tri = surf.triangles[r["primitive_ids"].numpy()[m].astype(np.int64)]
                uv = r["primitive_uvs"].numpy()[m]
                vn = vertex_normals(surf.vertices, surf.triangles)
                n = (1.0 - uv[:, 0:1] - uv[:, 1:2]) * vn[tri[:, 0]] + uv[:, 0:1] * vn[tri[:, 1]] + uv[:, 1:2] * vn[tri[:, 2]]
                n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
                pn[m] = n
        for i in range(3):
            N[i] = np.where(hit, pn[..., i], N[i])
        # normals face the camera
        sign = np.where(N[0] * D[0] + N[1] * D[1] + N[2] * D[2] > 0, f32(-1.0), f32(1.0))
        N *= sign
        t = np.where(hit, th, t_table)
    depth_clean = t.astype(f32)
    hits = Hits(o=o, D=D, t=depth_clean, N=N, inst=inst)
    return hits, sc
