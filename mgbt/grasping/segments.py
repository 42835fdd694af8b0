"""What stands on the table: above-table regions, and which of them are cloth.

Towels are seen, not assumed. The points above the table inside the workspace are
rasterised on a ``(u, v)`` grid of ``towel.cloth.cell_m`` cells (the highest point of each
cell), closed over one cell (a sensor's one-cell gaps) and split into 8-connected regions.
A region is **cloth** when, outside the footprints of the covered shapes detected on it
(a towel is what is left around what it covers):

* it is wide: at least ``min_area_m2`` of it;
* it is thin: its median height is at most ``max_median_height_m``, and its height (95th
  percentile) at most ``max_height_ratio`` of its width (the square root of its area): a
  towel is a sheet, a bowl or a mug is as high as it is wide;
* its edges are low: of its rim cells that border the bare table, at least
  ``min_low_edge_share`` stand at most ``edge_rise_m`` above the height at which a point
  counts as above the table, or at most ``edge_top_fraction`` of the region's height (a
  towel's border is a hem lying on the table, a folded towel's its few layers under a
  higher fold; a box, a can, a mug rises at its rim to its top);
* it holds no bare table inside it: enclosed holes make at most ``max_hole_share`` of
  its filled footprint (a bowl's ring around its bottom is no towel).

A towel lying flat shows only its ridges (its body reads within the above-table height):
when no region is cloth and every region is a thin (``max_median_height_m``), low-rimmed
(``min_low_edge_share``) ridge, one of them ``min_ridge_area_m2`` wide, and nothing else
stands above the table, those ridges are the towel's (``flat_towel_ridges``).

Everything else is **solid**. The features are measured on real camera frames and the
project's scenes (docs/cameras.md#towels-seen-not-assumed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.geometry import morphology
from mgbt.geometry.components import label8
from mgbt.grasping.records import rounded
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["Segment", "Segmentation", "segment_scene"]

#: The segment grid never has more cells than this (the cell grows instead).
MAX_SEGMENT_CELLS = 1 << 21
#: Regions smaller than this many cells are sensor noise, not segments.
MIN_SEGMENT_CELLS = 8
#: Table points sampled at this pixel stride mark the grid's bare-table cells.
TABLE_STRIDE = 3


@dataclass(frozen=True, eq=False)
class Segment:
    """One connected region above the table.

    Attributes:
        id: its number (0, 1, ... by size, largest first).
        kind: ``"cloth"`` or ``"solid"``.
        ranks: (K,) int64 ranks in ``scene.above_index`` of its points.
        area_m2: its footprint on the table, m^2 (outside covered shapes for the cloth test).
        top: the 95th percentile of its cells' heights, metres.
        median_height: median height of its cells outside covered shapes, metres.
        low_edge_share: share of its rim cells next to bare table that are low.
        hole_share: share of its filled footprint that is enclosed bare table (NaN where the
            earlier tests decided and it was not measured).
        why: one clause saying why it is cloth or not.
    """

    id: int
    kind: str
    ranks: np.ndarray
    area_m2: float
    top: float
    median_height: float
    low_edge_share: float
    hole_share: float
    why: str

    @property
    def n_points(self) -> int:
        return int(len(self.ranks))

    @property
    def is_cloth(self) -> bool:
        return self.kind == "cloth"

    def to_json(self) -> dict:
        return {
            "id": int(self.id),
            "kind": self.kind,
            "n_points": self.n_points,
            "area_m2": rounded(self.area_m2),
            "top": rounded(self.top),
            "median_height": rounded(self.median_height),
            "low_edge_share": rounded(self.low_edge_share),
            "hole_share": rounded(self.hole_share),
            "why": self.why,
        }


@dataclass(frozen=True, eq=False)
class Segmentation:
    """The regions above the table in the workspace.

    Attributes:
        label: (A,) int32 segment id of each above-table point (``above_index`` order),
            -1 outside the workspace or in no segment.
        segments: the segments, by id.
    """

    label: np.ndarray
    segments: tuple[Segment, ...]

    @property
    def cloth(self) -> tuple[Segment, ...]:
        return tuple(s for s in self.segments if s.is_cloth)

    @property
    def cloth_mask(self) -> np.ndarray:
        """(A,) bool: the above-table points on cloth."""
        ids = np.array([s.id for s in self.cloth], np.int64)
        if len(ids) == 0:
            return np.zeros(len(self.label), bool)
        return np.isin(self.label, ids)

    def cloth_share(self, ranks: np.ndarray) -> float:
        """Share of the points (ranks in ``above_index``) that lie on cloth."""
        ranks = np.asarray(ranks, dtype=np.int64)
        if len(ranks) == 0:
            return 0.0
        lab = self.label[ranks]
        ids = [s.id for s in self.cloth]
        return float(np.isin(lab, ids).mean()) if ids else 0.0

    @staticmethod
    def empty(n_above: int) -> "Segmentation":
        return Segmentation(np.full(n_above, -1, np.int32), ())


def segment_scene(
    scene: PlanningScene,
    inside: np.ndarray,
    cfg: "Config",
    covered_ranks: Sequence[np.ndarray] = (),
    towel_ranks: Sequence[np.ndarray] = (),
) -> Segmentation:
    """Split the above-table points in the workspace into regions; mark the cloth ones.

    Args:
        scene: a valid planning scene.
        inside: (A,) bool, the above-table points in the workspace.
        cfg: reads ``towel.cloth``.
        covered_ranks: per covered shape detected, the ranks (in ``above_index``) of its
            points; their cells are left out of the cloth test.
        towel_ranks: per towel-class detection, the ranks of the points in its box: a thin
            region holding ``towel.cloth.detected_share`` of its points in them is cloth.

    Returns:
        A :class:`Segmentation`.
    """
    n_above = scene.n_above
    if not scene.valid or n_above == 0 or not np.any(inside):
        return Segmentation.empty(n_above)
    cc = cfg.towel.cloth
    sel = np.flatnonzero(inside)
    uvh = scene.uvh_above if len(sel) == n_above else scene.uvh_above[sel]  # no copy when all are inside
    lo = np.array([float(uvh[:, 0].min()), float(uvh[:, 1].min())]) - 2 * cc.cell_m
    hi = np.array([float(uvh[:, 0].max()), float(uvh[:, 1].max())]) + 2 * cc.cell_m
    cell = float(cc.cell_m)
    while ((hi[0] - lo[0]) / cell + 1) * ((hi[1] - lo[1]) / cell + 1) > MAX_SEGMENT_CELLS:
        cell *= 2.0
    nx, ny = int((hi[0] - lo[0]) / cell) + 1, int((hi[1] - lo[1]) / cell) + 1
    # Bare-table cells: a sample of the points on the plane (|h| within the threshold), of
    # those that can fall on the grid (its cells cover u in (lo - cell, lo + nx * cell)).
    on_plane = np.flatnonzero(scene.on_plane)[::TABLE_STRIDE]
    on_plane = _on_grid_pixels(scene, on_plane, lo - cell, lo + np.array([nx, ny]) * cell)
    table_uv = scene.table_coords(on_plane, axes=2) if len(on_plane) else np.zeros((0, 2), np.float32)
    ix = np.clip(((uvh[:, 0] - lo[0]) / cell).astype(np.int64), 0, nx - 1)
    iy = np.clip(((uvh[:, 1] - lo[1]) / cell).astype(np.int64), 0, ny - 1)
    flat = iy * nx + ix
    hmax = np.zeros(ny * nx, np.float32)
    np.maximum.at(hmax, flat, uvh[:, 2])
    hmax = hmax.reshape(ny, nx)
    occ = np.zeros(ny * nx, bool)
    occ[flat] = True
    occ = occ.reshape(ny, nx)
    table = np.zeros((ny, nx), bool)
    if len(table_uv):
        fx = (table_uv[:, 0] - lo[0]) / cell
        fy = (table_uv[:, 1] - lo[1]) / cell
        # int() truncates toward zero: it lands in [0, n) exactly when -1 < f < n (never NaN)
        ok = (fx > -1) & (fx < nx) & (fy > -1) & (fy < ny)
        table.reshape(-1)[fy[ok].astype(np.int64) * nx + fx[ok].astype(np.int64)] = True
    table &= ~occ
    covered = np.zeros(ny * nx, bool)
    rank_pos = np.full(n_above, -1, np.int64)
    rank_pos[sel] = np.arange(len(sel))
    for r in covered_ranks:
        p = rank_pos[np.asarray(r, dtype=np.int64)]
        covered[flat[p[p >= 0]]] = True
    covered = covered.reshape(ny, nx)
    closed = occ | morphology.close(occ)
    lab, n = label8(closed)
    point_seg = lab.reshape(-1)[flat]  # 1..n
    counts = np.bincount(lab[occ], minlength=n + 1)
    order = [j for j in np.argsort(-counts[1:], kind="stable") + 1 if counts[j] >= MIN_SEGMENT_CELLS]
    label = np.full(n_above, -1, np.int32)
    segments: list[Segment] = []
    ridges: list[bool] = []  # each region: thin and low-rimmed, as a towel's ridge is
    low_edge = float(scene.above_table_m + cc.edge_rise_m)
    # each label's bounding rows and columns
    ly, lx = np.nonzero(lab)
    lv = lab[ly, lx]
    y_lo = np.full(n + 1, ny, np.int64)
    y_hi = np.zeros(n + 1, np.int64)
    x_lo = np.full(n + 1, nx, np.int64)
    x_hi = np.zeros(n + 1, np.int64)
    np.minimum.at(y_lo, lv, ly)
    np.maximum.at(y_hi, lv, ly + 1)
    np.minimum.at(x_lo, lv, lx)
    np.maximum.at(x_hi, lv, lx + 1)
    in_towel_box = None
    if len(towel_ranks) and cc.detected_share is not None:
        in_towel_box = np.zeros(n_above, bool)
        for r in towel_ranks:
            in_towel_box[np.asarray(r, dtype=np.int64)] = True
    by_seg = np.argsort(point_seg, kind="stable")
    starts = np.searchsorted(point_seg[by_seg], np.arange(n + 2))
    for new_id, j in enumerate(order):
        # one cell of padding around the segment's box, for its rim and its holes
        y0, y1 = max(int(y_lo[j]) - 1, 0), min(int(y_hi[j]) + 1, ny)
        x0, x1 = max(int(x_lo[j]) - 1, 0), min(int(x_hi[j]) + 1, nx)
        seg = lab[y0:y1, x0:x1] == j
        cells = seg & occ[y0:y1, x0:x1]
        free = cells & ~covered[y0:y1, x0:x1]
        h = hmax[y0:y1, x0:x1]
        top = float(np.percentile(h[cells], 95))
        area = float(free.sum()) * cell * cell
        med = float(np.median(h[free])) if free.any() else top
        top_free = float(np.percentile(h[free], 95)) if free.any() else top
        rim = cells & morphology.dilate(table[y0:y1, x0:x1] & ~seg, cross=True)
        rim_h = h[rim]
        low_here = max(low_edge, float(cc.edge_top_fraction) * top)
        low = float((rim_h <= low_here).mean()) if len(rim_h) else 0.0
        ranks = sel[by_seg[starts[j] : starts[j + 1]]]  # ascending: a stable sort of ascending sel
        hole = float("nan")  # measured only where it decides (the last test)
        why = _detected_towel(in_towel_box, ranks, med, cc)
        if why is None:
            why = _cloth_test(area, med, top_free, low, len(rim_h), cc)
        if why is None:
            filled = morphology.fill_holes(seg)
            hole = float((filled & ~seg).sum()) / float(max(filled.sum(), 1))
            why = _hole_test(area, med, low, hole, cc)
        kind = "cloth" if why.startswith("cloth") else "solid"
        label[ranks] = new_id
        segments.append(Segment(new_id, kind, ranks, area, top, med, low, hole, why))
        ridges.append(len(rim_h) > 0 and low >= cc.min_low_edge_share and med <= cc.max_median_height_m)
    return Segmentation(label, tuple(_flat_towel(segments, ridges, cc)))


def _on_grid_pixels(scene: PlanningScene, index: np.ndarray, uv_lo: np.ndarray, uv_hi: np.ndarray) -> np.ndarray:
    """The points of ``index`` (K,) on the table plane whose image pixel may hold a point with
    ``(u, v)`` in the box ``uv_lo .. uv_hi`` (2,) and ``|h|`` within the above-table height:
    those inside the pixel bounding box of that 3D box's image, grown by a pixel. The rest
    cannot fall on the segment grid, and their table coordinates are not worth forming."""
    h, w = scene.shape
    t = float(scene.above_table_m)
    corners = np.array([[u, v, z] for u in (uv_lo[0], uv_hi[0]) for v in (uv_lo[1], uv_hi[1]) for z in (-t, t)])
    cam = scene.to_camera(corners)
    if len(index) == 0 or not np.all(cam[:, 2] > 1e-6):  # the box reaches behind the camera
        return index
    px = cam @ np.asarray(scene.K, dtype=np.float64).T
    px = px[:, :2] / px[:, 2:3]
    c0, r0 = np.floor(px.min(axis=0)) - 1.0
    c1, r1 = np.ceil(px.max(axis=0)) + 1.0
    c0, r0, c1, r1 = max(c0, 0.0), max(r0, 0.0), min(c1, w - 1.0), min(r1, h - 1.0)
    if (c1 - c0 + 1) * (r1 - r0 + 1) > 0.7 * h * w:  # nearly the whole image: test nothing
        return index
    if c1 < c0 or r1 < r0:
        return index[:0]
    flat = scene.pixels[index]
    keep = (flat >= int(r0) * w) & (flat < (int(r1) + 1) * w)
    col = flat % w
    keep &= (col >= int(c0)) & (col <= int(c1))
    return index[keep]


def _flat_towel(segments: list[Segment], ridges: list[bool], cc) -> list[Segment]:
    """A towel lying flat shows only its ridges: its body reads within the above-table height,
    and each ridge is too small a region for the cloth test. When no region is cloth and every
    region above the table is such a thin, low-rimmed ridge (nothing stands there: no object),
    with one of at least ``min_ridge_area_m2``, they are the towel's (``flat_towel_ridges``)."""
    if not cc.flat_towel_ridges or not segments or any(sg.kind == "cloth" for sg in segments) or not all(ridges):
        return segments
    if max(sg.area_m2 for sg in segments) < cc.min_ridge_area_m2:
        return segments
    why = f"cloth: {len(segments)} thin low-rimmed ridge{'s' * (len(segments) != 1)} and nothing else above the table (a towel lying flat)"
    return [replace(sg, kind="cloth", why=why) for sg in segments]


def _detected_towel(in_towel_box: np.ndarray | None, ranks: np.ndarray, median: float, cc) -> str | None:
    """``"cloth: ..."`` when the detector's towel boxes hold ``detected_share`` of a thin
    region's points (positive evidence: a flat towel's ridges, a towel filling the view, its
    shape no longer matters), else None (the geometric tests decide)."""
    if in_towel_box is None or len(ranks) == 0 or median > cc.max_median_height_m:
        return None
    share = float(np.count_nonzero(in_towel_box[ranks])) / len(ranks)
    if share < cc.detected_share:
        return None
    return f"cloth: {share:.0%} of it in the detector's towel boxes, median height {median * 1e3:.0f} mm"


def _cloth_test(area: float, median: float, top: float, low: float, n_rim: int, cc) -> str | None:
    """Why a region is solid (``"solid: ..."``) by its size, height and rim, or None when it
    passes those (then :func:`_hole_test` decides)."""
    if area < cc.min_area_m2:
        return f"solid: {area * 1e4:.0f} cm2 outside covered shapes, under {cc.min_area_m2 * 1e4:.0f}"
    if median > cc.max_median_height_m:
        return f"solid: median height {median * 1e3:.0f} mm, over {cc.max_median_height_m * 1e3:.0f}"
    ratio = top / float(np.sqrt(area))
    if ratio > cc.max_height_ratio:
        return f"solid: {top * 1e3:.0f} mm high on {np.sqrt(area) * 1e2:.0f} cm wide ({ratio:.2f} > {cc.max_height_ratio:g}): no sheet"
    if n_rim and low < cc.min_low_edge_share:  # no rim by the bare table (it fills the view): not judged
        return f"solid: {low:.0%} of its rim is low, under {cc.min_low_edge_share:.0%}"
    return None


def _hole_test(area: float, median: float, low: float, hole: float, cc) -> str:
    """Why a region that passed :func:`_cloth_test` is cloth, or solid as a ring."""
    if hole > cc.max_hole_share:
        return f"solid: {hole:.0%} of it is bare table inside it (a ring), over {cc.max_hole_share:.0%}"
    return f"cloth: {area * 1e4:.0f} cm2, median height {median * 1e3:.0f} mm, {low:.0%} of its rim low"
