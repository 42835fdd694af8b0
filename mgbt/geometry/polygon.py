"""Convex polygons in a plane: hull, the separating-axis test, distances.

Pure numpy, float64, metres (or any unit: nothing here assumes one). A polygon is a
``(k, 2)`` array of vertices; a segment (k = 2) or a point (k = 1) is a degenerate polygon
and is allowed wherever a polygon is.

:func:`clip_convex` intersects two convex polygons (the lifting of an object whose depth is
mostly holes: :func:`mgbt.grasping.lift.rbox_footprint_uv`).

The one separating-axis test of the package (:func:`sat_penetration`) serves the scene
sampler (:mod:`mgbt.sim.scene`: do two footprints overlap?) and the judge
(:mod:`mgbt.sim.judge`: how deep does a finger reach into an object?).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "convex_hull",
    "clip_convex",
    "sat_penetration",
    "polygon_distance",
    "points_polygon_distance",
    "points_in_convex",
    "lattice_in_hull",
    "point_segment_distances",
    "rectangle",
]

_EPS = 1e-12


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(n, 2) -> (k, 2) convex hull, counter-clockwise (monotone chain).

    Points are rounded to 1e-12 first, so that corners computed two ways are one vertex;
    fewer than three distinct points are returned as they are (sorted).
    """
    pts = np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), 12)
    if len(pts) > _PREFILTER_ABOVE:
        pts = pts[~_inside_extremes(pts)]
    # sorted by x, then y, duplicates dropped (np.unique(axis=0), without its structured sort)
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]
    if len(pts) > 1:
        pts = pts[np.r_[True, np.any(pts[1:] != pts[:-1], axis=1)]]
    if len(pts) <= 2:
        return pts
    # Python floats, not numpy scalars: the same float64 arithmetic, several times faster per step
    xy = pts.tolist()

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[list[float]] = []
    for p in xy:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[list[float]] = []
    for p in reversed(xy):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


#: Above this many points the hull first drops those strictly inside the polygon of the
#: extreme points (Akl-Toussaint): a region's outline is hundreds of points, its hull tens.
_PREFILTER_ABOVE = 32


def _inside_extremes(pts: np.ndarray) -> np.ndarray:
    """(n,) bool: points (n, 2) strictly inside the convex polygon of the extreme points
    along x, y, x + y and x - y (never a hull vertex; points on its edges are kept)."""
    x, y = pts[:, 0], pts[:, 1]
    keys = (x, y, x + y, x - y)
    idx = sorted({int(i) for k in keys for i in (np.argmin(k), np.argmax(k))})
    ext = pts[idx]
    c = ext.mean(axis=0)
    ext = ext[np.argsort(np.arctan2(ext[:, 1] - c[1], ext[:, 0] - c[0]))]  # counter-clockwise
    ext = ext[np.r_[True, np.any(ext[1:] != ext[:-1], axis=1)]]
    if len(ext) < 3:
        return np.zeros(len(pts), bool)
    inside = np.ones(len(pts), bool)
    # Clear of every edge by far more than rounding: a point nearly on an edge's line stays,
    # so that the chain meets the same nearly collinear points with or without the filter.
    span = float(np.ptp(x) + np.ptp(y))
    for (x0, y0), (x1, y1) in zip(ext.tolist(), np.roll(ext, -1, axis=0).tolist()):
        if x0 == x1 and y0 == y1:
            continue
        inside &= (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) > 1e-6 * span * (abs(x1 - x0) + abs(y1 - y0))
    return inside


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """The intersection of two convex polygons (Sutherland-Hodgman).

    Args:
        subject, clip: (k, 2) convex polygons, either vertex order.

    Returns:
        (m, 2) the intersection, counter-clockwise; (0, 2) when they do not overlap.
    """
    out = convex_hull(subject)
    c = convex_hull(clip)
    if len(out) < 3 or len(c) < 3:
        return np.zeros((0, 2))
    for a, b in zip(c, np.roll(c, -1, axis=0)):
        if len(out) == 0:
            break
        e = b - a
        side = e[0] * (out[:, 1] - a[1]) - e[1] * (out[:, 0] - a[0])  # >= 0: inside (left of a->b)
        nxt, s_nxt = np.roll(out, -1, axis=0), np.roll(side, -1)
        kept: list[np.ndarray] = []
        for p, q, sp, sq in zip(out, nxt, side, s_nxt):
            if sp >= 0:
                kept.append(p)
            if (sp >= 0) != (sq >= 0):  # the edge p->q crosses the clip line
                kept.append(p + (q - p) * (sp / (sp - sq)))
        out = np.array(kept).reshape(-1, 2)
    return convex_hull(out) if len(out) else np.zeros((0, 2))


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    """(k, 2) polygon -> (m, 2) unit normals of its edges (zero-length edges dropped)."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    ln = np.linalg.norm(n, axis=1)
    keep = ln > _EPS
    return n[keep] / ln[keep, None]


def sat_penetration(a: np.ndarray, b: np.ndarray) -> float:
    """Penetration depth of two convex polygons by the separating-axis test.

    Args:
        a, b: (k, 2) convex polygons (any vertex order; a segment or a point is allowed).

    Returns:
        The least overlap of the two projections over the edge normals of both polygons:
        > 0 when they overlap (by at least that much in every direction tested), 0 when
        they touch, < 0 when an axis separates them (the negative value is the widest gap
        seen along an axis). ``sat_penetration(a, b) >= 0`` is "they overlap or touch".
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    axes = [n for n in (_edge_normals(a), _edge_normals(b)) if len(n)]
    if not axes:  # two points: the only axis that can separate them is the line through both
        d = a.mean(0) - b.mean(0)
        axes = [np.array([[1.0, 0.0], [0.0, 1.0]]) if np.linalg.norm(d) < _EPS else (np.array([d]) / np.linalg.norm(d))]
    n = np.concatenate(axes)
    pa = a @ n.T
    pb = b @ n.T
    overlap = np.minimum(pa.max(0), pb.max(0)) - np.maximum(pa.min(0), pb.min(0))
    return float(overlap.min())


def point_segment_distances(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """Distances (n, m) of points p (n, 2) to the segments s0[j]-s1[j] (m, 2)."""
    d = s1 - s0
    dd = np.maximum((d * d).sum(-1), _EPS)
    t = np.clip(((p[:, None, :] - s0[None]) * d[None]).sum(-1) / dd[None], 0.0, 1.0)
    q = s0[None] + t[..., None] * d[None]
    return np.linalg.norm(p[:, None, :] - q, axis=-1)


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two convex polygons (k, 2); minus the SAT penetration
    (< 0) when they overlap."""
    pen = sat_penetration(a, b)
    if pen > 0:
        return -pen
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    da = point_segment_distances(a, b, np.roll(b, -1, axis=0)).min()
    db = point_segment_distances(b, a, np.roll(a, -1, axis=0)).min()
    return float(min(da, db))


def points_polygon_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed distance (n,) of points (n, 2) to a convex polygon (k, 2): negative inside."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    poly = convex_hull(poly)
    d = point_segment_distances(p, poly, np.roll(poly, -1, axis=0)).min(1)
    if len(poly) < 3:
        return d
    e = np.roll(poly, -1, axis=0) - poly
    r = p[:, None, :] - poly[None]
    cross = e[None, :, 0] * r[..., 1] - e[None, :, 1] * r[..., 0]
    inside = np.all(cross >= 0, axis=1)  # the hull is counter-clockwise
    return np.where(inside, -d, d)


def points_in_convex(points: np.ndarray, poly: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """(n,) bool: which points (n, 2) lie in the convex polygon (k >= 3, 2) grown by ``margin``
    (every edge's line moved out by it: a mitred offset, a little more than ``margin`` near
    sharp corners). A polygon of fewer than three distinct vertices holds nothing.

    One pass over the points per edge (no (n, k) temporaries: a table's hull has tens of
    vertices, a frame 1e5 points), and none when the points' bounding box lies inside: the
    grown polygon is convex, so then every point does."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    hull = convex_hull(poly)
    edges = _hull_edges(hull)
    if edges is None:
        return np.zeros(len(p), bool)
    if len(p) == 0:
        return np.ones(0, bool)
    x, y = p[:, 0], p[:, 1]
    if len(p) > 64:  # the bounding-box shortcut costs more than it saves on a few points
        bx, by = np.array([x.min(), x.max(), x.max(), x.min()]), np.array([y.min(), y.min(), y.max(), y.max()])
        if _in_edges(edges, bx, by, margin).all():
            return np.ones(len(p), bool)
    if len(p) > _INNER_BOX_ABOVE:
        box = _inner_box(hull, edges, margin)
        if box is not None:  # four comparisons for the points in it, every edge for the rest
            x0, x1, y0, y1 = box
            out = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            rest = np.flatnonzero(~out)
            out[rest] = _in_edges(edges, x[rest], y[rest], margin)
            return out
    return _in_edges(edges, x, y, margin)


#: Above this many points, :func:`points_in_convex` first takes those in a box inside the polygon.
_INNER_BOX_ABOVE = 2048


def _inner_box(poly: np.ndarray, edges: list, margin: float) -> tuple[float, float, float, float] | None:
    """An axis-aligned box ``(x0, x1, y0, y1)`` inside the convex polygon grown by ``margin``:
    the polygon's bounding box shrunk about its vertices' centroid until its corners lie
    1e-9 inside (then, the polygon being convex, every point of it does); None if none is."""
    c = poly.mean(axis=0)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    for s in (0.95, 0.85, 0.7, 0.5, 0.3):
        a, b = c + s * (lo - c), c + s * (hi - c)
        if _in_edges(edges, np.array([a[0], b[0], b[0], a[0]]), np.array([a[1], a[1], b[1], b[1]]), margin - 1e-9).all():
            return float(a[0]), float(b[0]), float(a[1]), float(b[1])
    return None


def lattice_in_hull(hull: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(len(ys), len(xs)) bool: which lattice points ``(xs[j], ys[i])`` lie in a convex hull
    (k, 2) as :func:`convex_hull` returns it (counter-clockwise; edges count as inside). The
    same test as :func:`points_in_convex` on the meshgrid, without building it."""
    edges = _hull_edges(np.asarray(hull, dtype=np.float64).reshape(-1, 2))
    x = np.asarray(xs, dtype=np.float64).reshape(1, -1)
    y = np.asarray(ys, dtype=np.float64).reshape(-1, 1)
    if edges is None:
        return np.zeros((y.shape[0], x.shape[1]), bool)
    return np.broadcast_to(_in_edges(edges, x, y, 0.0), (y.shape[0], x.shape[1]))


def _hull_edges(poly: np.ndarray) -> list | None:
    """A counter-clockwise hull's edges as Python floats ``((x0, y0), (ex, ey), length)``
    (zero-length ones dropped), or None for fewer than three vertices."""
    if len(poly) < 3:
        return None
    e = np.concatenate([poly[1:], poly[:1]]) - poly
    ln = np.hypot(e[:, 0], e[:, 1])
    keep = ln > _EPS
    return list(zip(poly[keep].tolist(), e[keep].tolist(), ln[keep].tolist()))


def _in_edges(edges: list, x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
    """Left of (or on) every edge's line moved out by ``margin``; x and y broadcast."""
    ok = np.ones(np.broadcast_shapes(np.shape(x), np.shape(y)), bool)
    for (x0, y0), (ex, ey), el in edges:
        ok &= (ex * (y - y0) - ey * (x - x0)) / el >= -float(margin)  # the hull is counter-clockwise
    return ok


def rectangle(center: np.ndarray, u: np.ndarray, half_u: float, half_v: float) -> np.ndarray:
    """(4, 2) rectangle centred at ``center`` (its first two coordinates) with axis ``u``
    (2,) (normalised here) and half extents along u and its left normal v."""
    u = np.asarray(u, dtype=np.float64)
    u = u / max(float(np.linalg.norm(u)), _EPS)
    v = np.array([-u[1], u[0]])
    c = np.asarray(center, dtype=np.float64)[:2]
    return np.array(
        [c - half_u * u - half_v * v, c + half_u * u - half_v * v, c + half_u * u + half_v * v, c - half_u * u + half_v * v]
    )
