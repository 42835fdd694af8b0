"""Wrinkles: the convex ridges of a towel's surface (paper §IV-B), found in a ``(u, v)`` height
map of the free above-table points (see :mod:`mgbt.grasping.towel` for the method and its
parameters): prominence over a normalised Gaussian surface, 8-connected ridge components
split where neighbouring wrinkles merge at their feet (:func:`split_ridges`), ranked by
prominence, size and elongation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING
from dataclasses import replace

import numpy as np

from mgbt.geometry.pca import pca2d
from mgbt.grasping.records import Wrinkle
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

#: The height map never has more cells than this; beyond it the cell grows (doubling)
#: instead. Any real view fits (4 m x 4 m at 4 mm cells); absurd inputs (flying pixels
#: metres away, a wrong K) would otherwise ask for tens of GB.
MAX_HEIGHTMAP_CELLS = 1 << 20
#: A ridge component is raised in at most this many levels (real ones need about 30).
MAX_SPLIT_LEVELS = 500

_STRUCT8 = np.ones((3, 3), bool)


class _LazyNdimage:
    """``scipy.ndimage``, imported on first use: it costs about 0.15 s at start, and only the
    towel branches need it (a rigid scene is planned without it)."""

    def __getattr__(self, name: str):
        from scipy import ndimage as _nd

        return getattr(_nd, name)


ndimage = _LazyNdimage()


class HeightMap:
    """The towel surface on a ``(u, v)`` grid (see the module docstring).

    Attributes:
        origin: (2,) lower corner; cell: side; shape: (ny, nx).
        count: (ny, nx) points per cell; height: (ny, nx) smoothed mean height (NaN empty);
        surface: (ny, nx) the local surface at ``smooth_m``; prominence = height - surface.
        cell_of: (P,) flat cell of each input point.
    """

    def __init__(self, uvh: np.ndarray, cell: float, smooth_m: float) -> None:
        uv = uvh[:, :2].astype(np.float64)
        h = uvh[:, 2].astype(np.float64)
        pad = 2
        lo = np.array([uv[:, 0].min(), uv[:, 1].min()])
        hi = np.array([uv[:, 0].max(), uv[:, 1].max()])
        while True:
            self.origin = lo - pad * cell
            span = hi - self.origin
            nx, ny = int(span[0] / cell) + 1 + pad, int(span[1] / cell) + 1 + pad
            if nx * ny <= MAX_HEIGHTMAP_CELLS:
                break
            cell *= 2.0
        self.cell = float(cell)
        self.shape = (ny, nx)
        ix = np.clip(((uv[:, 0] - self.origin[0]) / cell).astype(np.int64), 0, nx - 1)
        iy = np.clip(((uv[:, 1] - self.origin[1]) / cell).astype(np.int64), 0, ny - 1)
        self.cell_of = iy * nx + ix
        cnt = np.bincount(self.cell_of, minlength=nx * ny).reshape(ny, nx).astype(np.float64)
        tot = np.bincount(self.cell_of, weights=h, minlength=nx * ny).reshape(ny, nx)
        occ = cnt > 0
        mean = np.where(occ, tot / np.maximum(cnt, 1), 0.0)
        occf = occ.astype(np.float64)
        # One-cell smoothing against sensor noise, then the local surface.
        w1 = ndimage.gaussian_filter(occf, 1.0, mode="constant", truncate=2.0)
        s1 = ndimage.gaussian_filter(mean * occf, 1.0, mode="constant", truncate=2.0)
        height = np.where(occ, s1 / np.maximum(w1, 1e-12), np.nan)
        sig = max(smooth_m / cell, 1.0)
        hz = np.where(occ, height, 0.0)
        w2 = ndimage.gaussian_filter(occf, sig, mode="constant", truncate=3.0)
        s2 = ndimage.gaussian_filter(hz, sig, mode="constant", truncate=3.0)
        self.count = cnt
        self.occupied = occ
        self.height = height
        self.surface = np.where(occ, s2 / np.maximum(w2, 1e-12), np.nan)
        self.prominence = np.where(occ, height - self.surface, np.nan)

    def cell_center(self, flat: np.ndarray) -> np.ndarray:
        """(K,) flat cells -> (K, 2) ``(u, v)`` cell centres."""
        ny, nx = self.shape
        iy, ix = np.divmod(np.asarray(flat, dtype=np.int64), nx)
        return self.origin + (np.stack([ix, iy], axis=1) + 0.5) * self.cell

    def cell_at(self, uv: np.ndarray) -> int:
        """Flat cell of a point ``(u, v)``, or -1 outside the map."""
        ny, nx = self.shape
        ix = int(np.floor((uv[0] - self.origin[0]) / self.cell))
        iy = int(np.floor((uv[1] - self.origin[1]) / self.cell))
        if not (0 <= ix < nx and 0 <= iy < ny):
            return -1
        return iy * nx + ix


def _component_wrinkles(
    scene: PlanningScene,
    hm: HeightMap,
    uvh: np.ndarray,
    labels: np.ndarray,
    n_labels: int,
    kind: str,
    cfg: "Config",
) -> list[Wrinkle]:
    wc = cfg.towel.wrinkle
    if n_labels == 0:
        return []
    lab_pt = labels.ravel()[hm.cell_of]
    n_pts = np.bincount(lab_pt, minlength=n_labels + 1)
    n_cells = np.bincount(labels.ravel(), minlength=n_labels + 1)
    prom = np.nan_to_num(hm.prominence.ravel(), nan=0.0)
    prom_sum = np.bincount(labels.ravel(), weights=prom, minlength=n_labels + 1)
    prom_max = ndimage.maximum(prom.reshape(hm.shape), labels, index=np.arange(1, n_labels + 1))
    order = np.argsort(lab_pt.astype(np.uint16) if n_labels < 65536 else lab_pt, kind="stable")  # radix sort
    bounds = np.concatenate(([0], np.cumsum(n_pts)))
    out: list[Wrinkle] = []
    for k in range(1, n_labels + 1):
        if n_pts[k] < scene.scaled_count(wc.min_points):
            continue
        sel = order[bounds[k] : bounds[k + 1]]
        uv = uvh[sel, :2].astype(np.float64)
        p = pca2d(uv)
        t = (uv - p.mean) @ p.axes.T
        ext = t.max(axis=0) - t.min(axis=0)
        centre = p.mean
        cell = hm.cell_at(centre)
        if cell < 0 or labels.ravel()[cell] != k:  # curved wrinkle: snap onto it
            j = int(np.argmin(((uv - p.mean) ** 2).sum(axis=1)))
            centre = uv[j]
            cell = hm.cell_at(centre)
        centre = _onto_crest(hm, labels, k, centre, p.axes[1], 0.5 * float(ext[1]))
        cell = hm.cell_at(centre)
        crest = float(hm.height.ravel()[cell]) if cell >= 0 and hm.occupied.ravel()[cell] else float(np.median(uvh[sel, 2]))
        mean_prom = float(prom_sum[k] / max(n_cells[k], 1))
        elong = p.elongation
        score = max(mean_prom, 0.0) * float(np.sqrt(n_pts[k])) * float(np.sqrt(min(elong, 4.0)))
        out.append(
            Wrinkle(
                id=0,
                kind=kind,
                n_points=int(n_pts[k]),
                n_cells=int(n_cells[k]),
                center=scene.to_camera(np.array([centre[0], centre[1], crest])),
                center_uv=np.asarray(centre, dtype=np.float64),
                crest_height=crest,
                axis_uv=p.axes[0],
                length=float(ext[0]),
                width=float(ext[1]),
                prominence=float(prom_max[k - 1]),
                mean_prominence=mean_prom,
                elongation=float(elong),
                score=float(score),
            )
        )
    return out


def _onto_crest(hm: HeightMap, labels: np.ndarray, k: int, centre: np.ndarray, across: np.ndarray, half: float) -> np.ndarray:
    """Move ``centre`` across the wrinkle (along ``across``, at most ``half``) to its highest cell.

    The PCA centre lies on the crest of a symmetric ridge, but a tilted camera sees one
    flank of a ridge and not the other, which pulls the PCA centre toward the camera.
    """
    step = 0.5 * hm.cell
    n = int(half / step)
    if n == 0:
        return centre
    offs = np.arange(-n, n + 1) * step
    pts = centre + offs[:, None] * across
    ny, nx = hm.shape
    ix = np.floor((pts[:, 0] - hm.origin[0]) / hm.cell).astype(np.int64)
    iy = np.floor((pts[:, 1] - hm.origin[1]) / hm.cell).astype(np.int64)
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    flat = np.where(ok, iy * nx + ix, 0)
    ok &= labels.ravel()[flat] == k
    if not ok.any():
        return centre
    h = np.where(ok, np.nan_to_num(hm.height.ravel()[flat], nan=-np.inf), -np.inf)
    best = np.flatnonzero(h >= h.max() - 1e-4)  # a flat crest: its middle
    return pts[int(best[len(best) // 2])]


def split_ridges(prominence: np.ndarray, count: np.ndarray, t0: float, step: float, min_points: int) -> tuple[np.ndarray, int]:
    """Ridge regions of a prominence map, split where wrinkles merge (a component tree).

    The cells at least ``t0`` prominent form 8-connected components. Each component is
    raised ``step`` by ``step``: when it falls apart into two or more parts holding
    ``min_points`` points each (``count`` = points per cell), every part is split
    further the same way; a component that never splits is one wrinkle (all its cells).
    Neighbouring wrinkles that touch at their feet so become separate wrinkles, each
    the region around its own crest.

    Args:
        prominence: (ny, nx) float, NaN where empty.
        count: (ny, nx) points per cell.
        t0, step: metres.
        min_points: points a part needs to count.

    Returns:
        ``(labels (ny, nx) int32, 0 = no wrinkle, n)``.
    """
    P = np.nan_to_num(prominence, nan=-np.inf)
    labels0, n0 = ndimage.label(P >= t0, structure=_STRUCT8)
    out = np.zeros(P.shape, np.int32)
    n_out = 0
    stack = []
    for k, sl in enumerate(ndimage.find_objects(labels0), start=1):
        if sl is not None:
            stack.append((sl, labels0[sl] == k, t0))
    while stack:
        sl, mask, t = stack.pop()
        sub_p, sub_c = P[sl], count[sl]
        top = float(sub_p[mask].max())
        parts = None
        dt = max(step, (top - t) / MAX_SPLIT_LEVELS)  # a tower of flying pixels: not 10^4 levels
        tt = t + dt
        while tt <= top:
            lab, n = ndimage.label(mask & (sub_p >= tt), structure=_STRUCT8)
            if n == 0:
                break
            pts = np.bincount(lab.ravel(), weights=sub_c.ravel(), minlength=n + 1)
            big = [i for i in range(1, n + 1) if pts[i] >= min_points]
            if len(big) >= 2:
                parts = (lab, big, tt)
                break
            if not big:
                break
            tt += dt
        if parts is None:
            n_out += 1
            out[sl][mask] = n_out
            continue
        lab, big, tt = parts
        for i in big:
            stack.append((sl, lab == i, tt))
    return out, n_out


def find_wrinkles(scene: PlanningScene, uvh: np.ndarray, cfg: "Config") -> tuple[list[Wrinkle], HeightMap | None]:
    """Ridges of the surface of the points ``uvh`` (P, 3) table coordinates, best first.

    Returns:
        ``(wrinkles ranked by score with ids 0.., the height map)`` (``[], None`` when
        there are fewer than ``wrinkle.min_points`` points).
    """
    wc = cfg.towel.wrinkle
    if len(uvh) < scene.scaled_count(wc.min_points):
        return [], None
    hm = HeightMap(uvh, wc.grid_m, wc.smooth_m)
    prom = np.where(hm.occupied, hm.prominence, np.nan)
    step = max(0.5 * wc.min_prominence_m, 1e-3)
    labels, n = split_ridges(prom, hm.count, wc.min_prominence_m, step, scene.scaled_count(wc.min_points))
    ws = _component_wrinkles(scene, hm, uvh, labels, n, "ridge", cfg)
    ws.sort(key=lambda w: (-w.score, w.center_uv[0], w.center_uv[1]))
    return [replace(w, id=i) for i, w in enumerate(ws)], hm


def _highest_patches(
    scene: PlanningScene, hm: HeightMap, uvh: np.ndarray, cfg: "Config", limit: int, keep_out: np.ndarray | None = None
) -> list[Wrinkle]:
    """Fallback candidates: the highest free patches, highest first (up to ``limit``).

    ``keep_out`` (ny, nx) bool marks cells too near an excluded region to hold a grasp.
    """
    wc = cfg.towel.wrinkle
    ok = hm.occupied if keep_out is None else hm.occupied & ~keep_out
    h = np.where(ok, hm.height, -np.inf)
    out: list[Wrinkle] = []
    taken = np.zeros(hm.shape, bool)
    for _ in range(4 * limit):  # small patches (noise spikes) are skipped, not counted
        if len(out) >= limit:
            break
        hh = np.where(taken, -np.inf, h)
        top = int(np.argmax(hh))
        if not np.isfinite(hh.ravel()[top]):
            break
        near = ok & ~taken & (h >= hh.ravel()[top] - max(wc.min_prominence_m, 1e-4))
        labels, _ = ndimage.label(near, structure=_STRUCT8)
        k = labels.ravel()[top]
        comp = labels == k
        taken |= comp
        if float(hm.count[comp].sum()) < scene.scaled_count(wc.min_points):  # a spike, not a patch
            continue
        lab = comp.astype(np.int32)
        ws = _component_wrinkles(scene, hm, uvh, lab, 1, "highest", cfg)
        if not ws:  # fewer than min_points: a spike, not a patch
            continue
        w = ws[0]
        out.append(replace(w, score=float(w.crest_height)))
    return out
