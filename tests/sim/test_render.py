"""Rendering: deterministic arrays, the table where it should be, the noise model."""

from __future__ import annotations

import numpy as np

from tests.sim.simframes import SMALL, render
from mgbt.geometry.plane import height_map
from mgbt.sim.render import TOWEL_ID0


def test_same_seed_same_arrays() -> None:
    a = render(2, 5, SMALL, kind="covered")
    b = render(2, 5, SMALL, kind="covered")
    for key in ("depth", "rgb", "instance_ids", "depth_clean"):
        x, y = getattr(a.render, key), getattr(b.render, key)
        assert np.array_equal(x, y, equal_nan=True), key
    assert np.array_equal(a.gt_rboxes, b.gt_rboxes) and np.array_equal(a.gt_classes, b.gt_classes)
    assert a.scene_json == b.scene_json
    c = render(2, 6, SMALL, kind="covered")
    assert not np.array_equal(a.render.rgb, c.render.rgb)


def test_empty_table_depth_is_the_table_plane() -> None:
    f = render(1, 0, SMALL, kind="empty", noise=False)
    assert np.all(f.render.instance_ids == -1)
    h = height_map(f.render.depth_clean, f.K, f.plane)
    assert np.abs(h).max() < 1e-5
    assert np.all(np.isfinite(f.render.depth))


def test_instance_ids_follow_the_convention(full_frames) -> None:
    for f in full_frames:
        ids = np.unique(f.render.instance_ids)
        n, m = len(f.scene.objects), len(f.scene.towels)
        ok = (ids == -1) | ((ids >= 0) & (ids < n)) | ((ids >= TOWEL_ID0) & (ids < TOWEL_ID0 + m))
        assert ok.all(), ids
        assert f.render.instance_ids.dtype == np.int32


def test_depth_noise_holes_quantisation_and_size(full_frames) -> None:
    for f in full_frames[:6]:
        d, c = f.render.depth, f.render.depth_clean
        holes = np.isnan(d).mean()
        assert 0.0005 < holes < 0.15, holes
        v = d[np.isfinite(d)]
        assert np.allclose(np.round(v * 1000.0), v * 1000.0, atol=1e-3)  # 1 mm steps
        err = np.abs(d - c)[np.isfinite(d)]
        assert np.median(err) < 0.0015 and np.percentile(err, 99) < 0.006


def test_normals_face_the_camera(full_frames) -> None:
    f = full_frames[4]
    n = f.render.normals
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-4)
    rays = f.scene.camera.pixel_rays_camera()
    assert np.all((n * rays).sum(-1) <= 1e-5)  # every normal points back toward the camera
