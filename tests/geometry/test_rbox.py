"""Tests for mgbt.geometry.rbox: canonical form, corners, fits, bounds, masks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mgbt.geometry.rbox import (
    aabb,
    axis_aligned,
    corners,
    cos_sin_deg,
    from_corners,
    from_poly8,
    min_area_box,
    normalize,
    points_in_rbox,
    rbox_pixel_mask,
    scale,
    to_poly8,
)

FAST = settings(derandomize=True, max_examples=60, deadline=None)

coord = st.floats(-500, 500, allow_nan=False)
size = st.floats(0, 200, allow_nan=False)
angle = st.one_of(st.floats(-720, 720, allow_nan=False), st.sampled_from([0.0, 45.0, 90.0, 180.0, -90.0, 179.999]))
box_st = st.tuples(coord, coord, size, size, angle).map(lambda t: np.array(t, dtype=np.float64))


def _rand_boxes(seed: int, n: int, min_size: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[
        rng.uniform(-300, 300, n),
        rng.uniform(-300, 300, n),
        rng.uniform(min_size, 100, n),
        rng.uniform(min_size, 100, n),
        rng.uniform(-360, 360, n),
    ]


def _angle_close(a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> bool:
    d = np.mod(np.asarray(a) - np.asarray(b) + 90.0, 180.0) - 90.0
    return bool(np.all(np.abs(d) <= tol))


def _box_close(a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> bool:
    return bool(np.allclose(a[..., :4], b[..., :4], atol=tol, rtol=0)) and _angle_close(a[..., 4], b[..., 4], tol)


# ---------------------------------------------------------------- normalize


@FAST
@given(box_st)
def test_normalize_canonical_and_idempotent(b: np.ndarray) -> None:
    n = normalize(b)
    assert n.shape == (5,)
    assert n[2] >= n[3]
    assert 0.0 <= n[4] < 180.0
    assert np.array_equal(normalize(n), n)
    assert {n[2], n[3]} == {b[2], b[3]}


def test_normalize_swaps_and_wraps() -> None:
    got = normalize([[1, 2, 4, 8, 10], [0, 0, 8, 4, -30], [0, 0, 8, 4, 540], [0, 0, 8, 4, -1e-17], [0, 0, 8, 4, -0.0]])
    np.testing.assert_array_equal(got[0], [1, 2, 8, 4, 100])
    np.testing.assert_array_equal(got[1], [0, 0, 8, 4, 150])
    np.testing.assert_array_equal(got[2], [0, 0, 8, 4, 0])
    assert got[3, 4] == 0.0  # np.mod(-1e-17, 180) rounds to 180.0; must stay in [0, 180)
    assert got[4, 4] == 0.0 and not np.signbit(got[4, 4])


def test_normalize_square_keeps_angle_and_rejects_negative() -> None:
    np.testing.assert_array_equal(normalize([0, 0, 5, 5, 200]), [0, 0, 5, 5, 20])
    with pytest.raises(ValueError):
        normalize([0, 0, -1, 2, 0])
    with pytest.raises(ValueError):
        normalize(np.zeros((3, 4)))


# ---------------------------------------------------------------- corners


def test_corners_order_documented() -> None:
    c = corners([10.0, 20.0, 8.0, 4.0, 0.0])
    np.testing.assert_array_equal(c, [[6, 18], [14, 18], [14, 22], [6, 22]])
    # 90°: the long side runs along image +y.
    c = corners([0.0, 0.0, 8.0, 4.0, 90.0])
    np.testing.assert_array_equal(c, [[2, -4], [2, 4], [-2, 4], [-2, -4]])


@FAST
@given(box_st)
def test_corners_geometry(b: np.ndarray) -> None:
    c = corners(b)
    assert c.shape == (4, 2)
    np.testing.assert_allclose(c.mean(axis=0), b[:2], atol=1e-9)
    x, y = c[:, 0], c[:, 1]
    signed = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    np.testing.assert_allclose(signed, b[2] * b[3], rtol=1e-9, atol=1e-7)  # positive: ccw in y-up
    e01 = c[1] - c[0]
    np.testing.assert_allclose(np.hypot(*e01), b[2], atol=1e-9)
    np.testing.assert_allclose(np.hypot(*(c[2] - c[1])), b[3], atol=1e-9)
    if b[2] > 1e-3:
        assert _angle_close(np.degrees(np.arctan2(e01[1], e01[0])), b[4], 1e-6)


def test_corners_batch_shapes() -> None:
    assert corners(np.zeros((0, 5))).shape == (0, 4, 2)
    assert corners(np.zeros((3, 5))).shape == (3, 4, 2)
    assert to_poly8(np.zeros((3, 5))).shape == (3, 8)


# ---------------------------------------------------------------- from_corners, poly8


def test_from_corners_round_trip_random() -> None:
    b = _rand_boxes(0, 500)
    b = b[np.abs(b[:, 2] - b[:, 3]) > 1e-3]  # squares round-trip only up to a 90° relabel
    got = from_corners(corners(b))
    assert _box_close(got, normalize(b))
    got = from_poly8(to_poly8(b))
    assert _box_close(got, normalize(b))


@FAST
@given(box_st)
def test_from_corners_round_trip(b: np.ndarray) -> None:
    got = from_corners(corners(b))
    n = normalize(b)
    tol = 1e-9 * (1.0 + np.abs(b[:4]).max())
    np.testing.assert_allclose(got[:4], n[:4], atol=tol)
    if n[2] - n[3] > 1e-6 * (1.0 + n[2]):
        assert _angle_close(got[4], n[4], 1e-6)


def test_from_corners_any_corner_order() -> None:
    b = np.array([50.0, 40.0, 30.0, 12.0, 33.0])
    c = corners(b)
    for order in ([0, 1, 2, 3], [3, 2, 1, 0], [2, 3, 0, 1], [1, 2, 3, 0], [0, 2, 1, 3]):
        assert _box_close(from_corners(c[order]), b, 1e-9), order


def test_from_corners_square_round_trip_as_polygon() -> None:
    b = np.array([3.0, 4.0, 10.0, 10.0, 37.0])
    got = from_corners(corners(b))
    assert _box_close(got, b, 1e-9)  # tie-break prefers the p0 -> p1 direction


def test_from_corners_general_quad_is_min_area_enclosing() -> None:
    rng = np.random.default_rng(3)
    quads = rng.uniform(0, 100, (200, 4, 2))
    boxes = from_corners(quads)
    for q, b in zip(quads, boxes):
        (cx, cy), (w, h), _ = cv2.minAreaRect(q.astype(np.float32))
        assert b[2] * b[3] <= w * h * (1 + 1e-4) + 1e-3
        c, s = cos_sin_deg(b[4])
        d = q - b[:2]
        lu = d[:, 0] * c + d[:, 1] * s
        lv = -d[:, 0] * s + d[:, 1] * c
        assert np.all(np.abs(lu) <= b[2] / 2 + 1e-9) and np.all(np.abs(lv) <= b[3] / 2 + 1e-9)


def test_from_corners_degenerate() -> None:
    np.testing.assert_array_equal(from_corners(np.full((4, 2), 7.0)), [7, 7, 0, 0, 0])
    seg = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(from_corners(seg), [5, 0, 10, 0, 0], atol=1e-12)
    with pytest.raises(ValueError):
        from_corners(np.zeros((3, 2)))


# ---------------------------------------------------------------- min_area_box


@pytest.mark.parametrize("seed", range(5))
def test_min_area_box_recovers_rectangle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = normalize([rng.uniform(0, 600), rng.uniform(0, 400), rng.uniform(20, 200), rng.uniform(5, 19), rng.uniform(0, 360)])
    c, s = cos_sin_deg(b[4])
    local = rng.uniform(-0.5, 0.5, (300, 2)) * b[2:4]
    edge = np.c_[rng.uniform(-0.5, 0.5, 40) * b[2], np.full(40, 0.5 * b[3])]
    local = np.vstack([local, edge, -edge, [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]] * b[2:4]])
    pts = np.c_[local[:, 0] * c - local[:, 1] * s, local[:, 0] * s + local[:, 1] * c] + b[:2]
    got = min_area_box(rng.permutation(pts))
    assert _box_close(got, b, 1e-7)


def test_min_area_box_matches_opencv_area() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = rng.normal(size=(50, 2)) * rng.uniform(1, 50, 2) + rng.uniform(0, 500, 2)
        got = min_area_box(pts)
        (_, _), (w, h), _ = cv2.minAreaRect(pts.astype(np.float32))
        np.testing.assert_allclose(got[2] * got[3], w * h, rtol=1e-4)
        c, s = cos_sin_deg(got[4])
        d = pts - got[:2]
        assert np.all(np.abs(d[:, 0] * c + d[:, 1] * s) <= got[2] / 2 + 1e-9)
        assert np.all(np.abs(-d[:, 0] * s + d[:, 1] * c) <= got[3] / 2 + 1e-9)


def test_min_area_box_degenerate() -> None:
    np.testing.assert_array_equal(min_area_box([[3.0, 4.0]]), [3, 4, 0, 0, 0])
    np.testing.assert_array_equal(min_area_box([[3.0, 4.0]] * 5), [3, 4, 0, 0, 0])
    got = min_area_box([[0.0, 0.0], [3.0, 4.0]])
    np.testing.assert_allclose(got, [1.5, 2.0, 5.0, 0.0, np.degrees(np.arctan2(4, 3))], atol=1e-12)
    got = min_area_box([[0.0, 10.0], [0.0, 0.0], [0.0, 3.0], [0.0, 10.0]])
    np.testing.assert_allclose(got, [0.0, 5.0, 10.0, 0.0, 90.0], atol=1e-12)
    with pytest.raises(ValueError):
        min_area_box(np.zeros((0, 2)))
    with pytest.raises(ValueError):
        min_area_box([[0.0, np.nan], [1.0, 1.0], [2.0, 0.0]])


# ---------------------------------------------------------------- aabb, axis_aligned, scale


@FAST
@given(box_st)
def test_aabb_matches_corners(b: np.ndarray) -> None:
    c = corners(b)
    np.testing.assert_allclose(aabb(b), [*c.min(axis=0), *c.max(axis=0)], atol=1e-9)


def test_axis_aligned() -> None:
    b = _rand_boxes(1, 200)
    up = axis_aligned(b)
    assert set(np.unique(up[:, 4])) <= {0.0, 90.0}
    assert np.all(up[:, 2] >= up[:, 3])
    np.testing.assert_allclose(aabb(up), aabb(b), atol=1e-9)
    upright = np.array([[5.0, 5.0, 10.0, 4.0, 0.0], [5.0, 5.0, 10.0, 4.0, 90.0], [1.0, 2.0, 4.0, 10.0, 180.0]])
    np.testing.assert_array_equal(axis_aligned(upright), normalize(upright))


def test_scale() -> None:
    b = np.array([[10.0, 20.0, 8.0, 4.0, 30.0], [0.0, 0.0, 6.0, 5.0, 170.0]])
    g = scale(b, 1.5)
    np.testing.assert_array_equal(g, [[10, 20, 12, 6, 30], [0, 0, 9, 7.5, 170]])
    g = scale(b, 1.0, 2.0)  # the second one's width passes its length: relabelled
    np.testing.assert_array_equal(g, [[10, 20, 8, 8, 30], [0, 0, 10, 6, 80]])
    np.testing.assert_array_equal(scale(b, np.array([2.0, 1.0]), 1.0)[:, 2], [16, 6])
    with pytest.raises(ValueError):
        scale(b, -1.0)


# ---------------------------------------------------------------- points / masks


@pytest.mark.parametrize(
    "box",
    [
        [10.0, 10.0, 4.0, 2.0, 0.0],
        [20.5, 10.5, 9.0, 3.0, 90.0],
        [30.0, 25.0, 30.0, 8.0, 33.0],
        [2.0, 3.0, 40.0, 12.0, 125.0],  # partly outside the image
        [-50.0, -50.0, 10.0, 5.0, 10.0],  # wholly outside
        [15.0, 15.0, 10.0, 0.0, 0.0],  # zero width: the pixels on the segment
        [15.0, 15.0, 0.0, 0.0, 0.0],
    ],
)
def test_pixel_mask_agrees_with_points(box: list[float]) -> None:
    h, w = 40, 50
    mask = rbox_pixel_mask(box, (h, w))
    assert mask.shape == (h, w) and mask.dtype == bool
    rows, cols = np.mgrid[0:h, 0:w]
    pts = np.c_[cols.ravel(), rows.ravel()].astype(np.float64)
    np.testing.assert_array_equal(mask.ravel(), points_in_rbox(pts, box))


def test_pixel_mask_counts() -> None:
    assert rbox_pixel_mask([10.0, 10.0, 4.0, 2.0, 0.0], (30, 30)).sum() == 5 * 3  # edges included
    assert rbox_pixel_mask([10.0, 10.0, 4.0, 2.0, 90.0], (30, 30)).sum() == 3 * 5
    m = rbox_pixel_mask([10.0, 10.0, 4.0, 2.0, 90.0], (30, 30))
    assert m[8:13, 9:12].all() and m.sum() == 15  # long side along rows (image y)
    assert rbox_pixel_mask([15.0, 15.0, 10.0, 0.0, 0.0], (30, 30)).sum() == 11
    big = rbox_pixel_mask([100.0, 100.0, 1000.0, 1000.0, 17.0], (30, 40))
    assert big.all()


def test_points_in_rbox_rotated() -> None:
    box = np.array([0.0, 0.0, 10.0, 2.0, 45.0])
    pts = np.array([[3.0, 3.0], [-3.0, -3.0], [3.0, -3.0], [0.0, 0.0], [3.5355339059327378, 3.5355339059327378]])
    np.testing.assert_array_equal(points_in_rbox(pts, box), [True, True, False, True, True])
    with pytest.raises(ValueError):
        points_in_rbox(pts, np.zeros((1, 5)))


def test_cos_sin_deg_exact() -> None:
    c, s = cos_sin_deg(np.array([0.0, 90.0, 180.0, 270.0, -90.0, 450.0, 30.0]))
    np.testing.assert_array_equal(c[:6], [1, 0, -1, 0, 0, 0])
    np.testing.assert_array_equal(s[:6], [0, 1, 0, -1, -1, 1])
    np.testing.assert_allclose([c[6], s[6]], [np.sqrt(3) / 2, 0.5], atol=1e-15)
