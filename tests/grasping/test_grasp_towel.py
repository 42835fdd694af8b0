"""Towel grasps on wrinkles (paper §III-C, §IV-B), with and without exclusion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.grasping import grasp_scenes as gs
from tests.grasping.grasp_tabletop import Camera, render
from mgbt.grasping.lift import lift_detections
from mgbt.grasping.scene import build_planning_scene
from mgbt.grasping.towel import exclusion_regions, rects_overlap, towel_grasp


def _setup(cfg, name, tilt, *args):
    cam, depth, det, boxes = getattr(gs, name)(tilt, *args)
    sc = build_planning_scene((depth, cam.K), cfg)
    return cam, sc, lift_detections(sc, det, cfg), boxes


def _world_xy(cam, p):
    """Camera-frame point -> world (table) x, y."""
    return (cam.R_wc @ p + cam.eye)[:2]


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_one_clear_ridge_grasped_on_it_and_across(cfg, tilt):
    cam, sc, objs, _ = _setup(cfg, "towel_one_ridge", tilt)
    res = towel_grasp(sc, objs, cfg, exclude=False)
    assert res.found and res.wrinkle.kind == "ridge" and res.wrinkle.status == "chosen"
    x, y, yaw, length, height, sigma = gs.RIDGE
    d = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw))])
    q = _world_xy(cam, res.grasp.position) - [x, y]
    assert abs(q @ [-d[1], d[0]]) < 0.004  # on the ridge line
    assert abs(q @ d) < 0.25 * length  # near its middle
    assert abs(res.grasp.closing_axis @ cam.camera_dir([*d, 0])) < 0.1  # across it
    assert res.grasp.opening == cfg.towel.opening_m and res.grasp.kind == "towel"
    # the paper's pinch (the default): pressed into the cloth below the crest (base 12 mm + ridge 18 mm)
    crest = 0.012 + height
    assert sc.to_table(res.grasp.position)[2] == pytest.approx(crest - cfg.towel.press_depth_m, abs=0.003)
    # towel.pinch.fit: the pads open beyond the fold's feet (a Gaussian's 30 % foot: 1.55 sigma
    # from the crest, widened by the height map's smoothing) and come down beside the fold to its
    # feet's height (base 12 mm + 30 % of the 18 mm rise), not into it
    from mgbt.config import load_config

    fit = load_config(None, ["towel.pinch.fit=true"])
    g = towel_grasp(sc, objs, fit, exclude=False).grasp
    pc = fit.towel.pinch
    assert 2 * 1.55 * sigma + 2 * pc.clearance_m - 0.002 <= g.opening <= 2 * 3.0 * sigma + 2 * pc.clearance_m
    q = _world_xy(cam, g.position) - [x, y]
    assert abs(q @ [-d[1], d[0]]) < 0.004  # still on the ridge line
    z = sc.to_table(g.position)[2]
    assert 0.012 - pc.press_m - 0.002 <= z <= 0.012 + 0.5 * height
    assert z < crest - fit.towel.press_depth_m - 0.003
    assert res.excluded == () and res.n_excluded_points == 0


def test_a_pinch_whose_hand_body_meets_a_tall_neighbour_is_rejected(cfg):
    """towel.body_check: the fingers and the exclusion margin are clear of the tall box, the
    hand's body above them (V(P)) is not; without the check the ridge is grasped."""
    from mgbt.config import load_config

    cam, sc, objs, _ = _setup(cfg, "towel_ridge_beside_tall_box", 0.0)
    off = towel_grasp(sc, objs, load_config(None, ["towel.body_check=false"]), exclude=True)
    assert off.found and off.wrinkle.kind == "ridge"
    assert np.linalg.norm(_world_xy(cam, off.grasp.position) - gs.RIDGE[:2]) < 0.02
    res = towel_grasp(sc, objs, cfg, exclude=True)
    ridge = [w for w in res.wrinkles if w.kind == "ridge" and np.linalg.norm(
        _world_xy(cam, sc.to_camera(np.array([*w.center_uv, w.crest_height]))) - gs.RIDGE[:2]) < 0.02]
    assert ridge and ridge[0].status == "rejected" and "the hand's body meets" in ridge[0].reason
    if res.found:  # anything chosen instead lies where the body clears the box
        assert np.linalg.norm(_world_xy(cam, res.grasp.position) - gs.RIDGE[:2]) > 0.02


def test_the_bigger_ridge_ranks_first(cfg):
    cam, sc, objs, _ = _setup(cfg, "towel_two_ridges", 0.0)
    res = towel_grasp(sc, objs, cfg, exclude=False)
    ridges = [w for w in res.wrinkles if w.kind == "ridge"]
    assert len(ridges) >= 2 and ridges[0].score > ridges[1].score
    assert np.linalg.norm(_world_xy(cam, res.grasp.position) - gs.RIDGE[:2]) < 0.03


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_towel_over_box_never_grasped_within_the_margin(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "towel_over_box", tilt)
    res = towel_grasp(sc, objs, cfg, exclude=True)
    assert res.found
    assert len(res.excluded) == 1 and res.excluded[0].kind == "covered" and res.n_excluded_points > 1000
    # the tall ridge beside the box was considered and rejected
    assert any(w.status == "rejected" and "excluded region" in w.reason for w in res.wrinkles)
    _assert_clear(cam, res, boxes[0], cfg)
    # without exclusion, wrinkles within the margin of the box are candidates
    free = towel_grasp(sc, objs, cfg, exclude=False)
    assert free.found and not free.excluded
    assert any(_box_distance(cam, w.center, boxes[0]) < cfg.towel.exclusion_margin_m for w in free.wrinkles)


@pytest.mark.parametrize("fallback", ["highest", "none"])
def test_only_a_ridge_near_the_box(cfg, fallback):
    c = cfg.model_copy(update={"towel": cfg.towel.model_copy(update={"fallback": fallback})})
    cam, sc, objs, boxes = _setup(c, "towel_over_box", 0.0, True)
    res = towel_grasp(sc, objs, c, exclude=True)
    if res.found:
        assert fallback == "highest" and res.wrinkle.kind == "highest"
        _assert_clear(cam, res, boxes[0], c)
    else:
        assert fallback == "none" and "clear of the excluded" in res.reason


def _box_distance(cam, p_cam, spec):
    q = _world_xy(cam, p_cam) - [spec.x, spec.y]
    a = spec.axis
    loc = np.array([q @ a, q @ [-a[1], a[0]]])
    return float(np.linalg.norm(np.maximum(np.abs(loc) - [0.5 * spec.length, 0.5 * spec.width], 0)))


def _assert_clear(cam, res, spec, cfg):
    """The whole gripper footprint stays at least the margin from the hidden box."""
    g = res.grasp
    gc = cfg.gripper
    across = np.cross(-g.approach_axis, g.closing_axis)
    half_c = 0.5 * g.opening + gc.finger_thickness_m
    for sc_ in (-1, 1):
        for sa in (-1, 1):
            corner = g.position + sc_ * half_c * g.closing_axis + sa * 0.5 * gc.finger_width_m * across
            assert _box_distance(cam, corner, spec) >= cfg.towel.exclusion_margin_m - 0.002


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_flat_towel_falls_back_to_the_highest_patch(cfg, tilt):
    cam, sc, objs, _ = _setup(cfg, "towel_flat", tilt)
    res = towel_grasp(sc, objs, cfg, exclude=False)
    assert res.found and res.wrinkle.kind == "highest"
    assert np.all(np.abs(_world_xy(cam, res.grasp.position)) < 0.15)  # on the towel
    none = cfg.model_copy(update={"towel": cfg.towel.model_copy(update={"fallback": "none"})})
    res2 = towel_grasp(sc, objs, none, exclude=False)
    assert not res2.found and "no wrinkle" in res2.reason


def test_nothing_above_the_table(cfg):
    cam = Camera(tilt_deg=20.0)
    sc = build_planning_scene((render(cam, []), cam.K), cfg)
    res = towel_grasp(sc, [], cfg)
    assert not res.found and res.reason == "nothing above the table"


def test_rigid_regions_grow_1p5(cfg):
    cam, sc, objs, boxes = _setup(cfg, "isolated", 0.0)
    (r,) = exclusion_regions(sc, objs, cfg)
    assert r.kind == "rigid" and r.expand == 1.5 and r.source == "box3d"
    assert np.allclose(r.box.extents[:2], 1.5 * np.array([objs[0].length, objs[0].width]))
    from dataclasses import replace

    (r2,) = exclusion_regions(sc, [replace(objs[0], liftable=False, box=None)], cfg)
    assert r2.source == "rbox" and r2.box.extents[0] > 1.5 * 0.09  # the 2D box cast on the table
    res = towel_grasp(sc, objs, cfg, exclude=True)
    assert res.n_excluded_points == res.excluded[0].n_points == sc.n_above  # the box was all there was
    assert not res.found and "excluded region" in res.reason


def test_rects_overlap():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert rects_overlap(sq, sq + 0.5) and rects_overlap(sq, sq + [1.0, 0])
    assert not rects_overlap(sq, sq + [1.01, 0])
    diamond = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float) * 0.7 + [2.2, 0.5]
    assert not rects_overlap(sq, diamond)


def test_wrinkle_footprint_is_the_grasps(cfg):
    from mgbt.grasping.towel import _grasp_footprint_uv, _wrinkle_footprint_uv, find_wrinkles, pinch_place

    cam, sc, objs, _ = _setup(cfg, "towel_one_ridge", 35.0)
    res = towel_grasp(sc, objs, cfg, exclude=False)
    _, hm = find_wrinkles(sc, sc.grid.uvh, cfg)
    a = _wrinkle_footprint_uv(res.wrinkle, pinch_place(res.wrinkle, hm, cfg), cfg)
    b = _grasp_footprint_uv(sc, res.grasp, cfg)
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    assert np.all(d.min(axis=1) < 1e-9)


def test_regions_given_are_used_as_given_not_computed_again(cfg, monkeypatch):
    import json

    from mgbt.grasping import exclusion as towel_mod
    from mgbt.grasping.towel import excluded_mask

    cam, sc, objs, _ = _setup(cfg, "towel_over_box", 0.0)
    own = towel_grasp(sc, objs, cfg, exclude=True)
    _removed, regions = excluded_mask(sc, exclusion_regions(sc, objs, cfg))
    assert all(r.point_index is not None and len(r.point_index) == r.n_points for r in regions)

    def fail(*a, **k):
        raise AssertionError("the regions were computed again")

    monkeypatch.setattr(towel_mod, "exclusion_regions", fail)
    monkeypatch.setattr(towel_mod, "_points_in_footprint", fail)
    given = towel_grasp(sc, objs, cfg, exclude=True, regions=regions)
    assert json.dumps(given.to_json()) == json.dumps(own.to_json())
    assert given.n_excluded_points == own.n_excluded_points > 0
    # () = no exclusion, whatever exclude says
    none = towel_grasp(sc, objs, cfg, exclude=True, regions=())
    assert none.excluded == () and none.n_excluded_points == 0
