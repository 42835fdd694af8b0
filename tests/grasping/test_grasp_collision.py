"""The paper's collision test (mgbt.grasping.collision): N(L), N(R) against C_T on a real scene."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.grasping.collision import CollisionResult, finger_collision, is_collision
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
