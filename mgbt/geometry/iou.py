"""Exact IoU of rotated rectangles, ArIOU (paper eq. 2) and rotated NMS.

The intersection of two rotated rectangles is computed by Sutherland–Hodgman clipping,
vectorised over pairs: the corners of ``a`` are moved into the frame of ``b`` (centre at
the origin, length along x), where ``b`` is the axis-aligned rectangle
``[-L/2, L/2] x [-W/2, W/2]``, and the quadrilateral is clipped against those four
half-planes; the area is the shoelace of what is left.

Why this is exact in the hard cases: Sutherland–Hodgman applied to *any* closed chain
keeps its winding number inside the half-plane and zeroes it outside (each excursion
outside is replaced by a segment on the clip line). So duplicate vertices, vertices on a
line, collinear spikes or coincident edges never change the area: no tolerances, no
special cases, and the result is continuous in the inputs (rounding moves the IoU by
~1e-16 * length / width; agreement with shapely is tested to 1e-9). The half-planes come from ``b``'s parameters, not its edges, so zero-length or
zero-width boxes are clipped correctly too.

Rules: sizes must be >= 0 and boxes finite (else ``ValueError``); boxes need not be in
canonical form for IoU (it is geometric). A box of zero area has IoU 0 with everything,
itself included (never NaN). IoU is clamped to ``[0, 1]``.

Pairs whose axis-aligned bounds do not overlap (tighter than circumscribed circles) are
skipped, IoU exactly 0; the prefilter runs in row blocks and the rest is clipped in chunks
of :data:`CHUNK_PAIRS`, so the work memory stays bounded beyond the (N, M) result.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mgbt.geometry.rbox import aabb, cos_sin_deg, normalize

__all__ = [
    "polygon_area",
    "intersection_area_pairs",
    "rotated_iou",
    "rotated_iou_pairs",
    "ariou",
    "ariou_pairs",
    "angle_factor",
    "rotated_nms",
    "CHUNK_PAIRS",
]

FloatArray = NDArray[np.float64]
Metric = Literal["ariou", "iou"]

CHUNK_PAIRS: int = 1 << 14
"""Pairs clipped per vectorised batch (a few MB of work arrays; larger batches fall out of cache)."""

_BLOCK_ELEMS: int = 1 << 18
"""Box pairs tested per block by the bounding-box prefilter of :func:`rotated_iou`."""


def polygon_area(poly: ArrayLike) -> FloatArray:
    """Signed shoelace area of closed polygons.

    Positive for the counter-clockwise-in-y-up order of
    :func:`mgbt.geometry.rbox.corners`; take ``abs`` for the unsigned area.

    Args:
        poly: (..., K, 2) vertices (the polygon closes from the last back to the first).

    Returns:
        (...) float64 signed areas.
    """
    p = np.asarray(poly, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ValueError(f"poly: expected shape (..., K, 2), got {p.shape}")
    x = p[..., 0]
    y = p[..., 1]
    xn = np.roll(x, -1, axis=-1)
    yn = np.roll(y, -1, axis=-1)
    return 0.5 * np.sum(x * yn - xn * y, axis=-1)


def _check(boxes: ArrayLike, name: str) -> FloatArray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 5:
        raise ValueError(f"{name}: expected shape (N, 5) (cx, cy, length, width, angle), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"{name}: boxes must be finite")
    if np.any(b[:, 2:4] < 0):
        raise ValueError(f"{name}: length and width must be >= 0")
    return b


def _roll1(a: np.ndarray) -> np.ndarray:
    """Next vertex along axis 0 (cyclic)."""
    return np.concatenate((a[1:], a[:1]), axis=0)


def _clip_general(x: FloatArray, y: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Sutherland–Hodgman step for arbitrary closed chains (any number of crossings).

    Args:
        x, y, d: (K, P) vertex-major chains and signed distances (> 0 outside).

    Returns:
        (K', P) chains, K' the largest output count; short chains are padded by repeating
        their first vertex, chains clipped away entirely collapse to the point (0, 0).
    """
    k, p = d.shape
    dn = _roll1(d)
    inside = d <= 0.0
    cross = inside != (dn <= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, d / np.where(cross, d - dn, 1.0), 0.0)
    ix = x + t * (_roll1(x) - x)
    iy = y + t * (_roll1(y) - y)
    # Emission order per edge i: vertex i (if inside), then the crossing on edge i (if any).
    vx = np.empty((2 * k, p))
    vy = np.empty((2 * k, p))
    m = np.empty((2 * k, p), dtype=bool)
    vx[0::2], vx[1::2] = x, ix
    vy[0::2], vy[1::2] = y, iy
    m[0::2], m[1::2] = inside, cross
    count = m.sum(axis=0)
    kout = max(int(count.max()), 1)
    pos = np.cumsum(m, axis=0) - 1
    flat = (pos * p + np.arange(p))[m]
    ox = np.zeros(kout * p)
    oy = np.zeros(kout * p)
    ox[flat] = vx[m]
    oy[flat] = vy[m]
    ox = ox.reshape(kout, p)
    oy = oy.reshape(kout, p)
    tail = np.arange(kout)[:, None] >= count
    return np.where(tail, ox[:1], ox), np.where(tail, oy[:1], oy)


def _clip(x: FloatArray, y: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """One Sutherland–Hodgman step: keep the part of each chain where ``d <= 0``.

    Args:
        x, y: (K, P) closed chains, vertex-major (vertex K-1 connects back to vertex 0).
        d: (K, P) signed distance of each vertex to the clip line (> 0 outside).

    Returns:
        (K', P) chains. A chain that crosses the line twice (always the case for the
        convex pieces met here) becomes ``[entry point, inside vertices..., exit point]``
        padded to K+1 by repeating the exit point; zero-length edges change neither later
        clips nor the area. A chain wholly outside collapses to one repeated point (area
        0). Chains with more crossings (possible only through rounding in degenerate
        configurations) go through :func:`_clip_general`, which is exact for any chain.
    """
    k, p = d.shape
    dn = _roll1(d)
    inside = d <= 0.0
    inside_n = _roll1(inside)
    cross = inside != inside_n
    ncross = cross.sum(axis=0)
    if not ncross.any():
        if inside.all():
            return x, y
        keep = inside[:1]
        return np.where(keep, x, 0.0), np.where(keep, y, 0.0)
    # Where an edge crosses, d and dn have opposite signs (one > 0, one <= 0): den > 0.
    t = np.where(cross, d, 0.0) / np.where(cross, d - dn, 1.0)
    ix = x + t * (_roll1(x) - x)
    iy = y + t * (_roll1(y) - y)
    n_in = inside.sum(axis=0)
    enter = np.argmax(cross & inside_n, axis=0)  # edge out -> in
    leave = np.argmax(cross & inside, axis=0)  # edge in -> out
    kk = np.arange(k + 1)[:, None]
    # Sources index the stacked array [vertices (k rows); crossings (k rows)].
    src = np.where(kk <= n_in, (enter + kk) % k, k + leave)
    src[0] = k + enter
    none = ncross == 0
    if none.any():  # wholly inside: the vertices (+ a repeat); wholly outside: vertex 0 only
        src[:, none] = np.where(inside[:1, none], kk % k, 0)
    flat = src * p + np.arange(p)
    ox = np.concatenate((x, ix), axis=0).ravel().take(flat)
    oy = np.concatenate((y, iy), axis=0).ravel().take(flat)
    many = ncross > 2
    if many.any():
        gx, gy = _clip_general(x[:, many], y[:, many], d[:, many])
        width = max(k + 1, gx.shape[0])
        ox = np.concatenate((ox, np.repeat(ox[-1:], width - (k + 1), axis=0)), axis=0)
        oy = np.concatenate((oy, np.repeat(oy[-1:], width - (k + 1), axis=0)), axis=0)
        gx = np.concatenate((gx, np.repeat(gx[-1:], width - gx.shape[0], axis=0)), axis=0)
        gy = np.concatenate((gy, np.repeat(gy[-1:], width - gy.shape[0], axis=0)), axis=0)
        ox[:, many] = gx
        oy[:, many] = gy
    return ox, oy


def _inter_area_kernel(a: FloatArray, b: FloatArray) -> FloatArray:
    """Intersection areas of matched pairs, one vectorised batch.

    Args:
        a, b: (P, 5) validated boxes.

    Returns:
        (P,) float64 areas >= 0.
    """
    cb, sb = cos_sin_deg(b[:, 4])
    dx = a[:, 0] - b[:, 0]
    dy = a[:, 1] - b[:, 1]
    rx = cb * dx + sb * dy  # a's centre in b's frame
    ry = -sb * dx + cb * dy
    c, s = cos_sin_deg(a[:, 4] - b[:, 4])  # a's angle in b's frame
    hl = 0.5 * a[:, 2]
    hw = 0.5 * a[:, 3]
    ux, uy = hl * c, hl * s
    vx, vy = -hw * s, hw * c
    x = np.stack([rx - ux - vx, rx + ux - vx, rx + ux + vx, rx - ux + vx])  # (4, P)
    y = np.stack([ry - uy - vy, ry + uy - vy, ry + uy + vy, ry - uy + vy])
    hx = 0.5 * b[:, 2]
    hy = 0.5 * b[:, 3]
    x, y = _clip(x, y, x - hx)
    x, y = _clip(x, y, -x - hx)
    x, y = _clip(x, y, y - hy)
    x, y = _clip(x, y, -y - hy)
    area = 0.5 * np.sum(x * _roll1(y) - _roll1(x) * y, axis=0)
    # Clamp rounding: 0 <= I <= min(area_a, area_b).
    return np.clip(area, 0.0, np.minimum(a[:, 2] * a[:, 3], b[:, 2] * b[:, 3]))


def intersection_area_pairs(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Exact intersection areas of matched pairs of rotated rectangles.

    Args:
        a: (N, 5) boxes.
        b: (N, 5) boxes.

    Returns:
        (N,) float64 areas (px²).
    """
    a = _check(a, "a")
    b = _check(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b: need the same shape for pairs, got {a.shape} and {b.shape}")
    return _inter_area_sparse(a, b)


def _inter_area_sparse(a: FloatArray, b: FloatArray) -> FloatArray:
    """Areas of matched pairs: AABB prefilter, then the kernel in chunks."""
    n = a.shape[0]
    out = np.zeros(n)
    if n == 0:
        return out
    ba, bb = aabb(a), aabb(b)
    hit = (
        (ba[:, 0] <= bb[:, 2])
        & (bb[:, 0] <= ba[:, 2])
        & (ba[:, 1] <= bb[:, 3])
        & (bb[:, 1] <= ba[:, 3])
        & (a[:, 2] * a[:, 3] > 0)
        & (b[:, 2] * b[:, 3] > 0)
    )
    idx = np.flatnonzero(hit)
    for s in range(0, idx.size, CHUNK_PAIRS):
        j = idx[s : s + CHUNK_PAIRS]
        out[j] = _inter_area_kernel(a[j], b[j])
    return out


def _iou_from_inter(inter: FloatArray, area_a: FloatArray, area_b: FloatArray) -> FloatArray:
    union = area_a + area_b - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return np.clip(iou, 0.0, 1.0)


def rotated_iou_pairs(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Exact IoU of matched pairs ``a[i]``, ``b[i]``.

    Args:
        a: (N, 5) boxes.
        b: (N, 5) boxes.

    Returns:
        (N,) float64 in [0, 1].
    """
    a = _check(a, "a")
    b = _check(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b: need the same shape for pairs, got {a.shape} and {b.shape}")
    inter = _inter_area_sparse(a, b)
    return _iou_from_inter(inter, a[:, 2] * a[:, 3], b[:, 2] * b[:, 3])


def _candidate_blocks(a: FloatArray, b: FloatArray) -> Iterator[tuple[NDArray[np.intp], NDArray[np.intp]]]:
    """Yield, block of rows of ``a`` by block, the pairs ``(i, j)`` worth clipping.

    A pair is a candidate when both areas are > 0 and the axis-aligned bounds overlap
    (touching included). Each block tests at most ``_BLOCK_ELEMS`` pairs, so the work
    arrays stay bounded whatever N and M.
    """
    ba, bb = aabb(a), aabb(b)
    pa = a[:, 2] * a[:, 3] > 0
    pb = b[:, 2] * b[:, 3] > 0
    rows = max(1, _BLOCK_ELEMS // max(b.shape[0], 1))
    for s in range(0, a.shape[0], rows):
        q = ba[s : s + rows]
        hit = q[:, None, 0] <= bb[None, :, 2]
        hit &= bb[None, :, 0] <= q[:, None, 2]
        hit &= q[:, None, 1] <= bb[None, :, 3]
        hit &= bb[None, :, 1] <= q[:, None, 3]
        hit &= pa[s : s + rows, None]
        hit &= pb[None, :]
        i, j = np.nonzero(hit)
        if i.size:
            yield i + s, j


def rotated_iou(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Exact polygon IoU of every pair of rotated rectangles.

    Args:
        a: (N, 5) boxes ``(cx, cy, length, width, angle_deg)``.
        b: (M, 5) boxes.

    Returns:
        (N, M) float64 IoU in [0, 1]; 0 for disjoint, touching or zero-area boxes.

    Raises:
        ValueError: wrong shapes, non-finite boxes or negative sizes.
    """
    a = _check(a, "a")
    b = _check(b, "b")
    n, m = a.shape[0], b.shape[0]
    out = np.zeros((n, m))
    if n == 0 or m == 0:
        return out
    area_a = a[:, 2] * a[:, 3]
    area_b = b[:, 2] * b[:, 3]
    for i, j in _candidate_blocks(a, b):
        for s in range(0, i.size, CHUNK_PAIRS):
            ic = i[s : s + CHUNK_PAIRS]
            jc = j[s : s + CHUNK_PAIRS]
            inter = _inter_area_kernel(a[ic], b[jc])
            out[ic, jc] = _iou_from_inter(inter, area_a[ic], area_b[jc])
    return out


def angle_factor(angle_a: ArrayLike, angle_b: ArrayLike) -> FloatArray:
    """``|cos(angle_a - angle_b)|`` for angles in degrees, exactly 0 at 90° and 1 at 0°/180°.

    Broadcasts like numpy.
    """
    d = np.mod(np.asarray(angle_a, dtype=np.float64) - np.asarray(angle_b, dtype=np.float64), 180.0)
    return np.abs(np.sin(np.radians(90.0 - d)))


def ariou(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Angle-related IoU (paper eq. 2): ``IoU(A, B) * |cos(theta_A - theta_B)|``.

    The angles are those of the canonical boxes (``normalize``), i.e. of the long sides,
    so relabelling a box as ``(width, length, angle + 90)`` does not change it. For a
    square the long side is ambiguous and its stored angle is used.

    Args:
        a: (N, 5) boxes.
        b: (M, 5) boxes.

    Returns:
        (N, M) float64 in [0, 1].
    """
    a = normalize(_check(a, "a"))
    b = normalize(_check(b, "b"))
    return rotated_iou(a, b) * angle_factor(a[:, None, 4], b[None, :, 4])


def ariou_pairs(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """ArIOU of matched pairs ``a[i]``, ``b[i]`` (see :func:`ariou`).

    Args:
        a: (N, 5) boxes.
        b: (N, 5) boxes.

    Returns:
        (N,) float64 in [0, 1].
    """
    a = normalize(_check(a, "a"))
    b = normalize(_check(b, "b"))
    return rotated_iou_pairs(a, b) * angle_factor(a[:, 4], b[:, 4])


_NMS_BLOCK: int = 256


def _upper_overlaps(b: FloatArray, metric: Metric) -> FloatArray:
    """(N, N) overlaps of ``b``'s boxes with the later ones: entry ``(i, j)`` for ``i < j``
    (``ariou`` / ``rotated_iou`` of ``b[i]`` with ``b[j]``, the same values), 0 elsewhere.
    Greedy NMS reads only these; the lower half was half the clipping work."""
    n = b.shape[0]
    out = np.zeros((n, n))
    if n < 2:
        return out
    bx = aabb(b)
    hit = (bx[:, None, 0] <= bx[None, :, 2]) & (bx[None, :, 0] <= bx[:, None, 2])
    hit &= (bx[:, None, 1] <= bx[None, :, 3]) & (bx[None, :, 1] <= bx[:, None, 3])
    pos = b[:, 2] * b[:, 3] > 0
    hit &= pos[:, None] & pos[None, :]
    hit &= np.triu(np.ones((n, n), dtype=bool), 1)
    i, j = np.nonzero(hit)
    if i.size:
        bi, bj = (normalize(b[i]), normalize(b[j])) if metric == "ariou" else (b[i], b[j])
        for s in range(0, i.size, CHUNK_PAIRS):
            ic, jc = slice(s, s + CHUNK_PAIRS), slice(s, s + CHUNK_PAIRS)
            inter = _inter_area_kernel(bi[ic], bj[jc])
            v = _iou_from_inter(inter, bi[ic, 2] * bi[ic, 3], bj[jc, 2] * bj[jc, 3])
            if metric == "ariou":
                v = v * angle_factor(bi[ic, 4], bj[jc, 4])
            out[i[ic], j[jc]] = v
    return out


def rotated_nms(
    boxes: ArrayLike,
    scores: ArrayLike,
    threshold: float,
    metric: Metric = "ariou",
) -> NDArray[np.int64]:
    """Greedy non-maximum suppression of rotated boxes.

    Boxes are visited by decreasing score (equal scores: lower index first); a box is kept
    unless its overlap (``metric``: ``"ariou"`` or ``"iou"``) with an already kept box is
    strictly greater than ``threshold``. Exactly the classic greedy result, computed in
    blocks: each block of candidates is first tested against the boxes kept so far, then
    resolved greedily among itself, so memory stays bounded and near-duplicate clusters
    cost little.

    Args:
        boxes: (N, 5) boxes.
        scores: (N,) finite scores.
        threshold: suppress when overlap > threshold.
        metric: ``"ariou"`` (paper, default) or ``"iou"``.

    Returns:
        (K,) int64 indices into ``boxes`` of the kept boxes, best score first.
    """
    b = _check(boxes, "boxes")
    sc = np.asarray(scores, dtype=np.float64)
    if sc.shape != (b.shape[0],):
        raise ValueError(f"scores: expected shape ({b.shape[0]},), got {sc.shape}")
    if not np.all(np.isfinite(sc)):
        raise ValueError("scores: must be finite")
    if metric not in ("ariou", "iou"):
        raise ValueError(f"metric: expected 'ariou' or 'iou', got {metric!r}")
    thr = float(threshold)
    overlap = ariou if metric == "ariou" else rotated_iou
    order = np.argsort(-sc, kind="stable")
    sb = b[order]
    kept: list[int] = []  # positions in `order`
    for s in range(0, order.size, _NMS_BLOCK):
        blk = np.arange(s, min(s + _NMS_BLOCK, order.size))
        alive = np.ones(blk.size, dtype=bool)
        if kept:
            o = overlap(sb[kept], sb[blk])
            alive &= ~np.any(o > thr, axis=0)
        if not alive.any():
            continue
        cand = blk[alive]
        o = _upper_overlaps(sb[cand], metric)
        sup = np.zeros(cand.size, dtype=bool)
        for r in range(cand.size):
            if sup[r]:
                continue
            kept.append(int(cand[r]))
            sup[r + 1 :] |= o[r, r + 1 :] > thr
    return order[np.asarray(kept, dtype=np.int64)].astype(np.int64)
