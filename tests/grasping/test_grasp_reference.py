"""The reference policy (the oracle of the behaviour tree) on constructed scenes, and records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.grasping import grasp_scenes as gs
from tests.grasping.grasp_tabletop import Camera, render
from mgbt.grasping.records import make_grasp, quaternion_xyzw, rounded
from mgbt.grasping.reference import BRANCHES, plan_reference
from mgbt.grasping.scene import build_planning_scene
from mgbt.detections import Detections

CASES = [
    ("isolated", "rigid", "grasp_rigid"),
    ("side_by_side_shifted", "rigid", "grasp_rigid"),
    ("pair_and_free", "rigid", "grasp_rigid"),
    ("ring", "rigid_rotated", "grasp_rigid"),
    ("tight_ring", "push", "push"),
    ("too_wide", "rigid", "grasp_rigid"),  # 1.5 w = 90 mm is over 85 mm; w + 2 x 10 mm fits: clamped
    ("too_wide_to_clamp", "none", "none"),  # 78 mm + 2 x 5 mm does not fit 85 mm: pushing would not help
    ("can_6cm", "rigid", "grasp_rigid"),
    ("towel_one_ridge", "towel_only", "grasp_towel"),
    ("towel_over_box", "towel_covered", "grasp_towel"),
]


def _plan(cfg, name, tilt):
    cam, depth, det, boxes = getattr(gs, name)(tilt)
    sc = build_planning_scene((depth, cam.K), cfg)
    return plan_reference(sc, det, cfg)


@pytest.mark.parametrize("tilt", gs.TILTS)
@pytest.mark.parametrize("name,branch,action", CASES)
def test_branches(cfg, name, branch, action, tilt):
    out = _plan(cfg, name, tilt)
    assert (out.branch, out.action) == (branch, action), out.reason
    assert out.branch in BRANCHES
    if action.startswith("grasp"):
        assert out.grasp is not None and out.push is None
    if action == "push":
        assert out.push is not None and out.grasp is None and out.target == out.push.target
    j = out.to_json(cfg.class_names)
    if action in ("grasp_rigid", "push"):
        assert j["target"]["class"] in cfg.class_names and len(j["target"]["rbox"]) == 5
        assert len(j["attempts"]) == len(out.attempts) >= 1
    if branch == "towel_covered":
        assert j["excluded"]["n_points"] > 0 and len(j["excluded"]["regions"]) == 1


@pytest.mark.parametrize("tilt", gs.TILTS)
@pytest.mark.parametrize("name", ["too_wide", "can_6cm"])
def test_without_the_clamp_over_limit_objects_are_pushed(cfg, name, tilt):
    paper = cfg.model_copy(update={"rigid": cfg.rigid.model_copy(update={"clamp_opening": False})})
    out = _plan(paper, name, tilt)
    assert (out.branch, out.action) == ("push", "push"), out.reason
    assert [a.within_limit for a in out.attempts] == [False, False]  # one plain, one rotated
    clamped = _plan(cfg, name, tilt)
    assert clamped.attempts[0].clamped and "clamped" in clamped.reason


def test_plans_are_deterministic(cfg):
    a = json.dumps(_plan(cfg, "tight_ring", 35.0).to_json(cfg.class_names), sort_keys=True)
    gs.tight_ring.cache_clear()
    b = json.dumps(_plan(cfg, "tight_ring", 35.0).to_json(cfg.class_names), sort_keys=True)
    assert a == b
    c = json.dumps(_plan(cfg, "towel_over_box", 0.0).to_json(cfg.class_names), sort_keys=True)
    d = json.dumps(_plan(cfg, "towel_over_box", 0.0).to_json(cfg.class_names), sort_keys=True)
    assert c == d and "NaN" not in c


def test_empty_table_and_no_scene(cfg):
    cam = Camera(tilt_deg=30.0)
    sc = build_planning_scene((render(cam, []), cam.K), cfg)
    out = plan_reference(sc, Detections(), cfg)
    assert (out.action, out.branch, out.reason) == ("none", "none", "nothing above the table")
    bad = build_planning_scene((np.full((40, 50), np.nan, np.float32), cam.K), cfg)
    out = plan_reference(bad, Detections(), cfg)
    assert out.action == "none" and "no planning scene" in out.reason


def test_unliftable_detections_give_none(cfg):
    """A detection over depth holes (a dark or shiny object a stereo camera cannot read) has no
    points to lift: none, saying so. (Over bare table it is ignored: nothing stands there.)"""
    cam = Camera()
    depth = render(cam, [])
    depth[170:231, 260:341] = np.nan
    sc = build_planning_scene((depth, cam.K), cfg)
    det = Detections(np.array([[300.0, 200.0, 60.0, 30.0, 10.0]]), [0], [0.9])
    out = plan_reference(sc, det, cfg)
    assert out.action == "none" and "lifted" in out.reason and len(out.attempts) == 2
    bare = build_planning_scene((render(cam, []), cam.K), cfg)
    out = plan_reference(bare, det, cfg)
    assert out.action == "none" and out.objects[0].role == "ignored" and "bare table" in out.objects[0].note


def test_grasp_record_conventions():
    basis = np.eye(3)[[0, 1, 2]] * [1, 1, 1]
    basis = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # camera looking straight down
    g = make_grasp([0.1, 0.2, 0.5], [-1.0, 0.0, 0.0], basis, 0.05)
    assert g.yaw_deg == 0.0 and np.allclose(g.closing_axis, [1, 0, 0])  # canonical sign
    assert np.allclose(g.approach_axis, [0, 0, 1])
    g2 = make_grasp([0, 0, 0.5], [0.0, 1.0, 0.0], basis, 0.05)  # camera +y = -v
    assert g2.yaw_deg == pytest.approx(90.0) and np.allclose(g2.closing_axis, [0, -1, 0])
    r = g2.rotation
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1)
    q = np.array(g2.quaternion_xyzw)
    assert np.linalg.norm(q) == pytest.approx(1) and q[3] >= 0
    # the quaternion is the rotation
    x, y, z, w = q
    m = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    assert np.allclose(m, r)
    for ang in np.linspace(0, 3, 7):
        c, s = np.cos(ang), np.sin(ang)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
        qq = quaternion_xyzw(rot)
        assert qq[3] >= 0 and np.linalg.norm(qq) == pytest.approx(1)
    j = g.to_json()
    assert set(j) == {"position", "closing_axis", "approach_axis", "yaw_deg", "quaternion_xyzw", "opening"}
    assert rounded(np.array([-0.0, 1.23456789, np.nan])) == [0.0, 1.234568, None]
    assert json.dumps(j) == json.dumps(make_grasp([0.1, 0.2, 0.5], [1.0, -0.0, 0.0], basis, 0.05).to_json())
