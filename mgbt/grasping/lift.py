"""Lifting detections: a 2D rotated box -> its 3D points -> a 3D rotated box (paper §III-C).

"The 2D position information of the target is mapped to the 3D point cloud, and 3D
rotated boundary box of the target also helps to isolate it from the background."

For one detection (all in table coordinates ``(u, v, h)``):

1. the points whose pixel centres lie in its rotated box (only the box's bounding
   rectangle is rasterised) and that stand above the table; (not in the paper, off by
   default: ``lift.box_cast_tolerance_m``) of an uncovered class, only those whose ``(u, v)``
   lie where the object the box outlines can stand (:func:`box_cast_mask`);
2. isolation: the occupied ``(u, v)`` cells (about two point spacings) split into
   8-connected parts; a neighbour's points beyond a strip of bare table fall apart
   from the object. The biggest part is kept, with any part at least a quarter its
   size at a similar height (an object cut in two by a band of depth holes);
3. ``top`` = the ``1 - trim_quantile`` quantile of the heights (flying pixels, strays
   of a taller neighbour); higher points are dropped;
4. the main axis by PCA of the occupied cells (PCA of the raw points would lean toward
   the side faces and the nearer, denser rows that a tilted camera sees); for a nearly
   square footprint PCA's axis is noise and the 2D box's angle, cast onto the table, is
   used (``axis_source = "rbox"``);
5. extents along / across the axis: the dense body of the projections
   (:func:`robust_range`: sparse strays and anything beyond a gap are cut), so
   ``length`` (h_r) and ``width`` (w_r) are the footprint's, not the trimmed core's;
   the box stands on the table (height axis = the table normal, extent = ``top``);
   (not in the paper) where, along either axis, the 2D box's centre cast onto the plane at
   half the object's height lies more than ``lift.box_centre_tolerance_m`` (3 mm) from the
   points' centre, the box's is the centre along that axis and the extent grows to hold every
   point (:func:`_box_centred_range`): a lying can seen at a slant shows its near flank and
   hides its far one, so its points lean toward the camera (13 mm at the training camera,
   22 mm at a stereo one, ground-truth boxes); the cast centre does not (parallax widens both
   sides of the cast alike). Cylinder classes only (``classes[i].shape``): a box's top face
   spans its footprint, so its points do not lean, and a 2D box a few millimetres off -- a
   learned detector's -- would only widen an exact extent by twice its error (a 68.6 mm box
   read as 77 mm, beyond the gripper with its margins: 3 of 5 closed-loop tables the learned
   detector left uncleared);
6. (not in the paper) when fewer than ``lift.min_box_coverage`` of the box's pixels read
   above the table -- a dark or shiny object a stereo camera sees as holes, whose few points
   span part of it -- centre, axis and extents are the 2D box's, cast onto the table
   (:func:`rbox_footprint_uv`; ``footprint = "rbox"``; the points still give the top).
   At the training camera every object's points cover about 75 % of its box or more; at a
   wide stereo camera a metre off, 5 of 301 covered under 20 %, and footprints from their
   points gave openings that closed on them (docs/results.md, *What makes another camera
   work*).

Too few points (``cfg.lift.min_points``) -> ``liftable = False`` with a reason.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mgbt.geometry import rbox as rb
from mgbt.geometry.box3d import box_from_table_frame
from mgbt.geometry.components import label8
from mgbt.geometry.pca import canonical_direction2d, pca2d
from mgbt.geometry.polygon import clip_convex, points_in_convex
from mgbt.geometry.stats import median, quantile
from mgbt.grasping.records import LiftedObject
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config
    from mgbt.detections import Detections

__all__ = ["box_cast_mask", "box_point_indices", "lift_detection", "lift_detections", "rbox_footprint_uv", "SQUARE_ELONGATION"]

#: Below this sqrt(lambda1 / lambda2) the footprint counts as square and the main axis
#: comes from the 2D box's angle instead of PCA.
SQUARE_ELONGATION = 1.12
#: Cell of the occupancy grid whose cells the footprint PCA uses, metres.
FOOTPRINT_CELL_M = 0.002
#: A footprint bin is dense when it holds this share of the typical central bin.
DENSE_FRACTION = 0.15
#: Footprint parts whose median heights differ less than this belong to one object.
SAME_HEIGHT_M = 0.01

#: Occupancy grids and histograms never have more cells (bins) than this; beyond it the
#: cell grows instead (only absurd inputs get there: flying pixels metres away, a wrong K).
MAX_CELLS = 1 << 22


def _capped_cell(uv: np.ndarray, cell: float) -> float:
    """``cell``, doubled until the ``(u, v)`` bounding box of ``uv`` (M, 2) spans at most
    :data:`MAX_CELLS` cells."""
    # Column by column: numpy's axis=0 reduction over (M, 2) is several times slower.
    span = np.array([np.ptp(uv[:, 0]), np.ptp(uv[:, 1])]) if len(uv) else np.zeros(2)
    if not np.all(np.isfinite(span)):
        return cell
    while (float(span[0]) / cell + 1.0) * (float(span[1]) / cell + 1.0) > MAX_CELLS:
        cell *= 2.0
    return cell


def box_point_indices(scene: PlanningScene, box: np.ndarray, above_only: bool = True) -> np.ndarray:
    """Scene point indices (int64, ascending by pixel row-major) whose pixel lies in ``box``.

    Args:
        scene: the planning scene.
        box: (5,) rotated box, pixels.
        above_only: keep only the points above the table.

    Returns:
        (K,) int64.
    """
    if above_only:
        return scene.above_index[box_above_ranks(scene, box)]
    r0, c0, window = rb.rbox_pixel_window(np.asarray(box, dtype=np.float64).reshape(5), scene.shape)
    idx = scene.index_map[r0 : r0 + window.shape[0], c0 : c0 + window.shape[1]][window]
    return idx[idx >= 0].astype(np.int64)


def box_above_ranks(scene: PlanningScene, box: np.ndarray) -> np.ndarray:
    """Ranks in ``scene.above_index`` (int64, ascending) of the above-table points whose
    pixel lies in ``box`` (5,): ``above_index[r]`` are the points, ``uvh_above[r]`` their
    table coordinates."""
    return _box_above_ranks_and_pixels(scene, box)[0]


def _box_above_ranks_and_pixels(scene: PlanningScene, box: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`box_above_ranks`, and how many pixels of the image the box covers."""
    if scene.above_map is None:
        return np.zeros(0, np.int64), 0
    r0, c0, window = rb.rbox_pixel_window(np.asarray(box, dtype=np.float64).reshape(5), scene.shape)
    r = scene.above_map[r0 : r0 + window.shape[0], c0 : c0 + window.shape[1]][window]
    return r[r >= 0].astype(np.int64), int(window.sum())


def _rbox_axis_uv(scene: PlanningScene, box: np.ndarray, height: float) -> np.ndarray | None:
    """The 2D box's long side cast onto the plane ``h = height``: (2,) unit, or None."""
    c, s = rb.cos_sin_deg(box[4])
    half = 0.5 * max(float(box[2]), 1.0)
    px = np.array([[box[0] - half * c, box[1] - half * s], [box[0] + half * c, box[1] + half * s]])
    q = scene.pixel_rays_on_plane(px, height)
    if not np.all(np.isfinite(q)):
        return None
    d = q[1, :2] - q[0, :2]
    if float(np.hypot(*d)) < 1e-9:
        return None
    return canonical_direction2d(d)


def _box_centred_range(
    scene: PlanningScene,
    box: np.ndarray,
    top: float,
    origin: np.ndarray,
    frame: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The footprint's range along the main and minor axes, re-centred on the 2D box (lift step 4b).

    Args:
        box: (5,) the detection's rotated box, pixels.
        top: the object's height.
        origin: (2,) uv the ranges are measured from; frame: (2, 2) rows main, minor (unit).
        lo, hi: (2,) the points' range along each row of ``frame``, from ``origin``.
        tolerance: metres of disagreement allowed before the box's centre is taken.

    Returns:
        ``(lo, hi)`` (2,) each: unchanged along an axis where the box's centre (cast onto
        ``h = top / 2``) lies within ``tolerance`` of the points' centre, else symmetric about
        the box's centre and reaching the farther end of the points' range.
    """
    c = scene.pixel_rays_on_plane(np.asarray(box[:2], dtype=np.float64)[None], 0.5 * max(float(top), 0.0))[0]
    if not np.all(np.isfinite(c)):
        return lo, hi
    cb = (c[:2] - origin) @ frame.T  # the box's centre in the ranges' coordinates
    cp = 0.5 * (lo + hi)
    move = np.abs(cb - cp) > tolerance
    if not move.any():
        return lo, hi
    half = np.maximum(hi - cb, cb - lo)
    return np.where(move, cb - half, lo), np.where(move, cb + half, hi)


def _box_cast(scene: PlanningScene, corners_px: np.ndarray, height: float) -> np.ndarray | None:
    """The 2D box's corners (4, 2) px cast onto the plane ``h = height``: (4, 2) ``(u, v)``,
    or None where a corner's ray misses the plane."""
    q = scene.pixel_rays_on_plane(corners_px, height)
    return q[:, :2] if np.all(np.isfinite(q)) else None


def _top_height(hgt: np.ndarray, trim_quantile: float) -> float:
    """The object's top from its points' heights (M,) (lift step 2)."""
    return quantile(hgt, 1.0 - trim_quantile) if trim_quantile > 0 else float(hgt.max())


def box_cast_mask(
    scene: PlanningScene,
    box: np.ndarray,
    uv: np.ndarray,
    hgt: np.ndarray,
    trim_quantile: float,
    tolerance: float,
    levels: tuple[float, ...] = (0.0, 1.0),
) -> np.ndarray:
    """Which points can belong to the object the 2D box outlines (lift step 1; not in the paper).

    The box holds the image of the whole object (its projected outline, as mgbt's labels and
    detector draw it), so every point of the object, seen or hidden, images inside it. Under
    any point of a box's footprint the object spans the table to its top: ``(u, v)`` lies in
    the box cast onto the table and in the box cast onto the plane ``h = top`` (``levels``
    (0, 1), :func:`rbox_footprint_uv`'s two casts). A lying cylinder's every vertical chord
    holds its axis height: the cast onto ``h = top / 2`` (``levels`` (0.5,); its footprint's
    edge under the widest line images outside its outline). A slanted view's box also holds a
    strip of a touching neighbour (its top seen past the object's near side face, or its side
    face past the far edge); those points fail a cast. ``top`` comes from the points that pass
    the table's cast (or all), then from those passing every cast (a taller neighbour beyond
    the far edge would raise it).

    Args:
        box: (5,) rotated box, pixels.
        uv, hgt: (M, 2), (M,) the box's points above the table, table coordinates.
        trim_quantile: ``lift.trim_quantile`` (the top is the ``1 - q`` quantile).
        tolerance: metres each cast grows by (the box's own error).
        levels: the casts' heights, shares of the top.

    Returns:
        (M,) bool; all True where a corner's ray misses a plane (nothing is cut).
    """
    px = rb.corners(np.asarray(box, dtype=np.float64).reshape(5))
    everything = np.ones(len(uv), bool)

    def cast(height: float) -> np.ndarray | None:
        c = _box_cast(scene, px, height)
        return None if c is None else points_in_convex(uv, c, tolerance)

    base = everything
    if 0.0 in levels:
        base = cast(0.0)
        if base is None:
            return everything
        if not base.any():
            return base
    raised = [f for f in levels if f > 0.0]
    keep = base
    for _ in range(2 if raised else 0):
        top = max(_top_height(hgt[keep], trim_quantile), 0.0)
        new = base
        for f in raised:
            m = cast(f * top)
            if m is None:
                return keep
            new = new & m
        if not new.any() or np.array_equal(new, keep):
            break
        keep = new
    return keep


def rbox_footprint_uv(scene: PlanningScene, box: np.ndarray, top: float) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """The footprint on the table of an upright object ``top`` metres high whose image lies in
    the 2D box (5,).

    Any point of the object's footprint (at height 0), and the same ``(u, v)`` on its top (at
    ``top``), images inside the box; so the footprint lies in the box cast onto the table and
    in the box cast onto the plane ``h = top``. What a slanted ray sees beyond the footprint
    (side faces, the top) widens the two casts on opposite sides, so their intersection is
    close to the footprint; its smallest rectangle is returned (exact seen from above; a
    little larger seen at a slant, by the 2D box's slack around the object's image).

    Returns:
        ``(center_uv (2,), axis_uv (2,) unit, length, width)`` with length >= width, or None
        (a ray misses the plane, or the casts do not overlap).
    """
    px = rb.corners(np.asarray(box, dtype=np.float64).reshape(5))
    low = _box_cast(scene, px, 0.0)
    high = _box_cast(scene, px, max(float(top), 0.0))
    if low is None or high is None:
        return None
    poly = clip_convex(low, high)
    if len(poly) < 3:
        return None
    r = rb.min_area_box(poly)
    length, width = float(r[2]), float(r[3])
    if not width > 1e-6:
        return None
    c = rb.corners(r)
    return r[:2].copy(), canonical_direction2d(c[1] - c[0]), length, width


def lift_detection(
    scene: PlanningScene,
    index: int,
    rbox: np.ndarray,
    class_id: int,
    score: float,
    cfg: "Config",
) -> LiftedObject:
    """Lift one detection (see the module docstring).

    Args:
        scene: a planning scene (an invalid one lifts nothing).
        index: the detection's index (kept in the record).
        rbox: (5,) rotated box, pixels.
        class_id, score: from the detector.
        cfg: reads ``cfg.lift`` and the class list.

    Returns:
        A :class:`LiftedObject`.
    """
    rbox = np.asarray(rbox, dtype=np.float64).reshape(5)
    covered = bool(cfg.is_covered_class(int(class_id)))
    base = dict(index=int(index), class_id=int(class_id), score=float(score), covered=covered, rbox=rbox)
    if not scene.valid:
        return LiftedObject(**base, reason=f"no planning scene: {scene.reason}")
    lc = cfg.lift
    box = rbox
    if lc.box_shrink != 1.0:
        box = rb.scale(rbox, lc.box_shrink, lc.box_shrink)
    ranks, box_pixels = _box_above_ranks_and_pixels(scene, box)
    idx = scene.above_index[ranks]
    min_points = scene.scaled_count(lc.min_points)
    if len(idx) < min_points:
        return LiftedObject(
            **base,
            n_points=int(len(idx)),
            reason=f"only {len(idx)} points above the table in the box (needs {min_points})",
        )
    uvh = scene.uvh_above[ranks]
    uv = uvh[:, :2].astype(np.float64)
    hgt = uvh[:, 2].astype(np.float64)
    q = float(lc.trim_quantile)
    # Point spacing on the table (one pixel at the object's depth): sets the bin widths.
    spacing = median(scene.z[scene.pixels[idx]]) / float(scene.K[0, 0])
    # 1b. Where the object can stand: a neighbour seen through the box (a slanted view's box
    #    holds a strip of whatever touches the object) is cut before it can join the footprint.
    if lc.box_cast_tolerance_m is not None and not covered:
        levels = (0.5,) if cfg.class_shape(int(class_id)) == "cylinder" else (0.0, 1.0)
        inside = box_cast_mask(scene, rbox, uv, hgt, q, float(lc.box_cast_tolerance_m) + spacing, levels)
        if inside.sum() >= min_points and not inside.all():
            idx, uv, hgt = idx[inside], uv[inside], hgt[inside]
    bin_w = max(1e-3, 1.2 * spacing)
    gap_w = max(3e-3, 3.0 * spacing)

    # 1. Connected parts of the footprint (8-connected occupied cells of about two point
    #    spacings): a neighbour's points beyond an empty strip of table fall apart from
    #    the object. Keep the biggest part, and parts of at least a quarter its size at
    #    a similar height (the object cut in two by a band of depth holes).
    cell = max(FOOTPRINT_CELL_M, 1.5 * spacing)
    comp = _main_component(uv, hgt, cell)
    # 2. Height: the top is the 1 - q quantile (flying pixels, strays of a taller neighbour).
    ch = hgt[comp]
    top = _top_height(ch, q)
    hkeep = comp & (hgt <= top + 1e-9)
    kuv = uv[hkeep]
    # 3. Main axis by PCA of the occupied cells (not of the raw points: a tilted camera
    #    sees side faces and denser near rows, which would bias PCA).
    p1 = pca2d(_cells(kuv, cell))
    axis = p1.axes[0]
    source = "pca"
    if p1.elongation < SQUARE_ELONGATION:
        alt = _rbox_axis_uv(scene, rbox, 0.5 * top)
        if alt is not None:
            axis, source = alt, "rbox"
    # 4. Extents: the dense body along / across the axis (scattered strays trimmed).
    minor = np.array([-axis[1], axis[0]])
    frame = np.stack([axis, minor])  # rows: main, minor
    lo, hi = _footprint_range(kuv, p1.mean, frame, bin_w, gap_w)
    # 4b. A cylinder's points lean to the side the camera sees (a lying can's far flank is
    #     hidden); the 2D box's centre cast at half the object's height is unbiased by that
    #     parallax. Where the two disagree along an axis, centre on the box's and widen the
    #     extent so that every point stays inside. Not for boxes: their top face spans the
    #     footprint, and a box a few mm off would only widen it.
    if lc.box_centre_tolerance_m is not None and cfg.class_shape(int(class_id)) == "cylinder":
        lo, hi = _box_centred_range(scene, rbox, top, p1.mean, frame, lo, hi, lc.box_centre_tolerance_m)
    center_uv = p1.mean + (0.5 * (lo + hi)) @ frame
    length, width = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    if width > length:  # keep h_r >= w_r: the main axis is the long one
        length, width = width, length
        axis = canonical_direction2d(minor)
    # 5. Too few of the box's pixels read above the table (a dark or shiny object's stereo
    #    holes): the points span a part of the object, and an opening of 1.5 w_r from them
    #    closes on it. The detector saw the whole object: its box, cast onto the table.
    coverage = len(idx) / max(box_pixels, 1)
    footprint = "points"
    if lc.min_box_coverage is not None and coverage < lc.min_box_coverage:
        cast = rbox_footprint_uv(scene, rbox, top)
        if cast is not None:
            center_uv, axis, length, width = cast
            footprint, source = "rbox", "rbox"
    if not width > 1e-6:  # one row or column of points: w_r unknown, and an opening 1.5 w_r of 0
        return LiftedObject(
            **base,
            n_points=int(hkeep.sum()),
            reason=f"its {int(hkeep.sum())} points lie on one line on the table (no width to grasp across)",
        )
    if footprint == "points":
        t = (uv - p1.mean) @ frame.T
        t0, t1 = t[:, 0], t[:, 1]
        keep = hkeep & (t0 >= lo[0] - 1e-12) & (t0 <= hi[0] + 1e-12) & (t1 >= lo[1] - 1e-12) & (t1 <= hi[1] + 1e-12)
    else:
        t = (uv - center_uv) @ np.stack([axis, [-axis[1], axis[0]]]).T
        keep = hkeep & (np.abs(t[:, 0]) <= 0.5 * length + 1e-12) & (np.abs(t[:, 1]) <= 0.5 * width + 1e-12)
    top = max(top, 1e-6)
    box3d = box_from_table_frame(
        scene.origin, scene.basis, np.array([center_uv[0], center_uv[1], 0.5 * top]), axis, np.array([length, width, top])
    )
    return LiftedObject(
        **base,
        n_points=int(keep.sum()),
        liftable=True,
        box=box3d,
        center_uv=center_uv,
        axis_uv=axis,
        length=length,
        width=width,
        top=top,
        axis_source=source,
        footprint=footprint,
        box_coverage=float(coverage),
        point_index=idx[keep],
    )


def _main_component(uv: np.ndarray, hgt: np.ndarray, cell: float) -> np.ndarray:
    """(M,) bool: the points of the object's connected footprint part(s) (see lift step 1)."""
    cell = _capped_cell(uv, cell)
    i = np.floor(uv[:, 0] * (1.0 / cell)).astype(np.int64)
    j = np.floor(uv[:, 1] * (1.0 / cell)).astype(np.int64)
    i -= i.min()
    j -= j.min()
    nx, ny = int(i.max()) + 1, int(j.max()) + 1
    code = i * ny + j
    occ = np.zeros(nx * ny, bool)
    occ[code] = True
    labels, n = label8(occ.reshape(nx, ny))  # 8-connected, as ndimage.label with a 3x3 structure
    if n <= 1:
        return np.ones(len(uv), bool)
    lab = labels.ravel()[code]
    sizes = np.bincount(lab, minlength=n + 1)
    sizes[0] = 0
    best = int(np.argmax(sizes))
    keep_labels = [best]
    med_best = median(hgt[lab == best])
    for k in np.flatnonzero(sizes >= 0.25 * sizes[best]):
        if k != best and abs(median(hgt[lab == k]) - med_best) < SAME_HEIGHT_M:
            keep_labels.append(int(k))
    return np.isin(lab, keep_labels)


def _cells(uv: np.ndarray, cell: float) -> np.ndarray:
    """(M, 2) points -> (K, 2) centres of the distinct ``cell``-sized cells they occupy."""
    cell = _capped_cell(uv, cell)
    i = np.floor(uv[:, 0] * (1.0 / cell)).astype(np.int64)
    j = np.floor(uv[:, 1] * (1.0 / cell)).astype(np.int64)
    i -= i.min()
    j -= j.min()
    ny = int(j.max()) + 1
    nx = int(i.max()) + 1
    code = np.flatnonzero(np.bincount(i * ny + j, minlength=nx * ny))
    return (np.stack([code // ny, code % ny], axis=1) + 0.5) * cell


def _footprint_range(
    uv: np.ndarray, mean: np.ndarray, frame: np.ndarray, bin_w: float, gap_w: float
) -> tuple[np.ndarray, np.ndarray]:
    """Robust extent of ``uv`` (M, 2) along the rows of ``frame`` (2, 2), about ``mean``.

    Returns ``(lo (2,), hi (2,))`` coordinates along each axis (see :func:`robust_range`).
    """
    t = (uv - mean) @ frame.T
    lo = np.empty(2)
    hi = np.empty(2)
    for k in range(2):
        lo[k], hi[k] = robust_range(t[:, k], bin_w, gap_w)
    return lo, hi


def robust_range(s: np.ndarray, bin_w: float, gap_w: float, frac: float = DENSE_FRACTION) -> tuple[float, float]:
    """The extent of the dense body of 1D values that holds their median.

    The values are binned (``bin_w``); a bin is dense when it holds at least ``frac``
    of the typical count of the central bins (those between the quartiles). From the
    median's bin the range grows outward and stops at a run of non-dense bins at least
    ``gap_w`` long (a gap: a neighbour's points beyond it are dropped) or where only
    sparse bins follow (scattered outliers); it ends on the last dense bin.

    Args:
        s: (M,) values, M >= 1.
        bin_w, gap_w: metres.
        frac: density fraction.

    Returns:
        ``(lo, hi)``: the smallest and largest value inside the range.
    """
    s = np.asarray(s, dtype=np.float64)
    smin, smax = float(s.min()), float(s.max())
    if smax - smin <= bin_w:
        return smin, smax
    if (smax - smin) / bin_w >= MAX_CELLS:  # absurd spread: coarser bins, not a huge histogram
        scale = (smax - smin) / bin_w / MAX_CELLS * 2.0
        bin_w, gap_w = bin_w * scale, gap_w * scale
    nb = int((smax - smin) / bin_w) + 1
    b = np.minimum(((s - smin) * (1.0 / bin_w)).astype(np.int64), nb - 1)
    counts = np.bincount(b, minlength=nb)
    cum = np.cumsum(counts)
    n = int(cum[-1])
    b1, bm, b3 = (int(np.searchsorted(cum, f * n)) for f in (0.25, 0.5, 0.75))
    typical = median(counts[b1 : b3 + 1])
    dense = counts >= max(frac * typical, 1.0)
    gap_bins = max(int(np.ceil(gap_w / bin_w)), 1)
    # A window of gap_bins consecutive non-dense bins is a gap.
    sp = np.concatenate(([0], np.cumsum(~dense)))
    win = sp[gap_bins:] - sp[:-gap_bins]  # win[i]: non-dense bins among i .. i + gap_bins - 1
    gap_start = np.flatnonzero(win >= gap_bins)
    right = gap_start[gap_start > bm]
    hi_bin = int(right[0]) - 1 if len(right) else nb - 1
    left = gap_start[gap_start + gap_bins - 1 < bm]
    lo_bin = int(left[-1]) + gap_bins if len(left) else 0
    d = np.flatnonzero(dense[lo_bin : hi_bin + 1])
    if len(d) == 0:
        return smin, smax
    lo_bin, hi_bin = lo_bin + int(d[0]), lo_bin + int(d[-1])
    inside = (b >= lo_bin) & (b <= hi_bin)
    return float(s[inside].min()), float(s[inside].max())


def lift_detections(scene: PlanningScene, detections: "Detections", cfg: "Config") -> list[LiftedObject]:
    """Lift every detection, in detection order (``result[i].index == i``).

    Args:
        scene: the planning scene.
        detections: N rotated boxes with classes and scores.
        cfg: reads ``cfg.lift`` and the class list.

    Returns:
        N :class:`LiftedObject` records (unliftable ones included, ``liftable=False``).
    """
    return [
        towel_detection(i, detections.rboxes[i], int(detections.classes[i]), float(detections.scores[i]))
        if cfg.is_cloth_class(int(detections.classes[i]))
        else lift_detection(scene, i, detections.rboxes[i], int(detections.classes[i]), float(detections.scores[i]), cfg)
        for i in range(len(detections))
    ]


def towel_detection(index: int, rbox: np.ndarray, class_id: int, score: float) -> LiftedObject:
    """The record of a towel-class detection: not lifted (a towel is no rigid body), its box
    evidence of cloth for :func:`mgbt.grasping.segments.segment_scene`."""
    return LiftedObject(
        index=int(index), class_id=int(class_id), score=float(score), covered=False,
        rbox=np.asarray(rbox, dtype=np.float64).reshape(5), role="towel", reason="a towel class: not lifted",
        note="the detector's towel: evidence of cloth where it lies",
    )
