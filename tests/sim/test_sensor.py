"""The stereo depth-sensor model: shadows that grow with height, flying pixels, dark and shiny
holes, per-frame scale and tilt; seeded; the default sensor untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.sim.render import STEREO_BASELINE_M, render_scene
from mgbt.sim.scene import Scene, camera_from_pose, make_object

Z = 0.7  # camera height above the table, straight down
FX = 600.0


def _scene(objects=(), towels=()) -> Scene:
    cam = camera_from_pose(640, 480, FX, FX, 319.5, 239.5, height_m=Z, tilt_deg=0.0, azimuth_rad=math.pi / 2)
    return Scene(kind="test", seed=[0], camera=cam, objects=list(objects), towels=list(towels), table_pattern="plain")


def _box(h: float, color=(0.8, 0.2, 0.2), xy=(0.0, 0.0)):
    return make_object("box", xy, 0.0, (0.10, 0.06, h), color=color)


def test_shadow_left_of_every_object_grows_with_its_height() -> None:
    widths = []
    for h in (0.03, 0.06, 0.09):
        r = render_scene(_scene([_box(h)]), np.random.default_rng(0), sensor="stereo")
        # rows through the box's middle: the run of holes just left of it
        runs = []
        for row in range(225, 256, 3):
            cols = np.nonzero(r.instance_ids[row] == 0)[0]
            c, n = cols.min() - 1, 0
            while c >= 0 and np.isnan(r.depth[row, c]):
                n, c = n + 1, c - 1
            runs.append(n)
        widths.append(float(np.median(runs)))
        expect = FX * STEREO_BASELINE_M * h / ((Z - h) * Z)  # disparity step at the object's edge
        assert abs(widths[-1] - expect) <= 1.5, (h, widths[-1], expect)
    assert widths[0] < widths[1] < widths[2]


def test_flying_pixels_read_between_the_two_sides_of_an_edge() -> None:
    r = render_scene(_scene([_box(0.06)]), np.random.default_rng(1), sensor="stereo")
    top, table = Z - 0.06, Z
    d = r.depth[200:280, 200:440]
    ok = np.isfinite(d)
    between = ok & (d > top + 0.012) & (d < table - 0.012)
    assert between.sum() >= 20  # on the box's outline only: a few tens of pixels
    s = render_scene(_scene([_box(0.06)]), np.random.default_rng(1), sensor="structured").depth[200:280, 200:440]
    assert (np.isfinite(s) & (s > top + 0.012) & (s < table - 0.012)).sum() < between.sum() / 4


def test_holes_on_dark_and_shiny_surfaces() -> None:
    dark, white = _box(0.05, color=(0.05, 0.05, 0.06), xy=(-0.1, 0.0)), _box(0.05, color=(0.9, 0.9, 0.9), xy=(0.1, 0.0))
    can = make_object("can", (0.0, 0.12), 0.0, (0.11, 0.06), color=(0.9, 0.9, 0.9))
    sc = _scene([dark, white, can])
    r = render_scene(sc, np.random.default_rng(2), sensor="stereo")
    hole = np.isnan(r.depth)
    share = [hole[r.instance_ids == k].mean() for k in range(3)]
    assert share[0] > 0.25 and share[1] < 0.05, share
    # the can's strip whose normal looks back along the ray mirrors the pattern away (the
    # cylinder's own normal: the mesh's facets step by 11 degrees)
    rays = sc.camera.pixel_rays()
    P = sc.camera.position + r.depth_clean[..., None] * rays
    rel = P - can.center
    rad = rel - (rel @ can.rotation[:, 0])[..., None] * can.rotation[:, 0]
    cos = np.abs((rad * rays).sum(-1)) / (np.linalg.norm(rad, axis=-1) * np.linalg.norm(rays, axis=-1) + 1e-12)
    facing = (r.instance_ids == 2) & (cos > math.cos(math.radians(4)))
    assert facing.sum() > 40 and hole[facing].mean() > 0.5
    aside = (r.instance_ids == 2) & (cos < math.cos(math.radians(8))) & (cos > math.cos(math.radians(60)))
    assert hole[aside].mean() < 0.1  # the rest of the can reads
    s = render_scene(_scene([dark, white, can]), np.random.default_rng(2), sensor="structured")
    assert np.isnan(s.depth)[s.instance_ids == 0].mean() < 0.1  # the default sensor does not do this


def test_each_frame_has_its_own_small_scale_and_tilt_error() -> None:
    tilts, scales = [], []
    for seed in range(6):
        r = render_scene(_scene(), np.random.default_rng(seed), sensor="stereo")
        K = np.array([[FX, 0, 319.5], [0, FX, 239.5], [0, 0, 1]])
        v, u = np.nonzero(np.isfinite(r.depth))
        z = r.depth[v, u].astype(np.float64)
        pts = np.stack([(u - K[0, 2]) / FX * z, (v - K[1, 2]) / FX * z, z], 1)
        normal = np.linalg.svd(pts - pts.mean(0), full_matrices=False)[2][2]  # least-squares plane
        tilts.append(math.degrees(math.acos(min(1.0, abs(float(normal[2]))))))
        scales.append(float(np.median(z)) / Z - 1.0)
    assert max(tilts) < 1.0 and max(abs(s) for s in scales) < 0.012  # a little, never much
    assert np.std(tilts) > 0.01 and np.std(scales) > 0.0005  # and it differs from frame to frame


def test_stereo_is_seeded_and_the_sensor_is_checked() -> None:
    sc = _scene([_box(0.04)])
    a = render_scene(sc, np.random.default_rng(4), sensor="stereo").depth
    b = render_scene(sc, np.random.default_rng(4), sensor="stereo").depth
    assert a.tobytes() == b.tobytes()
    c = render_scene(sc, np.random.default_rng(4)).depth
    d = render_scene(sc, np.random.default_rng(4), sensor="structured").depth
    assert c.tobytes() == d.tobytes() and c.tobytes() != a.tobytes()
    ideal = render_scene(sc, np.random.default_rng(4), sensor="ideal")
    assert np.array_equal(ideal.depth, ideal.depth_clean)
    with pytest.raises(ValueError, match="unknown sensor 'tof'"):
        render_scene(sc, np.random.default_rng(4), sensor="tof")
