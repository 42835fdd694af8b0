"""Finger volumes V(L), V(R) and the collision rule."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.grasping.collision import is_collision
from mgbt.grasping.gripper import finger_boxes, gripper_footprint


def test_finger_boxes_geometry(cfg):
    g = cfg.gripper
    c = np.array([0.1, 0.0, 0.5])
    closing = np.array([1.0, 0.0, 0.2])  # not orthogonal to the approach: made so
    approach = np.array([0.0, 0.0, 1.0])
    left, right = finger_boxes(c, closing, approach, 0.06, 0.01, g)
    x = np.array([1.0, 0, 0])
    for b, sign in ((left, -1), (right, 1)):
        r = b.rotation
        assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
        assert np.allclose(r[:, 0], x) and np.allclose(r[:, 2], -approach)
        assert np.allclose(b.extents, [g.finger_thickness_m, g.finger_width_m, g.finger_depth_m])
        # inner face at opening / 2 from the centre, outer face a thickness further
        inner = (b.center - c) @ x - sign * 0.5 * g.finger_thickness_m
        assert inner == pytest.approx(sign * 0.03)
        # from the fingertips (at the grasp centre's height) up
        assert (b.center - c) @ -approach == pytest.approx(0.5 * g.finger_depth_m)


def test_finger_boxes_reach_past_a_tall_top(cfg):
    g = cfg.gripper
    left, right = finger_boxes(np.zeros(3), [0, 1, 0], [0, 0, 1], 0.05, 0.08, g)
    assert left.extents[2] == pytest.approx(0.08 + g.finger_box_above_top_m)
    fp = gripper_footprint(np.zeros(3), [0, 1, 0], [0, 0, 1], 0.05, g)
    assert fp.extents[0] == pytest.approx(0.05 + 2 * g.finger_thickness_m)


def test_collision_rule():
    assert not is_collision(60, 60, 60)
    assert is_collision(61, 0, 60) and is_collision(0, 61, 60)
