"""Convex polygons: intersection (the footprint of an object whose depth is mostly holes), points inside."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry.iou import polygon_area, rotated_iou
from mgbt.geometry.polygon import clip_convex, convex_hull, lattice_in_hull, points_in_convex
from mgbt.geometry.rbox import corners


def test_overlapping_squares():
    a = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    b = a + 1.0
    got = clip_convex(a, b[::-1])  # either vertex order
    assert polygon_area(got) == pytest.approx(1.0)
    assert np.allclose(np.sort(got, axis=0), [[1, 1], [1, 1], [2, 2], [2, 2]])


def test_disjoint_and_contained():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert clip_convex(a, a + 5.0).shape == (0, 2)
    inner = 0.25 + 0.5 * a
    assert polygon_area(clip_convex(a, inner)) == pytest.approx(0.25)
    assert polygon_area(clip_convex(inner, a)) == pytest.approx(0.25)


def test_area_matches_the_rotated_iou_kernel():
    rng = np.random.default_rng(3)
    for _ in range(50):
        b = np.column_stack([rng.uniform(-2, 2, (2, 2)), rng.uniform(0.5, 3, (2, 2)), rng.uniform(0, 180, 2)])
        pa, pb = corners(b)
        inter = polygon_area(clip_convex(pa, pb))
        a1, a2 = b[0, 2] * b[0, 3], b[1, 2] * b[1, 3]
        iou = float(rotated_iou(b[:1], b[1:])[0, 0])
        assert inter / (a1 + a2 - inter) == pytest.approx(iou, abs=1e-6)


def test_points_in_convex_grows_by_the_margin():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.array([[0.5, 0.5], [1.05, 0.5], [0.5, -0.15], [1.05, 1.05], [2.0, 0.5]])
    assert points_in_convex(pts, square).tolist() == [True, False, False, False, False]
    assert points_in_convex(pts, square, 0.1).tolist() == [True, True, False, True, False]
    assert points_in_convex(pts, square[::-1], 0.1).tolist() == [True, True, False, True, False]  # either order
    assert not points_in_convex(pts, square[:2]).any()  # a segment holds nothing


def _reference_hull(points: np.ndarray) -> np.ndarray:
    """The monotone chain on every point, no prefilter (what convex_hull must equal)."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), 12), axis=0)
    if len(pts) <= 2:
        return pts

    def chain(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]) <= 0:
                out.pop()
            out.append(p)
        return out

    xy = pts.tolist()
    return np.array(chain(xy)[:-1] + chain(xy[::-1])[:-1])


@pytest.mark.parametrize("kind", ["gauss", "lattice", "ring", "collinear", "rows"])
def test_convex_hull_with_its_prefilter_is_the_whole_chain(kind):
    rng = np.random.default_rng(7)
    for n in (3, 20, 33, 200, 1500):
        if kind == "gauss":
            p = rng.normal(size=(n, 2))
        elif kind == "lattice":  # duplicates and collinear points on the extremes' polygon
            p = rng.integers(0, 12, size=(n, 2)).astype(float)
        elif kind == "ring":
            a = rng.uniform(0, 2 * np.pi, n)
            p = np.c_[np.cos(a), np.sin(a)] * rng.uniform(0.9, 1.0, (n, 1))
        elif kind == "collinear":
            x = rng.uniform(-1, 1, n)
            p = np.c_[x, 0.5 * x]
        else:  # a region's row ends, as the table's extent passes them
            r = np.arange(n) // 2
            p = np.c_[np.where(np.arange(n) % 2, 3.0 + 0.1 * np.sin(r), -2.0 - 0.05 * r), r * 0.01]
        assert np.array_equal(convex_hull(p), _reference_hull(p))


def test_points_in_convex_inner_box_changes_no_answer():
    """Many points: those in a box inside the polygon are taken without the edge tests."""
    rng = np.random.default_rng(3)
    for _ in range(40):
        poly = rng.normal(size=(int(rng.integers(3, 25)), 2))
        pts = np.round(rng.normal(size=(5000, 2)) * 0.8, 2)  # on a lattice: some on the edges' lines
        margin = float(rng.choice([0.0, 0.02]))
        hull = convex_hull(poly)
        e = np.roll(hull, -1, axis=0) - hull
        r = pts[:, None, :] - hull[None]
        cross = (e[None, :, 0] * r[..., 1] - e[None, :, 1] * r[..., 0]) / np.hypot(e[:, 0], e[:, 1])[None]
        assert np.array_equal(points_in_convex(pts, poly, margin), np.all(cross >= -margin, axis=1))


def test_lattice_in_hull_is_points_in_convex_on_the_meshgrid():
    hull = convex_hull(np.array([[2.3, 1.1], [9.7, 3.0], [7.2, 8.6], [1.5, 6.0]]))
    xs, ys = np.arange(0, 12), np.arange(-1, 10)
    gx, gy = np.meshgrid(xs, ys)
    want = points_in_convex(np.stack([gx.ravel(), gy.ravel()], axis=1), hull).reshape(gx.shape)
    got = lattice_in_hull(hull, xs, ys)
    assert got.shape == (len(ys), len(xs)) and np.array_equal(got, want) and want.any() and not want.all()
    assert not lattice_in_hull(hull[:2], xs, ys).any()  # a segment holds nothing
