"""Render a :class:`~mgbt.sim.scene.Scene`: open3d raycasting for depth, instance ids, normals;
Lambert shading with cast shadows for colour; a structured-light depth-noise model.

open3d is imported here only (``mgbt --help`` stays fast). All geometry is in the base
frame (table z = 0); the table itself is the analytic plane z = 0, not a mesh.

Depth noise (``noise=True``), like a structured-light sensor (RealSense D4xx / Kinect-1 class):

* Gaussian noise with ``sigma(z) = 0.0012 z^2 + 0.0004`` m, plus a smooth low-frequency
  offset (a few tenths of a millimetre);
* no reading where the projector (5 cm beside the camera) cannot see the point (the
  shadow band beside every object), at depth discontinuities (a ragged 1-2 px band), on
  surfaces seen at grazing angles, in a few random holes and scattered pixels;
* quantisation to 1 mm.

That is the default sensor, ``structured``, and stays byte for byte what it was (data sets,
fixtures and benches made with it do not change). ``sensor="stereo"`` (the camera presets of
:mod:`mgbt.sim.cameras`) is an active stereo camera (RealSense D4xx class), :func:`_stereo_depth`:

* no reading where the second imager / IR projector, :data:`STEREO_BASELINE_M` to the right of
  the camera, cannot see the point: a shadow on the left side of every object whose width
  grows with its height above the table (``fx * b * h / (z_top * z_table)`` pixels), tested
  on every pixel;
* disparity noise: ``sigma(z) = z^2 * 0.08 px / (fx * b)``, half per pixel, half correlated
  over 4-pixel patches (the matching window);
* flying pixels: a third of the pixels along a depth edge read a depth between the two sides;
* holes on dark surfaces (albedo luminance below 0.22, patchy) and on shiny ones (a metal
  can's strip that mirrors the projector back, within 5 degrees of facing the camera);
* a per-frame depth-scale error (sigma 0.3 %) and plane tilt (sigma 0.25 degrees), which a
  fitted table plane absorbs and heights above it barely feel;
* grazing-angle dropouts, random holes and scattered pixels as above, and 1 mm steps.

``sensor="ideal"`` is the exact depth (as ``noise=False``).

Instance ids: -1 table, object k -> k, towel j -> 1000 + j (:data:`TOWEL_ID0`).

A towel with a cloth mesh (``Towel.mesh``, a simulator's state) is drawn as that mesh
(:func:`mgbt.sim.towel.mesh_surface`) instead of the draped height field, and the objects it
lies over are found by raycasting (:func:`cloth_covers`); rigid objects may have any pose. Its
normals are interpolated from its vertices' (:func:`vertex_normals`), so its coarse triangles
shade smoothly, as a real towel does, instead of as facets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from mgbt.sim.cameras import SENSORS
from mgbt.sim.scene import RigidObject, Scene
from mgbt.sim.towel import DEFAULT_CELL_M, SupportFn, TowelSurface, build_towel, mesh_surface

TOWEL_ID0 = 1000
PROJECTOR_BASELINE_M = 0.05
#: the stereo sensor's baseline (second imager / projector to the right of the camera), metres
STEREO_BASELINE_M = 0.05
#: cloth_covers: spacing of the xy samples over an object, and how many of them must see the
#: cloth above the object (an absolute count, so that any lap of the cloth over an object
#: counts whatever its size, as build_towel's 4 grid vertices do; more than one or two, so
#: that a ray grazing the object's outline or a mesh seam does not)
COVER_SAMPLE_M = 0.002
COVER_MIN_SAMPLES = 3


def _o3d():
    import open3d as o3d  # heavy: import on first use

    return o3d


# ----------------------------------------------------------------------------- meshes

_BOX_V = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float
) * 0.5
_BOX_T = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom
        [4, 5, 6], [4, 6, 7],  # top
        [0, 1, 5], [0, 5, 4],
        [1, 2, 6], [1, 6, 5],
        [2, 3, 7], [2, 7, 6],
        [3, 0, 4], [3, 4, 7],
    ],
    np.int32,
)


def object_mesh(obj: RigidObject, segments: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float32 base-frame vertices and (T, 3) int32 triangles of a rigid object.

    Boxes: 8 vertices. Cylinders (lying, axis = length axis): ``segments`` around, capped.
    """
    if obj.shape == "box":
        local = _BOX_V * obj.size
        tris = _BOX_T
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


def _raycasting_scene(meshes: list[tuple[np.ndarray, np.ndarray]]):
    o3d = _o3d()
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
    o3d = _o3d()
    sc, gids = _raycasting_scene(meshes)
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
    return SceneGeometry(meshes=meshes, instance_ids=ids, towels=surfaces)


# ----------------------------------------------------------------------------- rendering


@dataclass
class RenderResult:
    """What the camera sees.

    Attributes:
        depth_clean: (H, W) float32 camera z, metres, every pixel valid (no noise).
        depth: (H, W) float32 metres with noise and NaN where there is no reading
            (equals ``depth_clean`` without noise).
        rgb: (H, W, 3) uint8 RGB.
        instance_ids: (H, W) int32 (-1 table, k object, 1000 + j towel).
        normals_planar: (3, H, W) float32 unit surface normals, base frame, facing the
            camera (:attr:`normals_base` as (H, W, 3); :attr:`normals` in the camera frame).
        R_base_camera: (3, 3) camera-to-base rotation.
        geometry: the meshes and towel surfaces.
    """

    depth_clean: np.ndarray
    depth: np.ndarray
    rgb: np.ndarray
    instance_ids: np.ndarray
    normals_planar: np.ndarray
    R_base_camera: np.ndarray
    geometry: SceneGeometry = field(repr=False)

    @property
    def normals_base(self) -> np.ndarray:
        """(H, W, 3) float32 unit normals in the base frame, facing the camera."""
        return np.ascontiguousarray(np.moveaxis(self.normals_planar, 0, -1))

    @property
    def normals(self) -> np.ndarray:
        """(H, W, 3) float32 unit normals in the camera frame, facing the camera."""
        return _rotate(self.normals_base, self.R_base_camera.T)


def _lowfreq(rng: np.random.Generator, shape: tuple[int, int], cells: int = 8) -> np.ndarray:
    """Smooth noise in about [-1, 1], (H, W) float32."""
    H, W = shape
    small = rng.standard_normal((cells, max(2, int(cells * W / H)))).astype(np.float32)
    return cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC) * 0.6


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


def _rotate(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``v @ R.T`` for (..., 3) float32 arrays without BLAS (which oversubscribes threads here)."""
    R = np.asarray(R, np.float32)
    out = np.empty(v.shape, np.float32)
    for i in range(3):
        out[..., i] = v[..., 0] * R[i, 0] + v[..., 1] * R[i, 1] + v[..., 2] * R[i, 2]
    return out


def depth_jumps(z: np.ndarray, step_m: float = 0.008) -> np.ndarray:
    """(H, W) bool: the pixels on either side of a depth jump of more than ``step_m`` between
    horizontal or vertical neighbours (``z`` (H, W) metres)."""
    jump = np.zeros(z.shape, bool)
    dzx = np.abs(np.diff(z, axis=1)) > step_m
    dzy = np.abs(np.diff(z, axis=0)) > step_m
    jump[:, 1:] |= dzx
    jump[:, :-1] |= dzx
    jump[1:, :] |= dzy
    jump[:-1, :] |= dzy
    return jump


def _upsample2(mask: np.ndarray, H: int, W: int) -> np.ndarray:
    """A mask computed on every second pixel, back to (H, W) bool (nearest)."""
    m = np.asarray(mask).astype(bool)
    return np.repeat(np.repeat(m, 2, axis=0), 2, axis=1)[:H, :W]


_NOISE_BANK: np.ndarray | None = None


def _normal_field(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard-normal float32 noise of ``shape``, cut at a random offset from a fixed bank.

    Much cheaper than drawing fresh normals for every pixel, and as deterministic: the
    offset comes from ``rng``.
    """
    global _NOISE_BANK
    n = int(np.prod(shape))
    if _NOISE_BANK is None or _NOISE_BANK.size < 2 * n:
        size = max(1 << 22, 2 * n)
        _NOISE_BANK = np.random.default_rng(20240601).standard_normal(size, dtype=np.float32)
    start = int(rng.integers(0, _NOISE_BANK.size - n))
    return _NOISE_BANK[start : start + n].reshape(shape)


_VIGNETTE: dict[tuple[int, int], np.ndarray] = {}


def _vignette(H: int, W: int) -> np.ndarray:
    v = _VIGNETTE.get((H, W))
    if v is None:
        xx, yy = np.meshgrid(np.linspace(-1, 1, W, dtype=np.float32), np.linspace(-1, 1, H, dtype=np.float32))
        v = (1.0 - 0.06 * (xx * xx + yy * yy)).astype(np.float32)
        _VIGNETTE[(H, W)] = v
    return v


@dataclass
class _Hits:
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


def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    noise: bool = True,
    cell: float = DEFAULT_CELL_M,
    sensor: str = "structured",
) -> RenderResult:
    """Raycast ``scene``; shade colour; add depth noise when ``noise``.

    Args:
        scene: the scene (base frame).
        rng: generator for textures, image noise and depth noise (deterministic per state).
        noise: apply the depth-noise model (False: exact depth whatever ``sensor`` says).
        cell: towel grid spacing.
        sensor: depth-sensor model, one of :data:`SENSORS` (module docstring).
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}; expected one of {', '.join(SENSORS)}")
    o3d = _o3d()
    f32 = np.float32
    cam = scene.camera
    H, W = cam.height, cam.width
    geo = build_geometry(scene, cell)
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
        sc, gids = _raycasting_scene(geo.meshes)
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
    hits = _Hits(o=o, D=D, t=depth_clean, N=N, inst=inst)

    rgb = _shade(scene, geo, hits, sc, rng)
    if noise and sensor == "stereo":
        depth = _stereo_depth(hits, scene, sc, rng)
    elif noise and sensor == "structured":
        depth = _depth_noise(hits, cam, sc, rng)
    else:
        depth = depth_clean.copy()
    return RenderResult(
        depth_clean=depth_clean,
        depth=depth,
        rgb=rgb,
        instance_ids=inst,
        normals_planar=N,
        R_base_camera=cam.R_bc.copy(),
        geometry=geo,
    )


def _shade(scene: Scene, geo: SceneGeometry, hits: _Hits, sc, rng: np.random.Generator) -> np.ndarray:
    o3d = _o3d()
    f32 = np.float32
    inst, N = hits.inst, hits.N
    H, W = inst.shape
    cam = scene.camera
    tex = 1.0 + 0.04 * _lowfreq(rng, (H, W), 6)
    if scene.table_pattern == "wood":
        ang = rng.uniform(0, math.pi)
        ca, sa = f32(math.cos(ang)), f32(math.sin(ang))
        q = (hits.o[0] * ca + hits.o[1] * sa) + hits.t * (hits.D[0] * ca + hits.D[1] * sa)
        warp = 4.0 * _lowfreq(rng, (H, W), 4)
        tex += 0.07 * np.sin(q * f32(2 * math.pi / rng.uniform(0.006, 0.014)) + warp)
    elif scene.table_pattern == "speckle":
        tex += f32(0.06 * scene.pixel_noise) * _normal_field(rng, (H, W))
    else:
        tex += f32(0.01 * scene.pixel_noise) * _normal_field(rng, (H, W))
    A = [tex * f32(c) for c in scene.table_color]  # albedo planes R, G, B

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
        grain = 1.0 + f32(0.07 * scene.pixel_noise) * _normal_field(rng, (len(lx),))
        col = np.empty((len(lx), 3), f32)
        col[:] = towel.color
        if towel.border and towel.mesh is None:  # a band fixed to the flat rectangle would not follow a moved cloth
            e = np.minimum(0.5 * towel.size[0] - np.abs(lx), 0.5 * towel.size[1] - np.abs(ly))
            col[(e > 0.02) & (e < 0.035)] *= 0.85
        paint(win, m, col * grain[:, None])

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
        shadow = _upsample2(sc.test_occlusions(o3d.core.Tensor(rays)).numpy(), H, W)
    else:
        shadow = np.zeros((H, W), bool)
    light = 0.38 + 0.62 * lam * np.where(shadow, f32(0.2), f32(1.0))
    exposure = f32(rng.uniform(0.85, 1.1) * 255.0)
    gain = _vignette(H, W) * exposure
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
        spec[obj_px] = 0.25 * sp
        spec *= gain
    sigma = f32(2.5 * scene.pixel_noise)
    planes = []
    for c in range(3):
        img = A[c] * light
        if spec is not None:
            img += spec
        img += _normal_field(rng, (H, W)) * sigma
        planes.append(np.clip(img, 0, 255).astype(np.uint8))
    rgb = cv2.merge(planes)
    return cv2.GaussianBlur(rgb, (3, 3), 0.6)


def _depth_noise(hits: _Hits, cam, sc, rng: np.random.Generator) -> np.ndarray:
    o3d = _o3d()
    f32 = np.float32
    z = hits.t
    H, W = z.shape
    sigma = f32(0.0012) * z * z + f32(0.0004)
    out = z + sigma * _normal_field(rng, (H, W))
    out += f32(0.0003) * _lowfreq(rng, (H, W), 5)
    drop = np.zeros((H, W), bool)
    # projector shadow: the projector sits beside the camera and cannot light every point
    if sc is not None:  # tested on every second pixel (rows and columns)
        proj = (cam.position + cam.R_bc[:, 0] * PROJECTOR_BASELINE_M).astype(f32)
        Ph = hits.points(slice(None, None, 2), slice(None, None, 2))
        rays = np.empty(Ph.shape[1:] + (6,), f32)
        for i in range(3):
            rays[..., i] = proj[i]
            rays[..., 3 + i] = Ph[i] - proj[i]
        tfar = 1.0 - 0.004 / float(np.median(z[::4, ::4]))
        drop |= _upsample2(sc.test_occlusions(o3d.core.Tensor(rays), 0.0, tfar).numpy(), H, W)
    # depth discontinuities: ragged band
    jump = depth_jumps(z)
    band = cv2.dilate(jump.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    u = rng.random((H, W), dtype=f32)
    drop |= band & (u < 0.45)
    drop |= jump & (u < 0.7)
    # grazing angles: |cos| between the ray and the normal below 0.2
    D, N = hits.D, hits.N
    dot = np.abs(N[0] * D[0] + N[1] * D[1] + N[2] * D[2])
    drop |= (dot * dot < f32(0.04) * (D[0] * D[0] + D[1] * D[1] + D[2] * D[2])) & (u < 0.6)
    # holes and scattered pixels
    mask = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.poisson(1.5))):
        cx, cy = int(rng.integers(0, W)), int(rng.integers(0, H))
        ax = (int(rng.integers(2, 8)), int(rng.integers(2, 8)))
        cv2.ellipse(mask, (cx, cy), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    drop |= mask.astype(bool)
    drop |= rng.random((H, W), dtype=f32) < 0.001
    out = np.round(out * f32(1000.0)) * f32(0.001)
    out[drop] = np.nan
    return out


def _luminance(c) -> float:
    return float(0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2])


@dataclass(frozen=True)
class StereoModel:
    """The numbers of the ``stereo`` sensor (module docstring); a zero turns a part off.

    Attributes:
        baseline_m: second imager / projector to the right of the camera, metres.
        subpixel_px: disparity noise (1 sigma), pixels; ``sigma_z = z^2 subpixel / (fx b)``.
        flying_share: share of depth-edge pixels that read a depth between the two sides.
        edge_drop_share: share of depth-edge pixels with no reading.
        dark_luminance: albedo luminance below which a surface loses readings (patchy).
        shiny_deg: a can's surface within this angle of facing the camera mirrors the pattern.
        shiny_drop: share of those pixels with no reading.
        scale_sigma: per-frame depth-scale error (1 sigma, relative).
        tilt_sigma_deg: per-frame plane tilt about each image axis (1 sigma), degrees.
    """

    baseline_m: float = STEREO_BASELINE_M
    subpixel_px: float = 0.08
    flying_share: float = 0.33
    edge_drop_share: float = 0.25
    dark_luminance: float = 0.22
    # a glossy surface saturates the imager where it mirrors the projector (beside the
    # camera) back: within a few degrees of facing it; a 5 degree strip on a 6 cm can is 5 mm
    shiny_deg: float = 5.0
    shiny_drop: float = 0.7
    scale_sigma: float = 0.003
    tilt_sigma_deg: float = 0.25


def _stereo_depth(hits: _Hits, scene: Scene, sc, rng: np.random.Generator, m: StereoModel = StereoModel()) -> np.ndarray:
    """Depth as an active stereo camera reads it (module docstring), (H, W) float32, NaN holes.

    Every part draws from ``rng`` whatever ``m`` says, so turning one off leaves the others'
    noise as it was (ablations compare like with like).
    """
    o3d = _o3d()
    f32 = np.float32
    cam = scene.camera
    z = hits.t
    H, W = z.shape
    fx = float(cam.K[0, 0])
    b = m.baseline_m
    inst = hits.inst
    # disparity noise: d = fx b / z, so sigma_z = z^2 sigma_d / (fx b); the matching window
    # correlates it over a few pixels, so half of it comes from a coarse field
    sigma = z * z * f32(m.subpixel_px / (fx * b)) + f32(0.0002)
    coarse = rng.standard_normal((max(2, H // 4), max(2, W // 4))).astype(f32)
    coarse = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_LINEAR)
    noise = f32(0.6) * _normal_field(rng, (H, W)) + f32(0.8) * coarse
    # per frame: scale error and a slight plane tilt (calibration drift), as a factor on z
    K = cam.K
    xn = ((np.arange(W, dtype=f32) - f32(K[0, 2])) / f32(K[0, 0]))[None, :]
    yn = ((np.arange(H, dtype=f32) - f32(K[1, 2])) / f32(K[1, 1]))[:, None]
    scale = float(np.clip(rng.normal(0.0, 1.0) * m.scale_sigma, -3 * m.scale_sigma, 3 * m.scale_sigma))
    t_sig = math.radians(m.tilt_sigma_deg)
    tx, ty = (float(np.clip(v * t_sig, -3 * t_sig, 3 * t_sig)) for v in rng.normal(0.0, 1.0, size=2))
    out = z * (f32(1.0 + scale) + f32(tx) * xn + f32(ty) * yn) + sigma * noise
    jump = depth_jumps(z)
    u = rng.random((H, W), dtype=f32)
    # flying pixels: the matching window straddles the edge and reads a depth in between
    k3 = np.ones((3, 3), np.uint8)
    near, far = cv2.erode(z, k3), cv2.dilate(z, k3)
    e0, e1 = f32(m.edge_drop_share), f32(m.edge_drop_share + m.flying_share)
    fly = jump & (u >= e0) & (u < e1)
    a = rng.random((H, W), dtype=f32)
    out = np.where(fly, near + a * (far - near), out)
    drop = jump & (u < e0)
    # shadow: points the second imager / projector, b to the right, does not see
    if sc is not None and b > 0:
        proj = (cam.position + cam.R_bc[:, 0] * b).astype(f32)
        P = hits.points()
        rays = np.empty((H, W, 6), f32)
        for i in range(3):
            rays[..., i] = proj[i]
            rays[..., 3 + i] = P[i] - proj[i]
        tfar = 1.0 - 0.004 / float(np.median(z[::4, ::4]))
        drop |= sc.test_occlusions(o3d.core.Tensor(rays), 0.0, tfar).numpy().astype(bool)
    # dark surfaces return too little of the pattern; shiny ones mirror it away (or back)
    n_obj = len(scene.objects)
    lum = np.full(n_obj + len(scene.towels) + 1, _luminance(scene.table_color), f32)  # last: the table
    for k, o in enumerate(scene.objects):
        lum[k] = _luminance(o.color)
    for j, t in enumerate(scene.towels):
        lum[n_obj + j] = _luminance(t.color)
    idx = np.where(inst >= TOWEL_ID0, inst - TOWEL_ID0 + n_obj, inst)
    idx = np.where(inst < 0, len(lum) - 1, idx)
    dark = np.clip((f32(m.dark_luminance) - lum[idx]) / f32(0.12), 0.0, 1.0)
    patch = 0.5 + _lowfreq(rng, (H, W), 10)  # about 0..1, blotches a few tens of pixels wide
    v = rng.random((H, W), dtype=f32)
    drop |= v < f32(0.9) * dark * np.clip(patch, 0.0, 1.0)
    D, N = hits.D, hits.N
    dd = D[0] * D[0] + D[1] * D[1] + D[2] * D[2]
    dot = np.abs(N[0] * D[0] + N[1] * D[1] + N[2] * D[2])
    if m.shiny_drop > 0:
        # the cylinder's own normal (radial from its axis), not the 32-facet mesh's, whose
        # normals step by 11 degrees and would make a few-degree strip all or nothing
        c2 = f32(math.cos(math.radians(m.shiny_deg)) ** 2)
        for k, o in enumerate(scene.objects):
            if o.shape != "cylinder":
                continue
            rows, cols = np.nonzero(inst == k)
            if not len(rows):
                continue
            t = hits.t[rows, cols]
            Dk = hits.D[:, rows, cols]
            rel = hits.o[:, None] + t[None] * Dk - o.center.astype(f32)[:, None]
            ax = o.rotation[:, 0].astype(f32)
            along = ax @ rel
            rad = rel - along[None] * ax[:, None]
            nd = (rad * Dk).sum(0)
            on_body = np.abs(along) < f32(0.5 * o.size[0] - 0.002)
            facing = on_body & (nd * nd > c2 * (rad * rad).sum(0) * (Dk * Dk).sum(0))
            hit = facing & (v[rows, cols] < f32(m.shiny_drop))
            drop[rows[hit], cols[hit]] = True
    # grazing angles, then holes and scattered pixels
    drop |= (dot * dot < f32(0.04) * dd) & (u < 0.6)
    mask = np.zeros((H, W), np.uint8)
    r = max(3, int(round(8 * W / 640)))  # hole radii up to 8 px at 640 wide, scaled
    for _ in range(int(rng.poisson(1.5))):
        cx, cy = int(rng.integers(0, W)), int(rng.integers(0, H))
        ax = (int(rng.integers(2, r)), int(rng.integers(2, r)))
        cv2.ellipse(mask, (cx, cy), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    drop |= mask.astype(bool)
    drop |= rng.random((H, W), dtype=f32) < 0.001
    out = np.round(out * f32(1000.0)) * f32(0.001)
    out[drop] = np.nan
    return out.astype(f32)
