"""Finger volumes V(L), V(R) and the collision rule."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.grasping.collision import is_collision
from mgbt.grasping.gripper import finger_boxes, gripper_footprint


def test_finger_boxes_geometry(cfg):
    g = cfg.gripper.model_copy(update={"clearance_m": 0.0})  # the paper: the boxes are the fingers
    c = np.array([0.1, 0.0, 0.5])
    closing = np.array([1.0, 0.0, 0.2])  # not orthogonal to the approach: made so
    approach = np.array([0.0, 0.0, 1.0])
    left, right = finger_boxes(c, closing, approach, 0.06, 0.01, g)
    x = np.array([1.0, 0, 0])
    for b, sign in ((left, -1), (right, 1)):
        r = b.rotation
        assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
        # the gripper frame of the plan (docs/conventions.md): x closing, z approach, y = z x x
        assert np.allclose(r[:, 0], x) and np.allclose(r[:, 2], approach)
        assert np.allclose(r[:, 1], np.cross(approach, x))
        assert np.allclose(b.extents, [g.finger_thickness_m, g.finger_width_m, g.finger_depth_m])
        # inner face at opening / 2 from the centre, outer face a thickness further
        inner = (b.center - c) @ x - sign * 0.5 * g.finger_thickness_m
        assert inner == pytest.approx(sign * 0.03)
        # from the fingertips (at the grasp centre's height) up
        assert (b.center - c) @ -approach == pytest.approx(0.5 * g.finger_depth_m)


def test_clearance_pads_every_side_but_the_fingertips(cfg):
    bare = cfg.gripper.model_copy(update={"clearance_m": 0.0})
    c = 0.004
    pad = bare.model_copy(update={"clearance_m": c})
    centre, closing, approach = np.array([0.1, 0.0, 0.5]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for b0, b1 in zip(finger_boxes(centre, closing, approach, 0.06, 0.01, bare), finger_boxes(centre, closing, approach, 0.06, 0.01, pad)):
        assert np.allclose(b1.extents, b0.extents + [2 * c, 2 * c, c])
        assert np.allclose(b1.rotation, b0.rotation)
        lo0, lo1 = b0.corners().min(axis=0), b1.corners().min(axis=0)
        hi0, hi1 = b0.corners().max(axis=0), b1.corners().max(axis=0)
        # x: c both ways; y: c both ways; up (-z here): c more; the fingertips (+z) stay
        assert np.allclose(lo1[:2], lo0[:2] - c) and np.allclose(hi1[:2], hi0[:2] + c)
        assert hi1[2] == pytest.approx(hi0[2]) and lo1[2] == pytest.approx(lo0[2] - c)
    assert cfg.gripper.clearance_m == pytest.approx(0.003)  # default.yaml


def test_finger_boxes_reach_past_a_tall_top(cfg):
    g = cfg.gripper.model_copy(update={"clearance_m": 0.0})
    left, right = finger_boxes(np.zeros(3), [0, 1, 0], [0, 0, 1], 0.05, 0.08, g)
    assert left.extents[2] == pytest.approx(0.08 + g.finger_box_above_top_m)
    fp = gripper_footprint(np.zeros(3), [0, 1, 0], [0, 0, 1], 0.05, g)
    assert fp.extents[0] == pytest.approx(0.05 + 2 * g.finger_thickness_m)


def test_collision_rule():
    assert not is_collision(60, 60, 60)
    assert is_collision(61, 0, 60) and is_collision(0, 61, 60)
