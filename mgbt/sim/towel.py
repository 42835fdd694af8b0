"""Towel surfaces: a height field on a grid in the table plane, draped over what lies beneath.

Not physics, but it must look like a towel to a depth camera and to a wrinkle detector:

1. **support**: the height of whatever lies beneath each grid vertex (table 0, rigid objects,
   earlier towels), found by casting rays straight down (:func:`mgbt.sim.render.support_function`);
2. **drape**: the cloth cannot follow a box's vertical side, so it falls from every supported
   point with a slope (``Towel.slope``, rise over run): ``drape(p) = max(support(p),
   support(q) - slope * |p - q|)`` with ``q`` the nearest supported point (a Euclidean distance
   transform), then Gaussian rounding (``Towel.smooth``) and again ``max`` with the support,
   so the cloth never cuts into an object; this is what gives covered objects their bump;
3. **wrinkles**: Gaussian ridges along bent lines (:class:`mgbt.sim.scene.Wrinkle`, 1-3 cm
   high, a few cm wide), tapered at their ends and near the towel edge, flattened where the
   cloth is stretched over an object; a low-frequency swell of 1-2 mm;
4. **outline**: a rectangle with wavy edges, optionally one corner folded back (the cut part
   is removed and the mirrored area gets a second layer and a rounded crease);
5. the top surface is ``drape + thickness + wrinkles``; edge vertices sit on the support, so
   the towel edge is a step of its thickness.

The grid is triangulated (two triangles per cell whose four vertices are on the cloth).

A towel that carries a cloth mesh (``Towel.mesh``, a simulator's state) skips all this:
:func:`mesh_surface` turns the mesh into the same :class:`TowelSurface` record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import cv2
import numpy as np
from scipy import ndimage

from mgbt.sim.scene import Towel

#: support(xy (N, 2) base) -> (heights (N,) metres, instance ids (N,) int: -1 table, k object, 1000+j towel)
SupportFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

DEFAULT_CELL_M = 0.0025
#: lowest height of a cloth vertex, metres: never level with the table plane, where the
#: raycaster could not tell the cloth from the table
CLOTH_FLOOR_M = 0.0004


@dataclass
class TowelSurface:
    """A towel's triangulated surface and the grid it came from.

    Attributes:
        vertices: (V, 3) float32 base-frame vertices (row-major over the grid).
        triangles: (T, 3) int32 vertex indices.
        xs, ys: (nx,), (ny,) towel-local grid coordinates (metres).
        top: (ny, nx) float32 base-frame height of the top surface at each grid vertex.
        support: (ny, nx) float32 height of what lies beneath.
        keep: (ny, nx) bool, vertices on the cloth.
        covers: indices of rigid objects whose footprint lies (partly) under the cloth.
        wrinkles: per wrinkle, dict with ``crest`` (P, 3) base-frame crest points on the cloth,
            ``height`` and ``width`` (full width at half height), metres.

    From a mesh (:func:`mesh_surface`) there is no grid: ``xs``, ``ys`` are empty, ``top``,
    ``support`` and ``keep`` are (1, V) (vertex heights, zeros, all True).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    xs: np.ndarray
    ys: np.ndarray
    top: np.ndarray
    support: np.ndarray
    keep: np.ndarray
    covers: list[int] = field(default_factory=list)
    wrinkles: list[dict] = field(default_factory=list)

    def local_to_base(self, towel: Towel, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(towel.yaw), math.sin(towel.yaw)
        return towel.center[0] + c * x - s * y, towel.center[1] + s * x + c * y


def _edge_wave(t: np.ndarray, coeffs: Sequence[float], phases: Sequence[float], period: float, shift: float) -> np.ndarray:
    out = np.zeros_like(t)
    for k, (a, ph) in enumerate(zip(coeffs, phases)):
        out += a * np.sin(2 * math.pi * (k + 1) * t / period + ph + shift * (k + 1))
    return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def build_towel(
    towel: Towel,
    support: SupportFn,
    footprints: Sequence[np.ndarray] = (),
    cell: float = DEFAULT_CELL_M,
) -> TowelSurface:
    """Build the surface of ``towel`` over what ``support`` reports beneath it.

    Args:
        towel: the towel's parameters (base frame).
        support: heights and ids of what lies beneath, see :data:`SupportFn`.
        footprints: (4, 2) base-frame footprints of the rigid objects (index = object id),
            to list which ones the towel covers.
        cell: grid spacing, metres (2-3 mm).

    Returns:
        The :class:`TowelSurface`.
    """
    hl, hw = 0.5 * towel.size[0], 0.5 * towel.size[1]
    margin = 0.012
    nx = int(math.ceil(2 * (hl + margin) / cell)) + 1
    ny = int(math.ceil(2 * (hw + margin) / cell)) + 1
    xs = (np.arange(nx) - (nx - 1) / 2.0) * cell
    ys = (np.arange(ny) - (ny - 1) / 2.0) * cell
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    c, s = math.cos(towel.yaw), math.sin(towel.yaw)
    BX = towel.center[0] + c * X - s * Y
    BY = towel.center[1] + s * X + c * Y
    S, _ = support(np.stack([BX.ravel(), BY.ravel()], axis=1))
    S = np.maximum(S.reshape(ny, nx).astype(np.float64), 0.0)
    # a cell whose corners straddle an object's edge must still pass over that edge: the
    # support of a vertex is the highest support of its 3x3 neighbourhood
    S = ndimage.grey_dilation(S, size=(3, 3), mode="nearest")

    # ---- outline: wavy rectangle, maybe a folded corner
    co, ph = towel.edge_coeffs, towel.edge_phase
    ex = _edge_wave(Y, co, ph, 2 * hw, 0.0)
    ex2 = _edge_wave(Y, co, ph, 2 * hw, 1.3)
    ey = _edge_wave(X, co, ph, 2 * hl, 2.1)
    ey2 = _edge_wave(X, co, ph, 2 * hl, 3.7)
    keep = (X <= hl + ex) & (X >= -hl - ex2) & (Y <= hw + ey) & (Y >= -hw - ey2)
    double = np.zeros_like(X)
    crease = np.zeros_like(X)
    if towel.fold is not None:
        n = np.array(towel.fold[:2], dtype=float)
        n /= np.linalg.norm(n)
        sd = X * n[0] + Y * n[1] - towel.fold[2]
        keep &= sd <= 0
        MX, MY = X - 2 * sd * n[0], Y - 2 * sd * n[1]
        folded_over = (sd <= 0) & (np.abs(MX) <= hl) & (np.abs(MY) <= hw)
        double = folded_over.astype(float)
        crease = np.where(folded_over | (np.abs(sd) < 0.006), np.exp(-0.5 * (sd / 0.0045) ** 2), 0.0)

    # ---- drape over what lies beneath
    supported = S > 0.0015
    if supported.any():
        dist, (iy, ix) = ndimage.distance_transform_edt(~supported, sampling=cell, return_indices=True)
        D = np.maximum(S[iy, ix] - towel.slope * dist, 0.0)
        D = np.maximum(D, S)
        D = ndimage.gaussian_filter(D, sigma=max(towel.smooth / cell, 0.5), mode="nearest")
        D = np.maximum(D, S)
    else:
        D = S.copy()

    # ---- wrinkles, swell
    edge_dist = np.minimum(hl - np.abs(X), hw - np.abs(Y))
    edge_taper = _smoothstep(edge_dist / 0.03)
    stretched = 1.0 - 0.6 * np.clip((D - S.min()) / 0.012, 0.0, 1.0)
    R = np.zeros_like(X)
    crests: list[dict] = []
    for w in towel.wrinkles:
        t = np.array([math.cos(w.angle), math.sin(w.angle)])
        nrm = np.array([-t[1], t[0]])
        dx, dy = X - w.center[0], Y - w.center[1]
        along = dx * t[0] + dy * t[1]
        half = 0.5 * w.length
        across = dx * nrm[0] + dy * nrm[1] - w.bend * (along / half) ** 2
        inside = np.abs(along) < half
        taper = np.where(inside, np.cos(0.5 * math.pi * np.clip(along / half, -1, 1)) ** 2, 0.0)
        ridge = w.height * taper * np.exp(-0.5 * (across / w.sigma) ** 2)
        R = np.maximum(R, ridge)
        sa = np.linspace(-0.6, 0.6, 7) * half
        crests.append({"_local": (w.center[0] + sa * t[0] + w.bend * (sa / half) ** 2 * nrm[0],
                                  w.center[1] + sa * t[1] + w.bend * (sa / half) ** 2 * nrm[1]),
                       "height": float(w.height), "width": float(2.3548 * w.sigma)})
    swell = np.zeros_like(X)
    for amp, kx, ky, phase in towel.undulation:
        swell += amp * np.sin(kx * X + ky * Y + phase)
    top = D + towel.thickness * (1.0 + double) + (R * stretched + swell) * edge_taper + 1.2 * towel.thickness * crease
    top = np.maximum(top, S + 0.0005)

    # ---- edge vertices rest on the support (the edge is a step of the cloth's thickness)
    pad = np.pad(keep, 1, constant_values=False)
    interior = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    edge = keep & ~interior
    top = np.where(edge, S + CLOTH_FLOOR_M, top).astype(np.float32)

    # ---- triangulate cells whose four corners are on the cloth
    idx = np.arange(ny * nx).reshape(ny, nx)
    cell_ok = keep[:-1, :-1] & keep[:-1, 1:] & keep[1:, :-1] & keep[1:, 1:]
    a = idx[:-1, :-1][cell_ok]
    b = idx[:-1, 1:][cell_ok]
    cc = idx[1:, :-1][cell_ok]
    d = idx[1:, 1:][cell_ok]
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, cc], 1)]).astype(np.int32)
    verts = np.stack([BX.ravel(), BY.ravel(), top.ravel().astype(np.float64)], axis=1).astype(np.float32)

    # ---- which objects are under the cloth
    covers: list[int] = []
    if footprints:
        keep_u8 = keep.astype(np.uint8)
        for k, fp in enumerate(footprints):
            rel = np.asarray(fp, float) - np.asarray(towel.center)
            lx = rel[:, 0] * c + rel[:, 1] * s
            ly = -rel[:, 0] * s + rel[:, 1] * c
            gx = (lx - xs[0]) / cell
            gy = (ly - ys[0]) / cell
            if gx.max() < 0 or gy.max() < 0 or gx.min() > nx - 1 or gy.min() > ny - 1:
                continue
            mask = np.zeros((ny, nx), np.uint8)
            poly = np.round(np.stack([gx, gy], 1) * 16).astype(np.int32)
            cv2.fillConvexPoly(mask, poly, 1, lineType=cv2.LINE_8, shift=4)
            if int((mask & keep_u8).sum()) >= 4:
                covers.append(k)

    # ---- wrinkle crests in the base frame (points on the cloth only)
    wr: list[dict] = []
    for cr in crests:
        lx, ly = cr.pop("_local")
        gi = np.clip(np.round((ly - ys[0]) / cell).astype(int), 0, ny - 1)
        gj = np.clip(np.round((lx - xs[0]) / cell).astype(int), 0, nx - 1)
        on = keep[gi, gj] & ~edge[gi, gj]
        bx = towel.center[0] + c * lx - s * ly
        by = towel.center[1] + s * lx + c * ly
        pts = np.stack([bx, by, top[gi, gj]], axis=1)[on]
        cr["crest"] = pts
        wr.append(cr)

    return TowelSurface(
        vertices=verts,
        triangles=tris,
        xs=xs,
        ys=ys,
        top=top,
        support=S.astype(np.float32),
        keep=keep,
        covers=covers,
        wrinkles=wr,
    )


def mesh_surface(towel: Towel) -> TowelSurface:
    """The surface of a towel given as a cloth mesh (``towel.mesh``), as a :class:`TowelSurface`.

    The mesh is the mid-surface of vertex spheres of radius ``thickness / 2``; it is lifted
    by that radius along z, so that what is drawn is the top of the cloth (as the grid
    towel's ``top``; a slanted part is off by a fraction of the radius). Vertices below
    :data:`CLOTH_FLOOR_M` after the lift (a cloth pushed into the table by the simulator's
    contact softness) are raised to it. Any triangle soup is fine (non-manifold,
    self-intersecting, degenerate triangles): only rays are cast at it.
    ``covers`` is left empty (:func:`mgbt.sim.render.cloth_covers` fills it); ``wrinkles``
    is empty (a simulated cloth has no parametric ridges).

    Raises:
        ValueError: vertices not (V, 3) finite, triangles not (T, 3) integer indices below V.
    """
    if towel.mesh is None:
        raise ValueError("towel has no mesh")
    v = np.asarray(towel.mesh[0], dtype=np.float64)
    t = np.asarray(towel.mesh[1])
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"towel mesh: vertices must be a finite (V, 3) array, got shape {v.shape}")
    if t.size == 0:
        t = t.reshape(0, 3).astype(np.int32)
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"towel mesh: triangles must be an integer (T, 3) array, got {t.dtype} {t.shape}")
    if t.size and (t.min() < 0 or t.max() >= len(v)):
        raise ValueError(f"towel mesh: triangle indices must lie in [0, {len(v)})")
    z = np.maximum(v[:, 2] + 0.5 * towel.thickness, CLOTH_FLOOR_M)
    verts = np.stack([v[:, 0], v[:, 1], z], axis=1).astype(np.float32)
    top = verts[None, :, 2].copy()
    return TowelSurface(
        vertices=verts,
        triangles=t.astype(np.int32),
        xs=np.zeros(0),
        ys=np.zeros(0),
        top=top,
        support=np.zeros_like(top),
        keep=np.ones(top.shape, bool),
    )
