"""The paper's collision test (mgbt.grasping.collision): N(L), N(R) against C_T on a real scene."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.grasping.collision import CollisionResult, finger_collision, holes_in_box_image, is_collision
from mgbt.grasping.gripper import finger_boxes
from mgbt.grasping.scene import build_planning_scene
from tests.grasping import grasp_scenes as gs


def test_the_rule_is_strictly_more_than_c_t_in_either_finger():
    assert not is_collision(0, 0, 0)
    assert not is_collision(60, 60, 60)
    assert is_collision(61, 60, 60) and is_collision(60, 61, 60)
    assert is_collision(1, 0, 0)


@pytest.fixture(scope="module")
def scene(cfg):
    """One 10 x 4 x 5 cm box, yawed 30 degrees, seen straight down."""
    cam, depth, det, boxes = gs.isolated(0.0)
    sc = build_planning_scene((depth, cam.K), cfg)
    assert sc.valid
    return sc, cam, boxes[0]


def _boxes_at(sc, cam, xy, cfg, opening=0.06):
    """Finger boxes of a grasp 2 cm above the table at table point ``xy`` (camera frame)."""
    p = cam.world_to_camera([xy[0], xy[1], 0.02])
    closing = cam.camera_dir([1.0, 0.0, 0.0])
    approach = -sc.normal
    return finger_boxes(p, closing, approach, opening, 0.03, cfg.gripper)


def test_fingers_in_free_space_count_nothing(scene, cfg):
    sc, cam, _ = scene
    res = finger_collision(sc, _boxes_at(sc, cam, (-0.12, -0.08), cfg), cfg.rigid.collision_threshold)
    assert res == CollisionResult(0, 0, False)


def test_a_finger_on_the_box_counts_its_points_as_brute_force_does(scene, cfg):
    sc, cam, box = scene
    boxes = _boxes_at(sc, cam, (box.x, box.y), cfg, opening=0.0)  # both fingers on the box's top
    res = finger_collision(sc, boxes, cfg.rigid.collision_threshold)
    above = sc.points[sc.above].astype(np.float64)
    brute = [int(b.contains(above).sum()) for b in boxes]
    assert abs(res.n_left - brute[0]) <= 2 and abs(res.n_right - brute[1]) <= 2  # float32 faces
    assert res.n_left > cfg.rigid.collision_threshold and res.collision
    # the threshold is the caller's: high enough, the same counts are no collision
    assert not finger_collision(sc, boxes, 10**6).collision


def test_holes_where_a_finger_goes_down_count_with_the_hole_weight(cfg):
    """A stereo camera reads no depth along objects' edges (its projector's shadow): a finger
    box there holds no points, only holes. With ``rigid.hole_weight`` each pixel without a
    reading whose ray crosses the box counts as that share of a point."""
    cam, depth, _, _ = gs.isolated(0.0)
    xy = (-0.12, -0.08)  # bare table, well away from the box
    p = cam.world_to_camera([xy[0], xy[1], 0.02])
    u, v = (cam.K @ p)[:2] / p[2]
    d = depth.copy()
    d[int(v) - 30 : int(v) + 30, int(u) - 60 : int(u) + 60] = np.nan  # a hole under both fingers
    sc = build_planning_scene((d, cam.K), cfg)
    boxes = _boxes_at(sc, cam, xy, cfg)
    points_only = finger_collision(sc, boxes, cfg.rigid.collision_threshold)
    assert points_only == CollisionResult(0, 0, False)  # the paper: nothing seen, nothing there
    holes = [holes_in_box_image(sc, b) for b in boxes]
    assert min(holes) > 2 * cfg.rigid.collision_threshold
    weighted = finger_collision(sc, boxes, cfg.rigid.collision_threshold, 0.5)
    assert (weighted.n_left, weighted.n_right) == tuple(int(round(0.5 * h)) for h in holes)
    assert (weighted.holes_left, weighted.holes_right) == tuple(holes) and weighted.collision
    # the same boxes over the unbroken table: no holes in their image
    whole = build_planning_scene((depth, cam.K), cfg)
    assert [holes_in_box_image(whole, b) for b in boxes] == [0, 0]
    assert finger_collision(whole, boxes, cfg.rigid.collision_threshold, 0.5) == CollisionResult(0, 0, False)


def test_a_box_behind_the_camera_images_no_holes(scene, cfg):
    sc, cam, _ = scene
    left, _ = _boxes_at(sc, cam, (-0.12, -0.08), cfg)
    behind = type(left)(np.array([0.0, 0.0, -0.5]), left.rotation, left.extents)
    assert holes_in_box_image(sc, behind) == 0


def test_a_finger_on_the_unseen_rest_of_an_object_the_image_cuts_is_not_free(cfg):
    """An object the image's edge cuts (a close camera) runs on out of view: a finger box that
    reaches beyond the edge where it runs on may close on its unseen rest. Those pixels of the
    box's image count a point each (with ``rigid.hole_weight`` on); beyond the edge elsewhere,
    and for an object wholly in view, nothing (the unseen table is as likely empty as the seen)."""
    from mgbt.geometry.cloud import project
    from mgbt.geometry.polygon import convex_hull, points_in_convex
    from mgbt.grasping.collision import unseen_in_box_image

    cam, depth, _, _ = gs.isolated(0.0)
    sc = build_planning_scene((depth, cam.K), cfg)
    h, w = depth.shape
    # walk a grasp along the table's x until the left finger's image leaves the image
    for x in np.linspace(-0.1, -0.6, 101):
        boxes = _boxes_at(sc, cam, (x, -0.02), cfg)
        hull = convex_hull(project(boxes[0].corners(), sc.K))
        if hull[:, 0].min() < -5.0:
            break
    else:
        pytest.fail("no grasp whose finger leaves the image")
    lo, hi = np.ceil(hull.min(0)).astype(int), np.floor(hull.max(0)).astype(int)
    xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    uv = np.stack([xs.ravel(), ys.ravel()], axis=1)
    past_left = points_in_convex(uv, hull) & (uv[:, 0] < 0)
    mid = 0.5 * (lo[1] + hi[1])
    ct = cfg.rigid.collision_threshold
    whole = [("left", -1e9, 1e9)]  # the object runs on out of the left edge along all of it
    assert holes_in_box_image(sc, boxes[0]) == 0  # the table in view has a reading everywhere
    assert unseen_in_box_image(sc, boxes[0], whole) == int(past_left.sum()) > 2 * ct
    half = [("left", -1e9, mid)]  # ... along the rows above the box's middle only
    assert unseen_in_box_image(sc, boxes[0], half) == int((past_left & (uv[:, 1] <= mid)).sum())
    assert unseen_in_box_image(sc, boxes[0], [("right", -1e9, 1e9)]) == 0  # runs on out of the other edge
    assert finger_collision(sc, boxes, ct, 0.5) == CollisionResult(0, 0, False)  # an object in view: as before
    res = finger_collision(sc, boxes, ct, 0.5, whole)
    assert res.collision and res.unseen_left == res.n_left == int(past_left.sum()) and res.unseen_right == 0
    assert finger_collision(sc, boxes, ct, 0.0, whole) == CollisionResult(0, 0, False)  # the paper's points-only test


def test_where_an_object_runs_out_of_the_image(scene):
    from mgbt.grasping.collision import unseen_continuation

    sc = scene[0]
    h, w = sc.shape
    none = np.zeros(0, np.int64)
    assert unseen_continuation(sc, np.array([w / 2, h / 2, 40.0, 20.0, 30.0]), none) == ()
    (side, lo, hi), = unseen_continuation(sc, np.array([10.0, h / 2, 40.0, 20.0, 0.0]), none)  # past the left edge
    assert side == "left" and lo == pytest.approx(h / 2 - 10 - 2) and hi == pytest.approx(h / 2 + 10 + 2)
    assert [s for s, _, _ in unseen_continuation(sc, np.array([w / 2, h - 8.0, 40.0, 20.0, 90.0]), none)] == ["bottom"]
    # one corner of a turned box past the edge: the stretch is the box's part beyond it, not the corner alone
    (side, lo, hi), = unseen_continuation(sc, np.array([16.0, h / 2, 40.0, 20.0, 45.0]), none)
    assert side == "left" and hi - lo > 2 * 2.0 + 4.0
    inside = np.array([w / 2, h / 2, 10.0, 10.0, 0.0])
    pts = np.array([(h // 2) * w + (w - 1), (h // 2 + 5) * w + (w - 1)])  # two points on the last column
    assert unseen_continuation(sc, inside, pts) == (("right", h // 2 - 2.0, h // 2 + 5 + 2.0),)
    assert unseen_continuation(sc, inside, np.array([(h // 2) * w + w // 2])) == ()
