"""Towel grasps on wrinkles, with the covered objects excluded (paper §III-C, §IV-B).

**Exclusion** (``exclude=True`` and ``towel.exclusion``; the reference policy excludes
when covered shapes were detected): the paper's C(sob) are the points in the covered
shapes' boxes, C'(rob) those in the rigid boxes grown 1.5x in w_r and h_r; the free
region is C minus (C(sob) U C'(rob)) (docs/paper.md#readings: the paper's ``C ∩ C(sob) ∩ C'(rob)``
means the cloud minus those regions). A region here is the lifted 3D box's footprint
on the table grown by ``covered_expand`` / ``rigid_expand`` in length and width; every
above-table point over it is removed whatever its height (the gripper comes from
above). A detection that could not be lifted is cast onto the table through its 2D
box. No grasp is placed whose gripper footprint (both fingers and the gap between
them, ``opening + 2 thickness`` by ``finger_width``) comes within
``exclusion_margin_m`` of a region. Regions computed once (the tree's ExcludeCovered
leaf: :func:`exclusion_regions` + :func:`excluded_mask`, which records each region's
points) are handed to :func:`towel_grasp` as ``regions`` and not computed again.

**Wrinkles** (convex ridges of the towel surface): the free above-table points are
rasterised into a ``(u, v)`` height map of ``wrinkle.grid_m`` cells (mean height per
cell, smoothed over one cell against noise); the local surface is a normalised
Gaussian smoothing at ``wrinkle.smooth_m`` (empty cells do not pull it down, so a
towel's edge is no ridge); the prominence is the height above it. Cells at least
``min_prominence_m`` prominent form 8-connected components, split where neighbouring
wrinkles merge at their feet (:func:`split_ridges`: a component raised step by step
that falls apart into parts of ``min_points`` points becomes those parts). A wrinkle
needs ``min_points`` points; wrinkles rank by
``mean prominence * sqrt(points) * sqrt(min(elongation, 4))``.

**Grasp** (the paper: the PCA centre of the wrinkle's points, the gripper turned by the
wrinkle's PCA angle): at the PCA centre (for a curved wrinkle whose centre misses it,
the wrinkle's point nearest the centre), moved across the wrinkle onto its crest (a
tilted camera sees one flank of a ridge only, which pulls the PCA centre off the
crest); closing across the wrinkle's main direction; opening ``g_w = towel.opening_m``;
``press_depth_m`` below the local crest, never below the table. No collision test (the
towel adapts to the gripper). The best wrinkle clear of the regions wins; rejected ones
are recorded with the reason, and at most ``wrinkle.max_wrinkles`` clear ones.

**No ridge** (``towel.fallback: highest``, the default; not in the paper): the highest
free patch (the cells within ``min_prominence_m`` of the highest cell that can hold a
clear grasp, connected to it, with ``min_points`` points) is grasped the same way, so a
flat towel is still picked; ``fallback: none`` gives no grasp. With fewer than
``min_points`` points above the table: no grasp, "nothing above the table".
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.geometry import rbox as rb
from mgbt.geometry.box3d import box_from_table_frame
from mgbt.geometry.pca import canonical_direction2d, pca2d
from mgbt.grasping.records import ExcludedRegion, Grasp, LiftedObject, TowelResult, Wrinkle, make_grasp
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = [
    "exclusion_regions",
    "excluded_mask",
    "find_wrinkles",
    "towel_grasp_for_wrinkle",
    "towel_grasp",
    "rects_overlap",
    "HeightMap",
]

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


# --------------------------------------------------------------------------- 2D rectangles


def _rect_corners(center: np.ndarray, axis: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(4, 2) corners of a rectangle: centre (2,), unit axis (2,), half extents (2,)."""
    a = np.asarray(axis, dtype=np.float64)
    b = np.array([-a[1], a[0]])
    s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    return np.asarray(center, dtype=np.float64) + (s[:, :1] * half[0]) * a + (s[:, 1:] * half[1]) * b


def rects_overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2); touching counts as overlap."""
    for poly in (p, q):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]])
            if not np.any(n):
                continue
            pp, qq = p @ n, q @ n
            if pp.max() < qq.min() - 1e-12 or qq.max() < pp.min() - 1e-12:
                return False
    return True


# --------------------------------------------------------------------------- exclusion


def exclusion_regions(scene: PlanningScene, objects: Sequence[LiftedObject], cfg: "Config") -> list[ExcludedRegion]:
    """C(sob) and C'(rob) as footprints on the table (n_points left 0; see :func:`excluded_mask`).

    Covered objects' boxes grow by ``towel.covered_expand``, rigid ones by
    ``towel.rigid_expand`` (length and width). A liftable object uses its 3D box; an
    unliftable one its 2D box cast onto the table plane (``h = 0``).
    """
    tc = cfg.towel
    out: list[ExcludedRegion] = []
    if not scene.valid:
        return out
    for o in objects:
        if not o.active:  # ignored: outside the workspace, no towel around it, on a towel
            continue
        f = float(tc.covered_expand if o.covered else tc.rigid_expand)
        kind = "covered" if o.covered else "rigid"
        if o.liftable and o.box is not None:
            center_uv, axis, length, width, top, source = o.center_uv, o.axis_uv, o.length, o.width, o.top, "box3d"
        else:
            corners_px = rb.corners(np.asarray(o.rbox, dtype=np.float64))
            q = scene.pixel_rays_on_plane(corners_px, 0.0)
            if not np.all(np.isfinite(q)):
                continue
            fit = rb.min_area_box(q[:, :2])
            c, s = rb.cos_sin_deg(fit[4])
            center_uv = fit[:2]
            axis = canonical_direction2d(np.array([float(c), float(s)]))
            length, width, top, source = float(fit[2]), float(fit[3]), 0.0, "rbox"
        length, width = length * f, width * f
        box = box_from_table_frame(
            scene.origin, scene.basis, np.array([center_uv[0], center_uv[1], 0.5 * top]), axis, np.array([length, width, top])
        )
        fp = _rect_corners(center_uv, axis, np.array([0.5 * length, 0.5 * width]))
        out.append(ExcludedRegion(o.index, o.class_id, kind, f, box, fp, source, 0))
    return out


def _points_in_footprint(scene: PlanningScene, fp: np.ndarray) -> np.ndarray:
    """Grid-entry indices of the above-table points whose (u, v) lies in the quad ``fp`` (4, 2)."""
    grid = scene.grid
    assert grid is not None
    lo, hi = fp.min(axis=0) - 1e-4, fp.max(axis=0) + 1e-4
    cand = grid.candidates(lo[0], hi[0], lo[1], hi[1])
    if len(cand) == 0:
        return cand
    c = fp.mean(axis=0)
    a = fp[1] - fp[0]
    la = float(np.hypot(*a))
    b = fp[3] - fp[0]
    lb = float(np.hypot(*b))
    if la <= 0 or lb <= 0:
        return cand[:0]
    a, b = a / la, b / lb
    d = grid.uvh[cand, :2].astype(np.float64) - c
    inside = (np.abs(d @ a) <= 0.5 * la) & (np.abs(d @ b) <= 0.5 * lb)
    return cand[inside]


def excluded_mask(scene: PlanningScene, regions: list[ExcludedRegion]) -> tuple[np.ndarray, list[ExcludedRegion]]:
    """Mark the grid entries (above-table points, grid order) inside any region.

    A region counted before (``point_index`` set, e.g. by an earlier call) is not
    counted again.

    Returns:
        ``(removed (A,) bool over scene.grid entries, regions with n_points filled)``.
    """
    grid = scene.grid
    n = 0 if grid is None else len(grid.uvh)
    removed = np.zeros(n, bool)
    filled = []
    for r in regions:
        if n == 0:
            filled.append(r)
            continue
        sel = r.point_index if r.point_index is not None else _points_in_footprint(scene, r.footprint_uv)
        removed[sel] = True
        filled.append(replace(r, n_points=int(len(sel)), point_index=sel))
    return removed, filled


# --------------------------------------------------------------------------- wrinkles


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


# --------------------------------------------------------------------------- grasp


def towel_grasp_for_wrinkle(scene: PlanningScene, w: Wrinkle, cfg: "Config") -> Grasp:
    """The grasp on a wrinkle: centre, across its main direction, g_w, pressed in."""
    axis3 = scene.direction(np.array([-w.axis_uv[1], w.axis_uv[0]]))  # across the wrinkle
    hgt = max(w.crest_height - cfg.towel.press_depth_m, 0.0)
    pos = scene.to_camera(np.array([w.center_uv[0], w.center_uv[1], hgt]))
    return make_grasp(pos, axis3, scene.basis, cfg.towel.opening_m, kind="towel")


def _wrinkle_footprint_uv(w: Wrinkle, cfg: "Config") -> np.ndarray:
    """(4, 2) table-plane footprint of the grasp on ``w`` (same as :func:`_grasp_footprint_uv`)."""
    gc = cfg.gripper
    across = np.array([-w.axis_uv[1], w.axis_uv[0]])
    half = np.array([0.5 * cfg.towel.opening_m + gc.finger_thickness_m, 0.5 * gc.finger_width_m])
    return _rect_corners(w.center_uv, across, half)


def _grasp_footprint_uv(scene: PlanningScene, g: Grasp, cfg: "Config") -> np.ndarray:
    gc = cfg.gripper
    c = scene.to_table(g.position)[:2]
    a = np.array([float(g.closing_axis @ scene.basis[0]), float(g.closing_axis @ scene.basis[1])])
    a /= np.linalg.norm(a)
    half = np.array([0.5 * g.opening + gc.finger_thickness_m, 0.5 * gc.finger_width_m])
    return _rect_corners(c, a, half)


def _quad_sides(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float]:
    """A rectangle's corners (4, 2) -> ``(centre (2,), side q0->q1 (2,), its length,
    side q0->q3 (2,), its length)``."""
    a = q[1] - q[0]
    b = q[3] - q[0]
    return q.mean(axis=0), a, float(np.hypot(*a)), b, float(np.hypot(*b))


def _keep_out_cells(hm: HeightMap, regions: list[ExcludedRegion], reach: float) -> np.ndarray:
    """(ny, nx) bool: cell centres within ``reach`` of a region's footprint."""
    ny, nx = hm.shape
    out = np.zeros(ny * nx, bool)
    if not regions:
        return out.reshape(ny, nx)
    c = hm.cell_center(np.arange(ny * nx))
    for r in regions:
        m, a, la, b, lb = _quad_sides(r.footprint_uv)
        if la <= 0 or lb <= 0:
            continue
        a, b = a / la, b / lb
        d = c - m
        ea = np.maximum(np.abs(d @ a) - 0.5 * la, 0.0)
        eb = np.maximum(np.abs(d @ b) - 0.5 * lb, 0.0)
        out |= np.hypot(ea, eb) < reach
    return out.reshape(ny, nx)


def _near_region(fp: np.ndarray, regions: list[ExcludedRegion], margin: float) -> ExcludedRegion | None:
    """The first region whose footprint, grown by ``margin``, overlaps the quad ``fp`` (4, 2)."""
    fc = fp.mean(axis=0)
    fr = float(np.max(np.hypot(*(fp - fc).T)))
    for r in regions:
        c, a, la, b, lb = _quad_sides(r.footprint_uv)
        if float(np.hypot(*(fc - c))) > fr + 0.5 * float(np.hypot(la, lb)) + margin * 1.5:
            continue  # too far apart to touch (bounding circles)
        axis = a / la if la > 0 else np.array([1.0, 0.0])
        grown = _rect_corners(c, axis, np.array([0.5 * la + margin, 0.5 * lb + margin]))
        if rects_overlap(fp, grown):
            return r
    return None


def towel_grasp(
    scene: PlanningScene,
    objects: Sequence[LiftedObject],
    cfg: "Config",
    exclude: bool = True,
    regions: Sequence[ExcludedRegion] | None = None,
    allowed: np.ndarray | None = None,
) -> TowelResult:
    """Grasp the towel on its best wrinkle clear of the excluded regions.

    Args:
        scene: the planning scene.
        objects: every lifted detection (covered and rigid); ignored when not excluding.
        cfg: reads ``cfg.towel`` and ``cfg.gripper``.
        exclude: remove C(sob) and C'(rob) first (also needs ``towel.exclusion``).
        regions: the excluded regions already computed (the ExcludeCovered leaf's
            :func:`exclusion_regions` + :func:`excluded_mask`): used as given, not
            computed again from ``objects`` (``exclude`` and ``towel.exclusion`` then do
            not apply; ``()`` = no exclusion). Regions whose points were counted are not
            counted again.
        allowed: (A,) bool over the above-table points (``above_index`` order): only these
            may hold the grasp (the cloth in the workspace, :mod:`mgbt.grasping.perceive`);
            None: every one.

    Returns:
        A :class:`TowelResult`: the grasp (or None and why), every wrinkle considered,
        the excluded regions and how many points they removed.
    """
    tc = cfg.towel
    if not scene.valid:
        return TowelResult(None, None, (), (), 0, 0, f"no planning scene: {scene.reason}")
    if scene.n_above < scene.scaled_count(tc.wrinkle.min_points) or scene.grid is None:
        return TowelResult(None, None, (), (), 0, scene.n_above, "nothing above the table")
    if regions is not None:
        removed, regions = excluded_mask(scene, list(regions))
    elif exclude and tc.exclusion and objects:
        removed, regions = excluded_mask(scene, exclusion_regions(scene, objects, cfg))
    else:
        removed, regions = np.zeros(len(scene.grid.uvh), bool), []
    n_removed = int(removed.sum())
    if allowed is not None:
        # grid entries are sorted by cell; their scene indices map to above_index ranks
        off_cloth = ~np.asarray(allowed, bool)[scene.above_ranks(scene.grid.index)]
        if off_cloth.any():
            removed = removed | off_cloth
            if not np.any(~removed):
                return TowelResult(None, None, (), tuple(regions), n_removed, 0, "no towel in the workspace")
    free_uvh = scene.grid.uvh[~removed] if removed.any() else scene.grid.uvh
    n_free = int(len(free_uvh))
    if n_free < scene.scaled_count(tc.wrinkle.min_points):
        return TowelResult(
            None, None, (), tuple(regions), n_removed, n_free, "every point above the table lies in an excluded region"
        )
    wrinkles, hm = find_wrinkles(scene, free_uvh, cfg)
    margin = float(tc.exclusion_margin_m)
    tried: list[Wrinkle] = []

    def _try(cands: list[Wrinkle]) -> tuple[Grasp | None, Wrinkle | None]:
        """The best candidate clear of the regions; the rejected are recorded, and up to
        ``max_wrinkles`` clear ones (the chosen first, the rest untried)."""
        found: tuple[Grasp | None, Wrinkle | None] = (None, None)
        n_clear = 0
        for w in cands:
            hit = _near_region(_wrinkle_footprint_uv(w, cfg), regions, margin) if regions else None
            if hit is not None:
                tried.append(replace(w, status="rejected", reason=f"within {margin:.3f} m of the excluded region of detection {hit.target}"))
                continue
            if n_clear >= limit:
                continue
            n_clear += 1
            if found[0] is None:
                tried.append(replace(w, status="chosen"))
                found = (towel_grasp_for_wrinkle(scene, w, cfg), tried[-1])
            else:
                tried.append(w)
        return found

    limit = int(tc.wrinkle.max_wrinkles)
    grasp, chosen = _try(wrinkles)
    n_ridges = len(wrinkles)
    if grasp is None and tc.fallback == "highest" and hm is not None:
        gc = cfg.gripper
        # Cells whose grasp could not be clear: nearer a region than the margin plus the
        # gripper footprint's half diagonal are not searched.
        half_diag = float(np.hypot(0.5 * tc.opening_m + gc.finger_thickness_m, 0.5 * gc.finger_width_m))
        keep_out = _keep_out_cells(hm, regions, margin + half_diag) if regions else None
        patches = _highest_patches(scene, hm, free_uvh, cfg, limit, keep_out)
        patches = [replace(w, id=n_ridges + i) for i, w in enumerate(patches)]
        grasp, chosen = _try(patches)
    if grasp is not None and chosen is not None:
        what = "wrinkle" if chosen.kind == "ridge" else "highest free patch (no clear wrinkle)"
        reason = (
            f"towel grasp on the {what} {chosen.id}: {chosen.n_points} points, "
            f"prominence {1000 * chosen.prominence:.1f} mm"
        )
        if regions:
            reason += f", clear of {len(regions)} excluded regions ({n_removed} points removed)"
    elif n_ridges == 0 and tc.fallback == "none":
        reason = "no wrinkle stands out of the towel surface"
    elif regions:
        reason = "no wrinkle or patch is clear of the excluded regions"
    else:
        reason = "no wrinkle with enough points"
    return TowelResult(grasp, chosen, tuple(tried), tuple(regions), n_removed, n_free, reason)
