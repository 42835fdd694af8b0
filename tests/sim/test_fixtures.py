"""The committed fixtures: present, loadable, small, regenerated identically, laid out as intended."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgbt.frame import load_frame
from mgbt.sim.fixtures import FIXTURES, fixture_scene, make_fixture, readme_text
from mgbt.sim.scene import polygon_gap

ROOT = Path(__file__).resolve().parents[2]
FIX = ROOT / "fixtures"
PREFIXES = ("covered_", "rigid_apart_", "rigid_crowded_", "rotate90_", "push_", "towel_only_", "empty_")


@pytest.mark.parametrize("spec", FIXTURES, ids=[f.name for f in FIXTURES])
def test_fixture_loads_with_its_truth(spec) -> None:
    f = load_frame(FIX / f"{spec.name}.npz")
    assert f.depth.shape == (480, 640) and f.rgb is not None and f.instance_ids is not None
    assert f.T_base_camera is not None and f.gt_rboxes is not None and f.gt_classes is not None
    assert f.scene["fixture"]["expect_branch"] == spec.branch
    assert f.scene["kind"] == spec.kind
    assert len(f.gt_rboxes) == sum(o["label_class"] is not None for o in f.scene["objects"])


def test_every_branch_has_a_fixture_and_they_are_small() -> None:
    names = [f.name for f in FIXTURES]
    for prefix in PREFIXES:
        assert any(n.startswith(prefix) for n in names), prefix
    assert any("tilt" in n for n in names)
    total = sum((FIX / f"{n}.npz").stat().st_size for n in names)
    assert total < 8_000_000, total
    readme = (FIX / "README.md").read_text()
    for n in names:
        assert f"`{n}.npz`" in readme
    assert readme_text().splitlines()[0] == readme.splitlines()[0]


def test_regenerating_a_fixture_gives_the_committed_frame() -> None:
    sf = make_fixture("rigid_crowded_pair")
    f = load_frame(FIX / "rigid_crowded_pair.npz")
    assert np.array_equal(sf.render.instance_ids, f.instance_ids)
    assert np.allclose(sf.gt_rboxes, f.gt_rboxes, atol=1e-3)
    both = np.isfinite(f.depth) & np.isfinite(sf.render.depth)
    assert both.mean() > 0.95 and np.allclose(sf.render.depth[both], f.depth[both], atol=1.5e-3)


def _gaps(scene):
    fps = [o.footprint() for o in scene.objects]
    return {(a, b): polygon_gap(fps[a], fps[b]) for a in range(len(fps)) for b in range(a + 1, len(fps))}


def test_layouts_are_clear_cut() -> None:
    # paper parameters: opening 1.5 w (plain), 1.2 h (rotated), limit 0.085 m
    crowded = fixture_scene("rigid_crowded_pair")
    g = _gaps(crowded)
    assert g[(0, 1)] < 0.005 and min(g[(0, 2)], g[(1, 2)]) > 0.08
    assert crowded.objects[1].size[2] >= crowded.objects[0].size[2]
    rot = fixture_scene("rotate90_boxes")
    assert all(v < 0.005 for (a, b), v in _gaps(rot).items() if b == a + 1)
    assert all(1.2 * o.size[0] <= 0.085 for o in rot.objects)
    push = fixture_scene("push_packed")
    assert all(v < 0.005 for (a, b), v in _gaps(push).items() if b == a + 1)
    assert all(1.2 * o.size[0] > 0.085 for o in push.objects)
    apart = fixture_scene("rigid_apart_three")
    assert min(_gaps(apart).values()) > 0.08
    cov = make_fixture("covered_box_can")
    covered = [o for o in cov.scene_json["objects"] if o["covered"]]
    assert len(covered) == 2 and all(o["bump_height"] > 0.04 for o in covered)
