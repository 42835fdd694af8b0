"""Scene sampling: pure data, deterministic, physically plausible layouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.sim.scene import KINDS, SceneParams, polygon_gap, sample_scene


def _scene(i: int, kind: str | None = None, params: SceneParams = SceneParams()):
    return sample_scene(np.random.default_rng([11, i]), params, kind=kind, seed=(11, i))


def test_same_generator_state_gives_the_same_scene() -> None:
    a, b = _scene(3), _scene(3)
    assert a.kind == b.kind and len(a.objects) == len(b.objects) and len(a.towels) == len(b.towels)
    for oa, ob in zip(a.objects, b.objects):
        assert np.array_equal(oa.center, ob.center) and np.array_equal(oa.size, ob.size)
    assert np.array_equal(a.camera.T_base_camera, b.camera.T_base_camera)


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_has_its_content(kind: str) -> None:
    for i in range(6):
        s = _scene(i, kind)
        assert s.kind == kind
        if kind == "empty":
            assert not s.objects and not s.towels
        elif kind == "towel_only":
            assert not s.objects and s.towels
        elif kind == "covered":
            assert s.objects and s.towels
        else:
            assert s.objects


def test_objects_rest_on_the_table_apart_or_touching_never_overlapping() -> None:
    for i in range(40):
        s = _scene(i)
        for o in s.objects:
            assert o.center[2] == pytest.approx(o.size[2] / 2)
            assert abs(o.rotation[2, 2] - 1.0) < 1e-12  # lying flat
            if o.shape == "cylinder":
                assert o.size[1] == o.size[2]
            assert o.size[0] >= o.size[1]
        fps = [o.footprint() for o in s.objects]
        for a in range(len(fps)):
            for b in range(a + 1, len(fps)):
                assert polygon_gap(fps[a], fps[b]) >= 0.0, (i, a, b)


def test_crowded_scenes_have_touching_pairs_and_clear_scenes_do_not() -> None:
    touching = 0
    for i in range(8):
        s = _scene(i, "crowded_rigid")
        fps = [o.footprint() for o in s.objects]
        gaps = [polygon_gap(fps[a], fps[b]) for a in range(len(fps)) for b in range(a + 1, len(fps))]
        touching += any(g < 0.005 for g in gaps)
        c = _scene(i, "clear_rigid")
        fps = [o.footprint() for o in c.objects]
        assert all(polygon_gap(fps[a], fps[b]) >= 0.05 for a in range(len(fps)) for b in range(a + 1, len(fps)))
    assert touching >= 7


def test_camera_pose_height_and_tilt_within_range() -> None:
    p = SceneParams(tilt_deg=(0.0, 40.0))
    for i in range(20):
        cam = _scene(i, "empty", p).camera
        R = cam.R_bc
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert 0.6 <= cam.position[2] <= 0.8
        tilt = math.degrees(math.acos(-R[2, 2]))  # optical axis vs straight down
        assert 0.0 <= tilt <= 40.0 + 1e-9
        assert 570 <= cam.K[0, 0] <= 630


def test_towel_sizes_follow_sim_towel_size_m_and_aspect() -> None:
    """Napkins by default (0.25-0.40 m); real hand and bath towels when asked, the short side
    the aspect times the long one, both kept in the range."""
    from dataclasses import replace

    big = replace(SceneParams(), towel_size_m=(0.5, 0.9), towel_aspect=(0.45, 0.6))
    for params, (lo, hi) in ((SceneParams(), (0.25, 0.40)), (big, (0.5, 0.9))):
        sizes = [t.size for i in range(12) for kind in ("towel_only", "covered") for t in _scene(i, kind, params).towels]
        assert len(sizes) >= 12
        for long, short in sizes:
            assert lo - 1e-9 <= short <= long <= hi + 1e-9
    for i in range(12):
        for t in _scene(i, "towel_only", big).towels:
            long, short = t.size
            # the aspect, unless the short side was held at the range's bottom
            assert short == pytest.approx(0.5) or 0.45 - 1e-9 <= short / long <= 0.6 + 1e-9
