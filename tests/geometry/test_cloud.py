"""The one back-projection (mgbt.geometry.cloud) and heights above a plane of depth pixels."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry.cloud import MAX_RANGE_M, backproject, depth_to_cloud, project, valid_points
from mgbt.geometry.plane import Plane, TableFit, height_map, pixel_heights


def _depth(h=30, w=40, seed=0):
    rng = np.random.default_rng(seed)
    d = (0.6 + 0.1 * rng.random((h, w))).astype(np.float32)
    d[::7, ::5] = np.nan
    d[3, :10] = 0.0
    d[4, :3] = -1.0
    d[5, 5] = np.inf
    return d


@pytest.mark.parametrize(
    "K",
    [
        np.array([[50.0, 0, 19.5], [0, 52.0, 14.5], [0, 0, 1]]),
        np.array([[50.0, 0.7, 19.5], [0, 52.0, 14.5], [0, 0, 1]]),  # skew
        np.array([[50.0, 0.0, 19.5], [0.9, 52.0, 14.5], [0, 0, 1]]),  # y depends on the column
    ],
    ids=["plain", "skew", "lower"],
)
def test_valid_points_are_the_pinhole_model(K):
    d = _depth()
    pts, pix, z = valid_points(d, K)
    assert pts.dtype == np.float32 and pix.dtype == np.int64 and z.shape == (d.size,)
    ok = np.isfinite(d) & (d > 0)
    assert np.array_equal(pix, np.flatnonzero(ok))
    rows, cols = np.divmod(pix, d.shape[1])
    ref = (np.linalg.inv(K) @ np.stack([cols, rows, np.ones_like(cols)]).astype(np.float64)).T * d.ravel()[pix, None]
    np.testing.assert_allclose(pts, ref, rtol=0, atol=2e-6)
    np.testing.assert_allclose(project(pts, K), np.stack([cols, rows], axis=1), atol=1e-3)


def test_far_points_are_no_reading():
    K = np.array([[50.0, 0, 19.5], [0, 52.0, 14.5], [0, 0, 1]])
    d = _depth()
    d[10, 10] = 1e30
    pts, pix, _ = valid_points(d, K)
    assert d.shape[1] * 10 + 10 not in set(pix.tolist())
    assert np.all(np.abs(pts) <= MAX_RANGE_M)


def test_cloud_and_dense_backprojection_are_valid_points():
    K = np.array([[50.0, 0.3, 19.5], [0, 52.0, 14.5], [0, 0, 1]])
    d = _depth()
    pts, pix, _ = valid_points(d, K)
    dense = backproject(d, K).reshape(-1, 3)
    assert np.array_equal(dense[pix], pts)
    assert np.isnan(np.delete(dense, pix, axis=0)).all()
    cloud = depth_to_cloud(d, K, stride=3)
    rows, cols = np.divmod(cloud.pixels, d.shape[1])
    assert np.all(rows % 3 == 0) and np.all(cols % 3 == 0)
    keep = np.isin(pix, cloud.pixels)
    assert np.array_equal(cloud.points, pts[keep])  # the same bits, whatever the stride


def test_heights_of_pixels_are_the_planes_heights_of_their_points():
    K = np.array([[50.0, 0.3, 19.5], [0, 52.0, 14.5], [0, 0, 1]])
    d = _depth()
    n = np.array([0.1, -0.3, -1.0])
    plane = Plane(normal=n / np.linalg.norm(n), offset=0.62)
    pts, pix, z = valid_points(d, K)
    h = pixel_heights(z, K, d.shape, plane, pix)
    assert h.dtype == np.float32 and h.shape == (len(pix),)
    np.testing.assert_allclose(h, plane.height(pts), rtol=0, atol=2e-6)
    hmap = height_map(d, K, plane)
    assert hmap.shape == d.shape and hmap.dtype == np.float32
    assert np.array_equal(hmap.reshape(-1)[pix], h)
    assert np.isnan(np.delete(hmap.reshape(-1), pix)).all()  # 0, negative, NaN: no reading


def test_table_fit_defaults_are_the_configs():
    from mgbt.config import TableConfig

    assert TableFit.of(TableConfig()) == TableFit()


@pytest.mark.parametrize("max_points", [3, 7, 100, 5000])
@pytest.mark.parametrize(
    "K",
    [
        np.array([[50.0, 0.7, 19.5], [0, 52.0, 14.5], [0, 0, 1]]),
        np.array([[50.0, 0.0, 19.5], [0.9, 52.0, 14.5], [0, 0, 1]]),
    ],
    ids=["skew", "lower"],
)
def test_sampled_valid_points_are_valid_points_strided_to_the_bit(K, max_points):
    from mgbt.geometry.cloud import sampled_valid_points

    for far in (False, True):
        d = _depth(seed=max_points)
        if far:
            d[10, 10] = 1e30  # dropped as no reading: the sampling shifts with it
        pts = valid_points(d, K)[0]
        step = max(1, -(-len(pts) // max_points))
        got = sampled_valid_points(d, K, max_points)
        assert len(got) <= max_points and got.dtype == np.float32
        assert np.array_equal(got, pts[::step])


def test_table_plane_of_a_depth_is_the_scenes_fit_to_the_bit():
    from mgbt.geometry.plane import fit_table_plane, table_plane

    rng = np.random.default_rng(3)
    H, W = 120, 160
    K = np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    v, u = np.mgrid[0:H, 0:W]
    d = (0.7 + 0.0005 * (v - 60) + 0.0003 * rng.standard_normal((H, W))).astype(np.float32)
    d[40:60, 50:90] -= 0.05  # a box
    d[rng.random((H, W)) < 0.1] = np.nan
    for fit in (TableFit(), TableFit(sample_points=500, seed=2)):
        a = table_plane(d, K, fit)
        b = fit_table_plane(valid_points(d, K)[0], fit)
        assert np.array_equal(a.normal, b.normal) and a.offset == b.offset
