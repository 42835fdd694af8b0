"""Convex polygons: intersection (the footprint of an object whose depth is mostly holes), points inside."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry.iou import polygon_area, rotated_iou
from mgbt.geometry.polygon import clip_convex, points_in_convex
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
