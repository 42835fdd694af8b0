"""The planner's records (mgbt.grasping.records): the grasp's canonical frame and the JSON rounding."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mgbt.geometry.gripper_frame import gripper_frame
from mgbt.grasping.records import PushPlan, make_grasp, quaternion_xyzw, rounded

# table basis rows u, v, n of a camera straight above the table: n toward the camera (-z)
BASIS = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.mark.parametrize("deg", [0.0, 30.0, 89.9, 90.0, 135.0, 179.9, 180.0, 210.0, -45.0])
def test_make_grasp_closing_sign_is_canonical_and_yaw_in_0_180(deg):
    r = math.radians(deg)
    closing = math.cos(r) * BASIS[0] + math.sin(r) * BASIS[1]
    g = make_grasp(np.array([0.0, 0.0, 0.6]), closing, BASIS, 0.05)
    assert 0.0 <= g.yaw_deg < 180.0
    assert g.yaw_deg == pytest.approx(deg % 180.0 if deg % 180.0 < 180.0 - 1e-9 else 0.0, abs=1e-9)
    # the same axis either way round: +closing and -closing give one grasp
    h = make_grasp(np.array([0.0, 0.0, 0.6]), -closing, BASIS, 0.05)
    assert np.allclose(g.closing_axis, h.closing_axis) and g.yaw_deg == pytest.approx(h.yaw_deg)
    assert abs(float(g.closing_axis @ closing)) == pytest.approx(1.0)


def test_the_grasp_frame_is_the_one_convention():
    g = make_grasp(np.array([0.01, 0.02, 0.6]), np.array([1.0, 1.0, 0.3]), BASIS, 0.04)
    R = g.rotation
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R[:, 2], -BASIS[2])  # z: the approach, toward the table
    assert np.allclose(R[:, 0], g.closing_axis) and np.allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]))
    assert np.allclose(R, gripper_frame(g.closing_axis, g.approach_axis))
    q = g.quaternion_xyzw
    assert q[3] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
    assert np.allclose(_matrix(q), R, atol=1e-12)


@pytest.mark.parametrize("axis, angle", [((0, 0, 1), 0.0), ((1, 0, 0), 180.0), ((0, 1, 0), 179.0), ((1, 1, 1), 250.0)])
def test_quaternion_round_trips_every_branch(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = math.radians(angle)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    R = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
    q = quaternion_xyzw(R)
    assert q[3] >= 0 and np.allclose(_matrix(q), R, atol=1e-12)


def test_rounded_is_plain_json_with_no_negative_zero():
    x = {"a": np.array([-0.0, 1.23456789, np.nan]), "b": np.float32(-1e-9), "c": (np.int64(3), True), 4: None}
    out = rounded(x)
    assert out == {"a": [0.0, 1.234568, None], "b": 0.0, "c": [3, True], "4": None}
    assert json.dumps(out) == '{"a": [0.0, 1.234568, null], "b": 0.0, "c": [3, true], "4": null}'
    with pytest.raises(TypeError):
        rounded(object())


def test_grasp_and_push_json():
    g = make_grasp(np.array([0.0, 0.0, 0.6]), BASIS[0], BASIS, 0.0512345678)
    assert list(g.to_json()) == ["position", "closing_axis", "approach_axis", "yaw_deg", "quaternion_xyzw", "opening"]
    assert g.to_json()["opening"] == 0.051235
    d = np.array([0.0, 1.0, 0.0])
    p = PushPlan(np.zeros(3), d * 0.05, d, target=2, approach_axis=-BASIS[2])
    j = p.to_json()
    assert j["closing_axis"] == j["direction"] == [0.0, 1.0, 0.0]  # the closed fingers close along the push
    assert (j["target"], j["mode"], j["placement"], j["neighbour"]) == (2, "main_axis", "executable", None)
