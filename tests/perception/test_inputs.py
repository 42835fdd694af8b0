"""The detector input: GBD puts the height above the table in the red channel."""

from __future__ import annotations

import numpy as np

from mgbt.geometry.plane import Plane, height_map
from mgbt.perception.inputs import compose_input, input_channels


def _scene(tilt_free: bool = True):
    H, W = 40, 60
    K = np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]])
    depth = np.full((H, W), 0.7, np.float32)
    depth[10:20, 10:30] = 0.64  # a 6 cm box on a table 0.7 m away, camera straight down
    plane = Plane(normal=np.array([0.0, 0.0, -1.0]), offset=0.7)
    return depth, K, plane


def test_height_map_and_gbd_channels() -> None:
    depth, K, plane = _scene()
    h = height_map(depth, K, plane)
    assert np.allclose(h[15, 15], 0.06, atol=1e-5) and np.allclose(h[0, 0], 0.0, atol=1e-5)
    rgb = np.full(depth.shape + (3,), 100, np.uint8)
    rgb[..., 1], rgb[..., 2] = 150, 200
    gbd = compose_input(rgb, depth, K, "gbd", depth_range_m=0.15, plane=plane)
    assert gbd.shape == rgb.shape and gbd.dtype == np.uint8
    assert gbd[15, 15, 0] == round(0.06 / 0.15 * 255) and gbd[0, 0, 0] == 0
    assert (gbd[..., 1] == 150).all() and (gbd[..., 2] == 200).all()  # green and blue kept
    assert compose_input(rgb, depth, K, "rgbd", 0.15, plane).shape == depth.shape + (4,)
    assert (compose_input(rgb, depth, K, "rgb", 0.15, plane) == rgb).all()
    assert input_channels("rgbd") == 4 and input_channels("gbd") == 3


def test_missing_depth_reads_as_table_not_as_tall() -> None:
    depth, K, plane = _scene()
    depth[0:5, 0:5] = 0.0
    depth[5:8, 0:5] = np.nan
    gbd = compose_input(None, depth, K, "gbd", 0.15, plane)
    assert (gbd[0:8, 0:5, 0] == 0).all()
    assert np.isnan(height_map(depth, K, plane)[0, 0])


def test_plane_fitted_when_not_given() -> None:
    depth, K, _ = _scene()
    gbd = compose_input(None, depth, K, "gbd", 0.15)
    assert abs(int(gbd[15, 15, 0]) - round(0.06 / 0.15 * 255)) <= 1


def test_fill_holes_fills_holes_on_objects_and_leaves_those_at_the_table():
    """detector.fill_holes_px: a hole inside an object (a dark face) takes the object's height;
    a hole between an object and the table (a projector's shadow), and one in the table, stay 0."""
    from mgbt.perception.inputs import fill_holes

    d8 = np.zeros((40, 60), np.uint8)
    d8[10:30, 10:30] = 200  # an object
    holes = np.zeros_like(d8, dtype=bool)
    holes[15:20, 15:20] = True  # inside it
    holes[10:30, 30:33] = True  # its shadow, beside it on the table
    holes[5:8, 45:50] = True  # in the table
    d8[holes] = 0
    out = fill_holes(d8, holes, 3)
    assert (out[15:20, 15:20] == 200).all()
    assert (out[10:30, 30:33] == 0).all() and (out[5:8, 45:50] == 0).all()
    assert (out[~holes] == d8[~holes]).all()
    assert fill_holes(d8, holes, 0) is d8  # off
    big = d8.copy()
    bh = np.zeros_like(holes)
    bh[11:29, 11:29] = True  # a hole wider than twice the steps: only its rim band fills
    big[bh] = 0
    got = fill_holes(big, bh, 3)
    assert (got[11:14, 11:29] == 200).all() and (got[20, 20] == 0)
