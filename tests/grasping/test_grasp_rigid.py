"""Rigid grasps (paper §III-C, §IV-C) on constructed scenes, untilted and tilted 35 degrees."""

from __future__ import annotations

import numpy as np
import pytest

import grasp_scenes as gs
from mgbt.grasping.lift import lift_detections
from mgbt.grasping.rigid import grasp_tip_height, rigid_attempt, rigid_candidates, rigid_search
from mgbt.grasping.scene import build_planning_scene, count_points_in_boxes


def _setup(cfg, name, tilt):
    cam, depth, det, boxes = getattr(gs, name)(tilt)
    sc = build_planning_scene((depth, cam.K), cfg)
    return cam, sc, lift_detections(sc, det, cfg), boxes


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_isolated_box_grasped_at_centre_with_opening_1p5w(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "isolated", tilt)
    spec = boxes[0]
    res = rigid_search(sc, objs, cfg)
    assert res.found and res.target == 0 and res.sample == 0 and not res.rotated
    g = res.grasp
    assert g.opening == pytest.approx(1.5 * spec.width, abs=0.003)
    assert g.opening == pytest.approx(1.5 * objs[0].width)
    # at the centre, below the top by min(0.5 * height, finger depth)
    tip = spec.height - min(cfg.rigid.depth_fraction * spec.height, cfg.gripper.finger_depth_m)
    want = cam.world_to_camera([spec.x, spec.y, tip])
    assert np.linalg.norm(g.position - want) < 0.002
    # closing across the main axis, approaching along the table normal (not the optical axis)
    assert abs(g.closing_axis @ cam.camera_dir([*spec.axis, 0])) < 0.02
    assert np.allclose(g.approach_axis, -cam.camera_dir([0, 0, 1]), atol=1e-4)
    assert np.allclose(g.rotation[:, 0], g.closing_axis) and np.allclose(g.rotation[:, 2], g.approach_axis)
    a = res.attempts[0]
    assert (a.n_left, a.n_right, a.collision, a.within_limit) == (0, 0, False, True)
    assert len(a.finger_boxes) == 2


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_side_by_side_centre_collides_shifted_sample_wins(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "side_by_side_shifted", tilt)
    res = rigid_search(sc, objs, cfg)
    first = res.attempts[0]
    assert first.target == 0 and first.sample == 0 and first.collision
    assert max(first.n_left, first.n_right) > cfg.rigid.collision_threshold
    assert res.found and res.target == 0 and res.sample == 1
    # P_c - 0.3 h_r along the main axis
    a = objs[0]
    want = a.center_uv - cfg.rigid.sample_offset * a.length * a.axis_uv
    assert np.allclose(sc.to_table(res.grasp.position)[:2], want, atol=1e-9)


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_all_samples_collide_next_candidate_wins(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "pair_and_free", tilt)
    res = rigid_search(sc, objs, cfg)
    assert res.found and res.target == 2 and res.sample == 0
    tried = [(a.target, a.sample, a.collision) for a in res.attempts]
    assert tried[:6] == [(0, 0, True), (0, 1, True), (0, 2, True), (1, 0, True), (1, 1, True), (1, 2, True)]
    assert tried[6] == (2, 0, False)


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_opening_over_the_limit_is_rejected(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "too_wide", tilt)
    res = rigid_search(sc, objs, cfg)
    assert not res.found and len(res.attempts) == 1  # the samples share the opening
    a = res.attempts[0]
    assert not a.within_limit and a.opening > cfg.gripper.max_opening_m and "exceeds" in a.reason
    assert not a.collision
    rot = rigid_search(sc, objs, cfg, rotated=True)
    assert not rot.found and not rot.attempts[0].within_limit
    assert rot.attempts[0].opening == pytest.approx(1.2 * objs[0].length)


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_ring_forces_rotate90(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "ring", tilt)
    plain = rigid_search(sc, objs, cfg)
    assert not plain.found and len(plain.attempts) == 9 and all(a.collision for a in plain.attempts)
    rot = rigid_search(sc, objs, cfg, rotated=True)
    assert rot.found and rot.rotated and rot.target == 0
    o = objs[0]
    g = rot.grasp
    assert g.opening == pytest.approx(1.2 * o.length) and g.opening <= cfg.gripper.max_opening_m
    assert abs(abs(g.closing_axis @ sc.direction(o.axis_uv)) - 1) < 1e-9  # along the length


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_tight_ring_fails_rotated_too(cfg, tilt):
    cam, sc, objs, boxes = _setup(cfg, "tight_ring", tilt)
    assert not rigid_search(sc, objs, cfg).found
    rot = rigid_search(sc, objs, cfg, rotated=True)
    assert not rot.found and len(rot.attempts) == 9
    assert all(a.collision and a.within_limit for a in rot.attempts)


def test_rotated_samples_move_across(cfg):
    cam, sc, objs, boxes = _setup(cfg, "ring", 0.0)
    o = objs[0]
    for s, sign in ((1, -1), (2, 1)):
        a = rigid_attempt(sc, o, s, True, cfg)
        want = o.center_uv + sign * cfg.rigid.sample_offset * o.width * o.minor_uv
        assert np.allclose(sc.to_table(a.grasp.position)[:2], want)
    three = cfg.model_copy(update={"rigid": cfg.rigid.model_copy(update={"rotated_samples": 3})})
    assert rigid_search(sc, objs, three, rotated=True).sample == 0


def test_candidates_order_and_covered_excluded(cfg):
    cam, sc, objs, boxes = _setup(cfg, "pair_and_free", 0.0)
    from dataclasses import replace

    objs = [replace(objs[0], score=0.5), replace(objs[1], score=0.5), replace(objs[2], covered=True)]
    assert [o.index for o in rigid_candidates(objs)] == [0, 1]  # ties by index; covered never
    res = rigid_search(sc, [objs[2]], cfg)
    assert not res.found and res.attempts == () and res.reason == "no rigid candidates"


def test_ablations(cfg):
    cam, sc, objs, boxes = _setup(cfg, "pair_and_free", 0.0)
    off = cfg.model_copy(update={"rigid": cfg.rigid.model_copy(update={"collision_test": False})})
    res = rigid_search(sc, objs, off)
    assert res.found and res.target == 0 and res.sample == 0 and res.attempts[0].n_left == -1
    fixed = cfg.model_copy(update={"rigid": cfg.rigid.model_copy(update={"fixed_opening_m": 0.08})})
    a = rigid_attempt(sc, objs[2], 0, False, fixed)
    assert a.opening == 0.08


def test_unliftable_candidate_is_recorded(cfg):
    cam, sc, objs, boxes = _setup(cfg, "isolated", 0.0)
    from dataclasses import replace

    bad = replace(objs[0], liftable=False, reason="only 3 points", box=None)
    res = rigid_search(sc, [bad], cfg)
    assert not res.found and len(res.attempts) == 1 and res.attempts[0].reason.startswith("not liftable")


def test_grasp_depth_and_clearance(cfg):
    assert grasp_tip_height(0.05, cfg) == pytest.approx(0.025)
    assert grasp_tip_height(0.20, cfg) == pytest.approx(0.20 - cfg.gripper.finger_depth_m)
    assert grasp_tip_height(0.007, cfg) == pytest.approx(cfg.rigid.table_clearance_m)


def test_finger_counts_match_the_counter(cfg):
    cam, sc, objs, boxes = _setup(cfg, "side_by_side_shifted", 0.0)
    a = rigid_attempt(sc, objs[0], 0, False, cfg)
    assert count_points_in_boxes(sc, a.finger_boxes).tolist() == [a.n_left, a.n_right]
    with pytest.raises(ValueError):
        rigid_attempt(sc, objs[0], 3, False, cfg)
