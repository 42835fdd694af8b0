"""Tests for mgbt.geometry.box3d."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mgbt.geometry.box3d import Box3D, box_from_table_frame, boxes_contain


def _rot(a_deg):
    a = np.radians(a_deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def test_corners_and_contains():
    b = Box3D([1, 2, 3], _rot(30), [0.4, 0.2, 0.1])
    c = b.corners()
    assert c.shape == (8, 3)
    assert np.allclose(c.mean(axis=0), [1, 2, 3])
    assert b.contains(c * 0.999 + b.center * 0.001).all()  # just inside
    loc = b.to_local(c)
    assert np.allclose(np.abs(loc), b.half)
    out = b.center + 1.01 * (c - b.center)
    assert not b.contains(out).any()
    # float32 points use float32 arithmetic
    assert b.contains(c.astype(np.float32) * 0 + np.float32(1) * b.center.astype(np.float32)).all()


def test_scaled_and_json_deterministic():
    b = Box3D([0, 0, 0], np.eye(3), [1, 2, 3]).scaled(1.5, 1.5)
    assert np.allclose(b.extents, [1.5, 3, 3])
    j = b.to_json()
    assert json.dumps(j) == json.dumps(Box3D([-0.0, 0, 0], np.eye(3), [1.5, 3, 3]).to_json())
    assert j["center"] == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        Box3D([0, 0, 0], np.eye(3), [-1, 1, 1])


def test_box_from_table_frame_is_right_handed():
    n = np.array([0, -np.sin(0.5), -np.cos(0.5)])
    u = np.array([1.0, 0, 0])
    v = np.cross(n, u)
    basis = np.stack([u, v, n])
    b = box_from_table_frame(np.array([0, 0, 1.0]), basis, np.array([0.1, 0.2, 0.05]), np.array([0, 2.0]), np.array([0.2, 0.1, 0.1]))
    r = b.rotation
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    assert np.allclose(r[:, 0], v) and np.allclose(r[:, 2], n)
    assert np.allclose(b.center, [0, 0, 1.0] + 0.1 * u + 0.2 * v + 0.05 * n)


def test_boxes_contain_brute_force():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(1000, 3))
    boxes = [Box3D(rng.uniform(-0.5, 0.5, 3), _rot(rng.uniform(0, 180)), rng.uniform(0.1, 1, 3)) for _ in range(4)]
    m = boxes_contain(boxes, pts)
    assert m.shape == (4, 1000)
    for b, row in zip(boxes, m):
        loc = (pts - b.center) @ b.rotation
        assert np.array_equal(row, np.all(np.abs(loc) <= b.half, axis=1))
    assert boxes_contain([], pts).shape == (0, 1000)
