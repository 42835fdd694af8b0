"""Towels: bumps over covered objects, ridges a wrinkle detector can find, a flat towel is flat."""

from __future__ import annotations

import numpy as np

from mgbt.geometry.rbox import rbox_pixel_mask
from mgbt.geometry.plane import height_map
from mgbt.sim.scene import Towel, Wrinkle
from mgbt.sim.towel import build_towel


def test_covered_objects_make_bumps_in_the_noisy_depth(full_frames) -> None:
    bumps = []
    for f in full_frames:
        h = height_map(f.render.depth, f.K, f.plane)
        for row, k in enumerate(f.gt_objects):
            t = f.truth[int(k)]
            if not t.covered:
                continue
            towel = f.scene.towels[t.under_towel]
            m = rbox_pixel_mask(f.gt_rboxes[row], h.shape) & np.isfinite(h)
            bump = float(np.percentile(h[m], 90))
            obj_h = f.scene.objects[int(k)].size[2]
            assert bump > towel.thickness + 0.015, (bump, towel.thickness)
            assert bump > 0.7 * obj_h
            bumps.append(bump)
    assert len(bumps) >= 3


def _flat(xy):
    return np.zeros(len(xy), np.float32), np.full(len(xy), -1)


def test_flat_towel_without_wrinkles_is_its_thickness() -> None:
    t = Towel(center=(0.0, 0.0), yaw=0.3, size=(0.3, 0.25), thickness=0.004, color=(1, 1, 1))
    s = build_towel(t, _flat)
    inner = s.keep.copy()
    inner[:3] = inner[-3:] = False
    inner[:, :3] = inner[:, -3:] = False
    assert np.allclose(s.top[inner & (s.top > 0.001)], 0.004, atol=1e-6)
    assert s.triangles.max() < len(s.vertices)
    area = s.keep.sum() * 0.0025**2
    assert abs(area - 0.3 * 0.25) < 0.01


def test_wrinkles_stand_up_as_ridges() -> None:
    w = Wrinkle(center=(0.0, 0.0), angle=0.5, length=0.15, height=0.02, sigma=0.008)
    t = Towel(center=(0.1, -0.05), yaw=0.0, size=(0.3, 0.3), thickness=0.004, color=(1, 1, 1), wrinkles=[w])
    s = build_towel(t, _flat)
    crest = s.wrinkles[0]["crest"]
    assert len(crest) >= 5
    mid = crest[len(crest) // 2]
    assert mid[2] > 0.004 + 0.015  # the crest stands ~2 cm above the cloth
    # 3 cm to the side of the crest the cloth is flat again
    side = np.array([mid[0] - 0.03 * np.sin(0.5), mid[1] + 0.03 * np.cos(0.5)])
    gx = np.argmin(np.abs(s.xs - (side[0] - 0.1)))
    gy = np.argmin(np.abs(s.ys - (side[1] + 0.05)))
    assert s.top[gy, gx] < 0.004 + 0.003


def test_towel_over_a_box_drapes_and_lists_it() -> None:
    from mgbt.sim.render import build_geometry
    from mgbt.sim.scene import Scene, camera_from_pose, make_object

    cam = camera_from_pose(320, 240, 300, 300, 159.5, 119.5, 0.7, 0.0, 0.0)
    box = make_object("box", (0.0, 0.0), 0.2, (0.09, 0.06, 0.05))
    t = Towel(center=(0.01, 0.0), yaw=0.0, size=(0.3, 0.3), thickness=0.005, color=(1, 1, 1))
    g = build_geometry(Scene(kind="covered", seed=[], camera=cam, objects=[box], towels=[t]))
    s = g.towels[0]
    assert s.covers == [0]
    assert s.top.max() >= 0.05 + 0.005 - 1e-6  # over the box
    assert np.all(s.top + 1e-6 >= s.support)  # never inside what lies beneath
    # the cloth falls off the box over a few centimetres, not straight down
    j = np.argmin(np.abs(s.xs - 0.07))
    i = np.argmin(np.abs(s.ys - 0.0))
    assert 0.006 < s.top[i, j] < 0.05
