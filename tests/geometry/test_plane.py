"""Tests for mgbt.geometry.plane (the lead's RANSAC table plane)."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry.plane import fit_plane


def _tilted_table(tilt_deg, n=20000, noise=0.001, outliers=0.3, seed=0):
    """Points of a table 0.6 m from the camera, tilted about camera x, plus clutter above it."""
    rng = np.random.default_rng(seed)
    t = np.radians(tilt_deg)
    normal = np.array([0.0, -np.sin(t), -np.cos(t)])  # toward the camera
    u = np.array([1.0, 0, 0])
    v = np.cross(normal, u)
    origin = -0.6 * normal
    k = int(n * (1 - outliers))
    a = rng.uniform(-0.3, 0.3, size=(k, 2))
    table = origin + a[:, :1] * u + a[:, 1:] * v + rng.normal(0, noise, (k, 1)) * normal
    b = rng.uniform(-0.1, 0.1, size=(n - k, 2))
    clutter = origin + b[:, :1] * u + b[:, 1:] * v + rng.uniform(0.01, 0.08, (n - k, 1)) * normal
    return np.concatenate([table, clutter]).astype(np.float32), normal, origin


@pytest.mark.parametrize("tilt", [0.0, 20.0, 40.0])
def test_fit_plane_tilted_with_clutter(tilt):
    pts, normal, origin = _tilted_table(tilt)
    pl = fit_plane(pts, 0.004, 200, 5000, 0)
    assert pl.normal @ normal > 0.9999  # toward the camera
    assert abs(pl.height(origin[None].astype(np.float32))[0]) < 1e-3
    assert pl.height(np.zeros((1, 3), np.float32))[0] == pytest.approx(0.6, abs=2e-3)
    assert 0.6 < pl.inlier_fraction < 0.8


def test_basis_right_handed_u_along_camera_x():
    pts, normal, _ = _tilted_table(30.0)
    pl = fit_plane(pts, 0.004, 200, 5000, 0)
    b = pl.basis()
    assert np.allclose(b @ b.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(b) == pytest.approx(1.0)
    assert np.allclose(b[2], pl.normal)
    assert b[0] @ [1, 0, 0] > 0.999


def test_deterministic_and_errors():
    pts, _, _ = _tilted_table(10.0)
    a, b = fit_plane(pts, seed=3), fit_plane(pts, seed=3)
    assert np.array_equal(a.normal, b.normal) and a.offset == b.offset
    with pytest.raises(ValueError):
        fit_plane(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        fit_plane(np.zeros((10, 3)))  # all the same point


def test_table_noise_sigma_reads_the_noise_below_the_plane() -> None:
    from mgbt.geometry.plane import table_noise_sigma

    rng = np.random.default_rng(0)
    table = rng.normal(0.0, 0.002, 50000)
    things = rng.uniform(0.005, 0.1, 20000)  # objects, towels, flying pixels: all above
    floor = np.full(3000, -0.7)  # past the table's edge
    assert table_noise_sigma(np.concatenate([table, things, floor])) == pytest.approx(0.002, rel=0.03)
    assert table_noise_sigma(things) is None  # nothing below: no estimate


def test_the_nearer_parallel_plane_is_the_table_not_a_bigger_floor():
    """A tilted view whose floor (0.7 m below) holds more points than the table top: the
    dominant plane is the floor, the table is the parallel one nearer the camera. A plate 2 cm
    up (a robot's base) is no nearer table: within the gap. Off (nearer_gap None): the floor."""
    from mgbt.geometry.plane import fit_plane

    rng = np.random.default_rng(4)
    n = np.array([0.0, -0.6, -0.8])  # toward the camera at the origin

    def plane_points(k, offset, lo, hi):
        u = np.cross(n, [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        a, b = rng.uniform(lo, hi, (2, k))
        return -offset * n + a[:, None] * u + b[:, None] * v + rng.normal(0, 0.001, (k, 1)) * n

    table = plane_points(3000, 0.7, -0.3, 0.3)
    floor = plane_points(6000, 1.4, -1.0, 1.0)
    plate = plane_points(1200, 0.68, 0.35, 0.5)
    pts = np.concatenate([table, floor, plate])
    assert abs(fit_plane(pts, nearer_gap=None).offset - 1.4) < 0.01
    got = fit_plane(pts, nearer_gap=0.2, nearer_share=0.3)
    assert abs(got.offset - 0.7) < 0.01 and abs(abs(got.normal @ n) - 1) < 1e-3
    assert abs(fit_plane(np.concatenate([table, plate]), nearer_gap=0.2).offset - 0.7) < 0.01  # the plate: no
