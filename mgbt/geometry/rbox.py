"""2D rotated boxes in pixels: canonical form, corners, fits, masks.

Convention (docs/conventions.md#rotated-boxes): a rotated box is ``(cx, cy, length, width, angle)``,
``length >= width``, ``angle`` in degrees in ``[0, 180)``: the direction of the long side
measured from the image +x axis toward the image +y axis (image y points down, so a
positive angle turns clockwise *on screen*). The paper's ``h_r`` is ``length`` and its
``w_r`` is ``width``. Arrays of boxes are ``(N, 5)`` float64; the element-wise functions
here also accept a single ``(5,)`` box or any ``(..., 5)`` stack.

With ``u = (cos a, sin a)`` the length axis and ``v = (-sin a, cos a)`` the width axis
(``v`` is ``u`` turned +90° in the same x-toward-y sense), :func:`corners` returns

    c0 = c - L/2 u - W/2 v,  c1 = c + L/2 u - W/2 v,
    c2 = c + L/2 u + W/2 v,  c3 = c - L/2 u + W/2 v,

so ``c0 -> c1`` runs along ``+u`` (the long side of a canonical box) and the order is
counter-clockwise in a y-up frame, i.e. the shoelace area of the raw ``(x, y)``
coordinates is positive (``+L*W``); on screen, with y down, the same order looks
clockwise.

Cosines and sines of multiples of 90° are exact here (``cos 90° == 0.0``), so upright
boxes with integer or half-integer geometry give exact corners and masks.

Pure numpy, float64, no I/O.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "normalize",
    "corners",
    "from_corners",
    "to_poly8",
    "from_poly8",
    "min_area_box",
    "min_area_box_of_hull",
    "aabb",
    "axis_aligned",
    "scale",
    "points_in_rbox",
    "rbox_pixel_mask",
    "rbox_pixel_window",
    "cos_sin_deg1",
    "cos_sin_deg",
    "INSIDE_TOL",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

INSIDE_TOL: float = 1e-9
"""Pixels (or points) within this many pixels outside a box's edge still count as inside
(:func:`points_in_rbox`, :func:`rbox_pixel_mask`), so points exactly on an edge are
inside whatever the rounding of the rotation."""


def _as_boxes(boxes: ArrayLike, name: str = "boxes") -> FloatArray:
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 5:
        raise ValueError(f"{name}: expected shape (..., 5) (cx, cy, length, width, angle), got {arr.shape}")
    return arr


def _check_sizes(arr: FloatArray, name: str) -> None:
    if np.any(arr[..., 2:4] < 0):
        raise ValueError(f"{name}: length and width must be >= 0")


def cos_sin_deg(angle_deg: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(cos, sin)`` of angles in degrees, exact at multiples of 90°.

    Args:
        angle_deg: (...) angles in degrees.

    Returns:
        Two (...) float64 arrays.
    """
    a = np.asarray(angle_deg, dtype=np.float64)
    r = np.radians(a)
    c = np.cos(r)
    s = np.sin(r)
    q = a / 90.0
    exact = q == np.round(q)
    if np.any(exact):
        k = np.mod(np.round(q), 4.0)
        c = np.where(exact, np.select([k == 0, k == 2], [1.0, -1.0], 0.0), c)
        s = np.where(exact, np.select([k == 1, k == 3], [1.0, -1.0], 0.0), s)
    return c, s


def _wrap180(angle: FloatArray) -> FloatArray:
    a = np.mod(angle, 180.0)
    # np.mod(-1e-17, 180) == 180.0 in floating point; keep the half-open range. "+ 0.0" clears -0.0.
    return np.where(a >= 180.0, 0.0, a) + 0.0


def normalize(boxes: ArrayLike) -> FloatArray:
    """Canonical form: ``length >= width`` and ``angle`` in ``[0, 180)``.

    A box with ``width > length`` is relabelled ``(cx, cy, width, length, angle + 90)``;
    the angle is then wrapped into ``[0, 180)``. Squares (``length == width``) keep their
    angle (wrapped): their long side is ambiguous. Idempotent.

    Args:
        boxes: (..., 5) boxes; sizes must be >= 0.

    Returns:
        (..., 5) float64 canonical boxes (a new array).

    Raises:
        ValueError: wrong shape or a negative size.
    """
    b = _as_boxes(boxes).copy()
    _check_sizes(b, "boxes")
    length = b[..., 2].copy()
    width = b[..., 3].copy()
    swap = width > length
    b[..., 2] = np.where(swap, width, length)
    b[..., 3] = np.where(swap, length, width)
    b[..., 4] = _wrap180(b[..., 4] + np.where(swap, 90.0, 0.0))
    return b


def _axes(b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Half-length and half-width vectors ``(ux, uy, vx, vy)`` of (..., 5) boxes."""
    c, s = cos_sin_deg(b[..., 4])
    hl = 0.5 * b[..., 2]
    hw = 0.5 * b[..., 3]
    return hl * c, hl * s, -hw * s, hw * c


def corners(boxes: ArrayLike) -> FloatArray:
    """The four corners of rotated boxes.

    Order (see the module docstring): ``c0 -> c1`` runs along the length axis ``+u``
    (the long side for canonical boxes), ``c1 -> c2`` along ``+v``; counter-clockwise in a
    y-up frame (positive shoelace area of the raw coordinates), clockwise on screen.
    Boxes need not be canonical.

    Args:
        boxes: (N, 5) boxes (or (..., 5); a single (5,) box gives (4, 2)).

    Returns:
        (N, 4, 2) float64 corners ``(x, y)``.
    """
    b = _as_boxes(boxes)
    ux, uy, vx, vy = _axes(b)
    cx = b[..., 0]
    cy = b[..., 1]
    out = np.empty(b.shape[:-1] + (4, 2), dtype=np.float64)
    out[..., 0, 0] = cx - ux - vx
    out[..., 0, 1] = cy - uy - vy
    out[..., 1, 0] = cx + ux - vx
    out[..., 1, 1] = cy + uy - vy
    out[..., 2, 0] = cx + ux + vx
    out[..., 2, 1] = cy + uy + vy
    out[..., 3, 0] = cx - ux + vx
    out[..., 3, 1] = cy - uy + vy
    return out


def _fit_rect_directions(pts: FloatArray, dirs: FloatArray) -> FloatArray:
    """Min-area box of point sets over candidate length directions.

    Args:
        pts: (N, P, 2) points, already centred (any origin; the result is in the same frame).
        dirs: (N, D, 2) candidate directions (any length; zero vectors are skipped).

    Returns:
        (N, 5) boxes, canonical. Among directions whose area is within a relative 1e-9 of
        the minimum the first one wins (so ties resolve deterministically).
    """
    n = pts.shape[0]
    norm = np.hypot(dirs[..., 0], dirs[..., 1])  # (N, D)
    valid = norm > 0
    safe = np.where(valid, norm, 1.0)
    ux = dirs[..., 0] / safe
    uy = dirs[..., 1] / safe
    px = pts[:, None, :, 0]
    py = pts[:, None, :, 1]
    pu = px * ux[..., None] + py * uy[..., None]  # (N, D, P)
    pv = -px * uy[..., None] + py * ux[..., None]
    umin, umax = pu.min(-1), pu.max(-1)
    vmin, vmax = pv.min(-1), pv.max(-1)
    area = (umax - umin) * (vmax - vmin)
    area = np.where(valid, area, np.inf)
    amin = area.min(-1, keepdims=True)
    near = area <= amin + 1e-9 * np.abs(amin)
    k = np.argmax(near, axis=-1)  # first near-minimal direction
    rows = np.arange(n)
    out = np.zeros((n, 5), dtype=np.float64)
    any_valid = valid.any(-1)
    kx, ky = ux[rows, k], uy[rows, k]
    mu = 0.5 * (umin[rows, k] + umax[rows, k])
    mv = 0.5 * (vmin[rows, k] + vmax[rows, k])
    out[:, 0] = np.where(any_valid, mu * kx - mv * ky, 0.0)
    out[:, 1] = np.where(any_valid, mu * ky + mv * kx, 0.0)
    out[:, 2] = np.where(any_valid, umax[rows, k] - umin[rows, k], 0.0)
    out[:, 3] = np.where(any_valid, vmax[rows, k] - vmin[rows, k], 0.0)
    out[:, 4] = np.where(any_valid, np.degrees(np.arctan2(ky, kx)), 0.0)
    return normalize(out)


_PAIRS = np.array([(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])


def from_corners(poly: ArrayLike) -> FloatArray:
    """The rotated box of quadrilaterals (e.g. DOTA / YOLO-OBB labels).

    The minimum-area rectangle enclosing the four points, found over the directions of all
    six point pairs (which include every hull edge, whatever the corner order). Exact (to
    rounding) for rectangles in any corner order; for a general quadrilateral it is its
    minimum-area enclosing rectangle. When both side directions of a rectangle tie, the
    direction ``p0 -> p1`` is preferred, so ``from_corners(corners(b))`` returns
    ``normalize(b)`` (for squares only up to the ambiguous 90° relabelling). Four equal
    points give a zero-size box at that point, angle 0.

    Args:
        poly: (N, 4, 2) corner points (or (4, 2) for one box).

    Returns:
        (N, 5) canonical boxes (or (5,)).
    """
    p = np.asarray(poly, dtype=np.float64)
    if p.ndim < 2 or p.shape[-2:] != (4, 2):
        raise ValueError(f"poly: expected shape (..., 4, 2), got {p.shape}")
    lead = p.shape[:-2]
    p = p.reshape(-1, 4, 2)
    centre = p.mean(axis=1, keepdims=True)
    q = p - centre
    dirs = q[:, _PAIRS[:, 1]] - q[:, _PAIRS[:, 0]]
    out = _fit_rect_directions(q, dirs)
    out[:, :2] += centre[:, 0]
    return out.reshape(lead + (5,))


def to_poly8(boxes: ArrayLike) -> FloatArray:
    """Flat corner lists ``x0 y0 x1 y1 x2 y2 x3 y3`` (corner order of :func:`corners`).

    Args:
        boxes: (N, 5).

    Returns:
        (N, 8) float64.
    """
    c = corners(boxes)
    return c.reshape(c.shape[:-2] + (8,))


def from_poly8(poly8: ArrayLike) -> FloatArray:
    """Inverse of :func:`to_poly8` (any quadrilateral, see :func:`from_corners`).

    Args:
        poly8: (N, 8) ``x0 y0 ... x3 y3``.

    Returns:
        (N, 5) canonical boxes.
    """
    p = np.asarray(poly8, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 8:
        raise ValueError(f"poly8: expected shape (..., 8), got {p.shape}")
    return from_corners(p.reshape(p.shape[:-1] + (4, 2)))


def _convex_hull(q: FloatArray) -> FloatArray | None:
    """Hull vertices (H, 2) of centred points, counter-clockwise; None when degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(q)
    except (QhullError, ValueError):
        return None
    return q[hull.vertices]


def min_area_box(points: ArrayLike) -> FloatArray:
    """The minimum-area rotated rectangle of a 2D point set (rotating calipers).

    The hull comes from qhull (scipy, float64); every hull edge direction is tried (the
    optimum has a side on a hull edge). Degenerate sets: one distinct point gives a
    zero-size box ``(x, y, 0, 0, 0)``; collinear points (including two points) give a box
    of width 0 along their line.

    Args:
        points: (M, 2) points, M >= 1, finite.

    Returns:
        (5,) canonical box.

    Raises:
        ValueError: empty, wrong shape or non-finite points.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points: expected shape (M, 2), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError("points: empty point set has no bounding box")
    if not np.all(np.isfinite(p)):
        raise ValueError("points: must be finite")
    centre = p.mean(axis=0)
    q = p - centre
    spread = np.abs(q).max()
    if spread == 0.0:
        return np.array([centre[0], centre[1], 0.0, 0.0, 0.0])
    hull = _convex_hull(q) if p.shape[0] >= 3 else None
    if hull is None:
        # Collinear (or nearly, as qhull judges): the principal axis is the direction.
        _, _, vt = np.linalg.svd(q, full_matrices=False)
        dirs = vt[:1][None]
        box = _fit_rect_directions(q[None], dirs)[0]
        if box[3] <= 1e-12 * spread:  # exactly collinear up to rounding
            box[3] = 0.0
    else:
        box = min_area_box_of_hull(hull)
    box[:2] += centre
    return box


def min_area_box_of_hull(hull: ArrayLike) -> FloatArray:
    """The minimum-area rotated rectangle of a convex polygon (rotating calipers: every edge
    direction is tried, the optimum has a side on one).

    Args:
        hull: (H, 2) vertices of a convex polygon in order, H >= 3 (e.g. of
            :func:`mgbt.geometry.polygon.convex_hull`, which needs no scipy).

    Returns:
        (5,) canonical box.
    """
    hull = np.asarray(hull, dtype=np.float64).reshape(-1, 2)
    dirs = np.roll(hull, -1, axis=0) - hull  # (H, 2) edge directions
    h = hull.shape[0]
    step = max(1, (1 << 20) // h)  # bound the (directions x hull) work arrays
    cands = np.concatenate([_fit_rect_directions(hull[None], dirs[None, s : s + step]) for s in range(0, h, step)])
    areas = cands[:, 2] * cands[:, 3]
    return cands[int(np.argmin(areas))]


def aabb(boxes: ArrayLike) -> FloatArray:
    """Axis-aligned bounds of rotated boxes.

    Args:
        boxes: (N, 5).

    Returns:
        (N, 4) float64 ``x_min, y_min, x_max, y_max``.
    """
    b = _as_boxes(boxes)
    ex, ey = _half_extents(b)
    return np.stack([b[..., 0] - ex, b[..., 1] - ey, b[..., 0] + ex, b[..., 1] + ey], axis=-1)


def _half_extents(b: FloatArray) -> tuple[FloatArray, FloatArray]:
    c, s = cos_sin_deg(b[..., 4])
    c, s = np.abs(c), np.abs(s)
    hl = 0.5 * np.abs(b[..., 2])
    hw = 0.5 * np.abs(b[..., 3])
    return hl * c + hw * s, hl * s + hw * c


def axis_aligned(boxes: ArrayLike) -> FloatArray:
    """The upright box enclosing each rotated box, in canonical form.

    Same centre; sides along the image axes; angle 0 when the x extent is at least the y
    extent, else 90 (length along image y). For the rotated-vs-axis-aligned ablation.

    Args:
        boxes: (N, 5).

    Returns:
        (N, 5) canonical boxes with angle 0 or 90.
    """
    b = _as_boxes(boxes)
    ex, ey = _half_extents(b)
    wide = ex >= ey
    out = np.empty_like(b)
    out[..., 0] = b[..., 0]
    out[..., 1] = b[..., 1]
    out[..., 2] = 2.0 * np.where(wide, ex, ey)
    out[..., 3] = 2.0 * np.where(wide, ey, ex)
    out[..., 4] = np.where(wide, 0.0, 90.0)
    return out


def scale(boxes: ArrayLike, length_factor: ArrayLike, width_factor: ArrayLike | None = None) -> FloatArray:
    """Grow or shrink boxes about their centres.

    The paper's ``C'(rob)`` is ``scale(boxes, 1.5, 1.5)``. The result is normalised (a
    width grown past the length is relabelled).

    Args:
        boxes: (N, 5).
        length_factor: scalar or (N,) factor on ``length``, >= 0.
        width_factor: scalar or (N,) factor on ``width``, >= 0; default: ``length_factor``.

    Returns:
        (N, 5) canonical boxes.
    """
    b = _as_boxes(boxes).copy()
    lf = np.asarray(length_factor, dtype=np.float64)
    wf = lf if width_factor is None else np.asarray(width_factor, dtype=np.float64)
    if np.any(lf < 0) or np.any(wf < 0):
        raise ValueError("scale: factors must be >= 0")
    b[..., 2] = b[..., 2] * lf
    b[..., 3] = b[..., 3] * wf
    return normalize(b)


def _local_inside(x: FloatArray, y: FloatArray, box: FloatArray) -> BoolArray:
    """Closed (with :data:`INSIDE_TOL`) inside test of coordinates against one box."""
    c, s = cos_sin_deg(box[4])
    dx = x - box[0]
    dy = y - box[1]
    lu = dx * c + dy * s
    lv = -dx * s + dy * c
    return (np.abs(lu) <= 0.5 * box[2] + INSIDE_TOL) & (np.abs(lv) <= 0.5 * box[3] + INSIDE_TOL)


def _as_one_box(box: ArrayLike) -> FloatArray:
    b = np.asarray(box, dtype=np.float64)
    if b.shape != (5,):
        raise ValueError(f"box: expected shape (5,), got {b.shape}")
    _check_sizes(b, "box")
    return b


def points_in_rbox(points: ArrayLike, box: ArrayLike) -> BoolArray:
    """Which points lie in a rotated box (edges included, within :data:`INSIDE_TOL`).

    Args:
        points: (M, 2) ``(x, y)``.
        box: (5,) one box (need not be canonical).

    Returns:
        (M,) bool.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points: expected shape (M, 2), got {p.shape}")
    b = _as_one_box(box)
    return _local_inside(p[:, 0], p[:, 1], b)


def rbox_pixel_mask(box: ArrayLike, shape: tuple[int, int]) -> BoolArray:
    """Pixels whose centres lie in a rotated box.

    Pixel ``(row, col)`` has its centre at ``(x, y) = (col, row)``; the test is the one of
    :func:`points_in_rbox`, evaluated only inside the box's bounding rectangle clipped to
    the image.

    Args:
        box: (5,) one box.
        shape: ``(H, W)`` of the image (extra trailing dimensions are ignored).

    Returns:
        (H, W) bool.
    """
    h, w = int(shape[0]), int(shape[1])
    mask = np.zeros((h, w), dtype=bool)
    r0, c0, window = rbox_pixel_window(box, (h, w))
    mask[r0 : r0 + window.shape[0], c0 : c0 + window.shape[1]] = window
    return mask


def rbox_pixel_window(box: ArrayLike, shape: tuple[int, int]) -> tuple[int, int, BoolArray]:
    """:func:`rbox_pixel_mask` restricted to the box's bounding rectangle clipped to the image.

    Args:
        box: (5,) one box.
        shape: ``(H, W)`` of the image.

    Returns:
        ``(r0, c0, window)``: ``window`` (h, w) bool is the mask of rows ``r0 .. r0 + h - 1``
        and columns ``c0 .. c0 + w - 1``; (0, 0) when the box misses the image.
    """
    b = _as_one_box(box)
    h, w = int(shape[0]), int(shape[1])
    empty = (0, 0, np.zeros((0, 0), dtype=bool))
    if h == 0 or w == 0 or not np.all(np.isfinite(b)):
        return empty
    # Scalar arithmetic: a planner lifts one box at a time, and numpy's per-call overhead
    # on (5,) arrays was most of the cost.
    cx, cy, hl, hw = float(b[0]), float(b[1]), 0.5 * abs(float(b[2])), 0.5 * abs(float(b[3]))
    c, s = cos_sin_deg1(float(b[4]))
    ex, ey = hl * abs(c) + hw * abs(s), hl * abs(s) + hw * abs(c)
    c0 = max(int(np.ceil(cx - ex - INSIDE_TOL)), 0)
    c1 = min(int(np.floor(cx + ex + INSIDE_TOL)), w - 1)
    r0 = max(int(np.ceil(cy - ey - INSIDE_TOL)), 0)
    r1 = min(int(np.floor(cy + ey + INSIDE_TOL)), h - 1)
    if c1 < c0 or r1 < r0:
        return empty
    dx = np.arange(c0, c1 + 1, dtype=np.float64)[None, :] - cx
    dy = np.arange(r0, r1 + 1, dtype=np.float64)[:, None] - cy
    lu = np.abs(dx * c + dy * s)
    lv = np.abs(dy * c - dx * s)
    return r0, c0, (lu <= hl + INSIDE_TOL) & (lv <= hw + INSIDE_TOL)


def cos_sin_deg1(angle_deg: float) -> tuple[float, float]:
    """:func:`cos_sin_deg` of one angle, as Python floats (exact at multiples of 90°)."""
    a = float(angle_deg)
    q = a / 90.0
    if np.isfinite(q) and q == round(q):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(q)) % 4]
    r = math.radians(a)
    return math.cos(r), math.sin(r)
    x0, y0, x1, y1 = aabb(b)
    c0 = max(int(np.ceil(x0 - INSIDE_TOL)), 0)
    c1 = min(int(np.floor(x1 + INSIDE_TOL)), w - 1)
    r0 = max(int(np.ceil(y0 - INSIDE_TOL)), 0)
    r1 = min(int(np.floor(y1 + INSIDE_TOL)), h - 1)
    if c1 < c0 or r1 < r0:
        return mask
    xs = np.arange(c0, c1 + 1, dtype=np.float64)[None, :]
    ys = np.arange(r0, r1 + 1, dtype=np.float64)[:, None]
    mask[r0 : r1 + 1, c0 : c1 + 1] = _local_inside(xs, ys, b)
    return mask
