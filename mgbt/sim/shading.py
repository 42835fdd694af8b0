"""The colour image of a rendered scene: albedo (table wood or speckle, object colours with label
bands, coloured ends and metal can rims, towels' terry-cloth grain and woven border), Lambert
shading with cast shadows (rays toward the light, tested on every second pixel), a little
specular highlight on the rigid objects, vignetting, exposure and pixel noise, then a slight blur.

With looks (:mod:`mgbt.sim.appearance`, drawn by the caller from their own generators) the
parts that are on are painted by :mod:`mgbt.sim.textures` instead, after the plain albedo has
been drawn: every draw from the frame's generator happens whatever the looks, in the same
order, so the depth noise drawn after the colour does not move.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mgbt.sim.appearance import SceneLooks
from mgbt.sim.raycast import Hits
from mgbt.sim.render_fields import lowfreq_noise, normal_field, upsample2
from mgbt.sim.scene_meshes import TOWEL_ID0, SceneGeometry, load_open3d
from mgbt.sim.scene_records import Scene

__all__ = ["shade"]


def _window(cam, pts: np.ndarray, box: bool = False, pad: int = 3):
    """Image window (a pair of slices) holding the projection of 3D points, or None.

    With ``box``, ``pts`` are two opposite corners (min, max) of an axis-aligned 3D box.
    """
    if box:
        lo, hi = pts[0], pts[1]
        pts = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    uv, z = cam.project(np.asarray(pts, np.float64))
    if np.any(z <= 0) or not np.all(np.isfinite(uv)):
        return (slice(0, cam.height), slice(0, cam.width))
    c0 = max(int(np.floor(uv[:, 0].min())) - pad, 0)
    c1 = min(int(np.ceil(uv[:, 0].max())) + pad + 1, cam.width)
    r0 = max(int(np.floor(uv[:, 1].min())) - pad, 0)
    r1 = min(int(np.ceil(uv[:, 1].max())) + pad + 1, cam.height)
    if c1 <= c0 or r1 <= r0:
        return None
    return (slice(r0, r1), slice(c0, c1))


_VIGNETTE: dict[tuple[int, int], np.ndarray] = {}


def _vignette(H: int, W: int) -> np.ndarray:
    v = _VIGNETTE.get((H, W))
    if v is None:
        xx, yy = np.meshgrid(np.linspace(-1, 1, W, dtype=np.float32), np.linspace(-1, 1, H, dtype=np.float32))
        v = (1.0 - 0.06 * (xx * xx + yy * yy)).astype(np.float32)
        _VIGNETTE[(H, W)] = v
    return v


def _table_points(hits: Hits) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame xy (each (H, W) float32) where every pixel's ray meets the table plane z = 0."""
    Dz = hits.D[2]
    t0 = np.where(Dz < -1e-6, -np.float32(hits.o[2]) / np.minimum(Dz, np.float32(-1e-6)), np.float32(1e3))
    return (np.float32(hits.o[0]) + t0 * hits.D[0]).astype(np.float32), (np.float32(hits.o[1]) + t0 * hits.D[1]).astype(np.float32)


def _edge_distance_px(inst_win: np.ndarray, towel_id: int) -> np.ndarray:
    """(h, w) float32 pixels from each pixel of a window to the nearest pixel of the table or of a
    towel lying below towel ``towel_id``: the towel's own visible edge, not where an object or a
    towel lying over it hides it."""
    below = (inst_win == -1) | ((inst_win >= TOWEL_ID0) & (inst_win < towel_id))
    if not below.any():
        return np.full(inst_win.shape, np.float32(1e6))
    return cv2.distanceTransform(np.where(below, 0, 255).astype(np.uint8), cv2.DIST_L2, 3)


def shade(
    scene: Scene, geo: SceneGeometry, hits: Hits, sc, rng: np.random.Generator, looks: SceneLooks | None = None
) -> np.ndarray:
    """(H, W, 3) uint8 RGB of ``scene`` from its ray hits (module docstring); ``rng`` is the
    frame's generator, ``looks`` the appearance's looks (None: the plain scenes)."""
    from mgbt.sim import textures

    o3d = load_open3d()
    f32 = np.float32
    inst, N = hits.inst, hits.N
    H, W = inst.shape
    cam = scene.camera
    tex = 1.0 + 0.04 * lowfreq_noise(rng, (H, W), 6)
    if scene.table_pattern == "wood":
        ang = rng.uniform(0, math.pi)
        ca, sa = f32(math.cos(ang)), f32(math.sin(ang))
        q = (hits.o[0] * ca + hits.o[1] * sa) + hits.t * (hits.D[0] * ca + hits.D[1] * sa)
        warp = 4.0 * lowfreq_noise(rng, (H, W), 4)
        tex += 0.07 * np.sin(q * f32(2 * math.pi / rng.uniform(0.006, 0.014)) + warp)
    elif scene.table_pattern == "speckle":
        tex += f32(0.06 * scene.pixel_noise) * normal_field(rng, (H, W))
    else:
        tex += f32(0.01 * scene.pixel_noise) * normal_field(rng, (H, W))
    A = [tex * f32(c) for c in scene.table_color]  # albedo planes R, G, B
    fx = float(cam.K[0, 0])
    m_per_px = float(cam.position[2]) / fx
    if looks is not None and looks.table is not None:
        A = textures.table_albedo(looks.table, *_table_points(hits), m_per_px)
    object_looks = looks.objects if looks is not None else ()
    towel_looks = looks.towels if looks is not None else ()

    def paint(win, m, col):
        for c in range(3):
            A[c][win][m] = col[:, c]

    # rigid objects: colour, label band or coloured ends, metal can rims
    for k, obj in enumerate(scene.objects):
        win = _window(cam, obj.corners3d())
        if win is None:
            continue
        m = inst[win] == k
        if not m.any():
            continue
        P = hits.points(*win)[:, m]  # (3, n)
        rel = P - obj.center.astype(f32)[:, None]
        x = (obj.rotation[:, 0].astype(f32) @ rel) / f32(obj.size[0])
        col = np.empty((len(x), 3), f32)
        col[:] = obj.color
        if obj.pattern == "band":
            col[np.abs(x - obj.pattern_pos) < 0.12] = obj.color2
        elif obj.pattern == "ends":
            col[np.abs(x) > 0.40] = obj.color2
        if k < len(object_looks):
            local = obj.rotation.astype(f32).T @ rel  # (3, n) in the object's own axes
            col = textures.object_albedo(object_looks[k], obj.shape, obj.size, local)
        if obj.shape == "cylinder":
            col[np.abs(x) > 0.46] = (0.72, 0.72, 0.74)
        paint(win, m, col)

    # towels: terry-cloth grain, a woven band near the edges
    for j, (towel, surf) in enumerate(zip(scene.towels, geo.towels)):
        v = surf.vertices[surf.keep.ravel()]
        if not len(v):
            continue
        win = _window(cam, np.concatenate([v.min(0, keepdims=True), v.max(0, keepdims=True)]), box=True)
        if win is None:
            continue
        m = inst[win] == TOWEL_ID0 + j
        if not m.any():
            continue
        c, s = math.cos(towel.yaw), math.sin(towel.yaw)
        P = hits.points(*win)[:, m]
        rx = P[0] - f32(towel.center[0])
        ry = P[1] - f32(towel.center[1])
        lx = rx * f32(c) + ry * f32(s)
        ly = -rx * f32(s) + ry * f32(c)
        grain = 1.0 + f32(0.07 * scene.pixel_noise) * normal_field(rng, (len(lx),))
        col = np.empty((len(lx), 3), f32)
        col[:] = towel.color
        if j < len(towel_looks):  # the hem follows the visible edge, so folds and moved cloth too
            edge_m = _edge_distance_px(inst[win], TOWEL_ID0 + j)[m] * hits.t[win][m] / f32(fx)
            col = textures.towel_albedo(towel_looks[j], lx, ly, edge_m)
        elif towel.border and towel.mesh is None:  # a band fixed to the flat rectangle would not follow a moved cloth
            e = np.minimum(0.5 * towel.size[0] - np.abs(lx), 0.5 * towel.size[1] - np.abs(ly))
            col[(e > 0.02) & (e < 0.035)] *= 0.85
        paint(win, m, col * grain[:, None])

    if scene.distractors or scene.world is not None:  # issue 35's world (mgbt.sim.world_shading)
        from mgbt.sim.world_shading import paint_world

        paint_world(scene, inst, A, tex)

    L = np.asarray(scene.light, np.float64)
    L = (L / np.linalg.norm(L)).astype(f32)
    lam = np.clip(N[0] * L[0] + N[1] * L[1] + N[2] * L[2], 0.0, 1.0)
    if sc is not None:  # cast shadows, tested on every second pixel (rows and columns)
        Ph = hits.points(slice(None, None, 2), slice(None, None, 2))
        Nh = N[:, ::2, ::2]
        rays = np.empty(Ph.shape[1:] + (6,), f32)
        for i in range(3):
            rays[..., i] = Ph[i] + f32(0.002) * Nh[i]
            rays[..., 3 + i] = L[i]
        shadow = upsample2(sc.test_occlusions(o3d.core.Tensor(rays)).numpy(), H, W)
    else:
        shadow = np.zeros((H, W), bool)
    lit = looks.light if looks is not None else None
    if lit is None:
        light = 0.38 + 0.62 * lam * np.where(shadow, f32(0.2), f32(1.0))
    else:  # ambient share, light left in shadows, soft shadow edges
        s = shadow.astype(f32)
        if lit.softness_px > 0.3:
            s = cv2.GaussianBlur(s, (0, 0), lit.softness_px)
        light = f32(lit.ambient) + f32(1 - lit.ambient) * lam * (1 - f32(1 - lit.shadow) * s)
    if towel_looks:
        on_towel = inst >= TOWEL_ID0
        if on_towel.any():
            light = np.where(on_towel, light * textures.crease_shade(hits.t, m_per_px), light)
    exposure = f32(rng.uniform(0.85, 1.1) * 255.0)
    gain = _vignette(H, W) * exposure
    if lit is not None:
        gain = gain * f32(lit.intensity) * textures.light_falloff(lit, H, W)
    light *= gain
    # a little specular highlight on the rigid objects (plastic, metal) only
    obj_px = (inst >= 0) & (inst < TOWEL_ID0) & ~shadow
    spec = None
    if obj_px.any():
        Dm = hits.D[:, obj_px]
        view = -Dm / np.sqrt((Dm * Dm).sum(0))
        hv = view + L[:, None]
        hv /= np.sqrt((hv * hv).sum(0))
        sp = np.clip((N[:, obj_px] * hv).sum(0), 0, 1)
        s8 = sp * sp
        s8 *= s8
        s8 *= s8
        sp = s8 * s8
        sp *= sp  # ** 32
        sp *= s8  # ** 40
        spec = np.zeros((H, W), f32)
        if object_looks:  # glossy film to matte card
            gloss = np.array([lk.gloss for lk in object_looks] + [0.25] * (len(scene.objects) - len(object_looks)), f32)
            spec[obj_px] = gloss[inst[obj_px]] * sp
        else:
            spec[obj_px] = 0.25 * sp
        spec *= gain
    sigma = f32(2.5 * scene.pixel_noise)
    tint = textures.light_tint(lit.kelvin) if lit is not None else None
    planes = []
    for c in range(3):
        img = A[c] * (light if tint is None else light * tint[c])
        if spec is not None:
            img += spec
        img += normal_field(rng, (H, W)) * sigma
        planes.append(np.clip(img, 0, 255).astype(np.uint8))
    rgb = cv2.merge(planes)
    return cv2.GaussianBlur(rgb, (3, 3), 0.6)
