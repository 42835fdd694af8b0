"""Plans executed in MuJoCo, on scenes whose outcome is known in advance."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.sim.physics.execute import execute_plan
from mgbt.sim.physics.world import GripperSpec, PhysicsParams, World, state_from_scene

pytest.importorskip("mujoco")

BOX = [0.09, 0.06, 0.045]  # length, width, height (m)


def _scene(objects, towels=()):
    return {"camera": {"T_base_camera": np.eye(4).tolist()}, "objects": list(objects), "towels": list(towels)}


def _obj(i, xy, size, shape="box", yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    return {
        "id": i, "class": "can" if shape == "cylinder" else "box", "shape": shape, "size": list(size),
        "center_base": [xy[0], xy[1], size[2] / 2], "rotation_base": [[c, -s, 0], [s, c, 0], [0, 0, 1]],
    }


def _world(scene, **kw):
    w = World(state_from_scene(scene), GripperSpec(), PhysicsParams(**kw))
    w.settle()
    return w


def _grasp(p, closing, opening, action="grasp_rigid"):
    return {"action": action, "grasp": {"position": list(p), "closing_axis": list(closing), "approach_axis": [0, 0, -1], "opening": opening}}


def test_a_grasp_across_a_lone_box_lifts_it():
    w = _world(_scene([_obj(0, (0.0, 0.0), BOX)]))
    out = execute_plan(w, _grasp((0, 0, 0.0225), (0, 1, 0), 0.085))
    assert out.success, out.to_dict()
    assert out.lifted == (0,) and out.target == 0
    assert out.detail["rise"]["0"] > 0.09  # lifted 10 cm with the hand
    assert 0.055 < out.detail["closed_opening"] < 0.061  # the fingers stopped on its 6 cm sides


def test_the_same_grasp_on_the_gap_between_two_touching_boxes_fails():
    scene = _scene([_obj(0, (0.0, -0.0301), BOX), _obj(1, (0.0, 0.0301), BOX)])
    out = execute_plan(_world(scene), _grasp((0, 0, 0.0225), (0, 1, 0), 0.085))
    assert not out.success
    assert out.failure == "collision"  # the fingers land on both boxes
    assert set(out.detail["touched"]) == {0, 1}


def test_a_grasp_over_air_is_a_miss():
    out = execute_plan(_world(_scene([_obj(0, (0.0, 0.0), BOX)])), _grasp((0.2, 0.2, 0.02), (0, 1, 0), 0.085))
    assert out.failure == "miss" and out.lifted == ()


def test_a_lying_can_is_grasped_across_its_axis():
    can = _obj(0, (0.05, -0.05), [0.1, 0.06, 0.06], shape="cylinder")
    out = execute_plan(_world(_scene([can])), _grasp((0.05, -0.05, 0.03), (0, 1, 0), 0.085))
    assert out.success and out.lifted == (0,)


def test_a_push_started_on_top_of_the_object_fails_one_beside_it_moves_it():
    paste = _obj(0, (0.0, 0.0), [0.18, 0.04, 0.035])
    on_face = {"action": "push", "push": {"start": [0.09, 0, 0.0175], "end": [0, 0, 0.0175], "direction": [-1, 0, 0]}}
    out = execute_plan(_world(_scene([paste])), on_face)
    assert not out.success and out.failure == "landed"  # the paper's P_start: the fingers come down on its end
    beside = {"action": "push", "push": {"start": [0.09 + 0.021, 0, 0.0175], "end": [0, 0, 0.0175], "direction": [-1, 0, 0],
                                          "closing_axis": [-1, 0, 0], "approach_axis": [0, 0, -1]}}
    out = execute_plan(_world(_scene([paste])), beside)
    assert out.success, out.to_dict()
    assert out.detail["moved_along"] > 0.05  # pushed on by about half its length


def _towel_over_can():
    can = _obj(0, (0.0, 0.0), [0.1, 0.06, 0.06], shape="cylinder")
    towel = {"id": 0, "size": [0.34, 0.30], "center_base": [0.03, 0.0, 0.0], "yaw_base_deg": 0.0}
    return _scene([can], [towel])


def _cloth_top(w, xy):
    v = w.towel_vertices(0)
    d = np.hypot(v[:, 0] - xy[0], v[:, 1] - xy[1])
    return float(v[d < 0.02, 2].max())


def test_a_towel_pinched_over_a_hidden_can_drags_it_and_one_pinched_on_flat_cloth_aside_misses():
    w = _world(_towel_over_can())
    z = _cloth_top(w, (0.0, 0.0))
    assert z > 0.06  # the cloth settled over the can
    over = execute_plan(w, _grasp((0.0, 0.0, z - 0.01), (1, 0, 0), 0.03, "grasp_towel"))
    assert over.failure == "dragged_object" and over.detail["dragged"] == [0]
    # beside the can the towel lies flat: the fingertips press on it and close over it, and
    # no pad touches cloth across the closing axis (the box test of old counted it caught)
    w = _world(_towel_over_can())
    aside = execute_plan(w, _grasp((0.12, 0.06, _cloth_top(w, (0.12, 0.06)) - 0.01), (1, 0, 0), 0.03, "grasp_towel"))
    assert aside.failure == "missed_cloth" and aside.removed_towel is None, aside.to_dict()
    assert aside.detail["moved"] == {}


def test_a_pinch_beside_the_towel_catches_no_cloth():
    w = _world(_towel_over_can())
    out = execute_plan(w, _grasp((0.4, 0.4, 0.005), (1, 0, 0), 0.03, "grasp_towel"))
    assert out.failure == "missed_cloth"


def test_execution_is_deterministic():
    scene = _towel_over_can()
    a = execute_plan(_world(scene), _grasp((0.12, 0.06, 0.0), (1, 0, 0), 0.03, "grasp_towel")).to_dict()
    b = execute_plan(_world(scene), _grasp((0.12, 0.06, 0.0), (1, 0, 0), 0.03, "grasp_towel")).to_dict()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


@pytest.mark.parametrize(
    "plan",
    [
        {"action": "grasp_rigid", "grasp": {"position": [0, 0], "closing_axis": [0, 1, 0], "approach_axis": [0, 0, -1], "opening": 0.05}},
        {"action": "grasp_rigid", "grasp": {"position": [0, 0, float("nan")], "closing_axis": [0, 1, 0], "approach_axis": [0, 0, -1], "opening": 0.05}},
        {"action": "push", "push": {"start": [0, 0, 0.01], "end": [0, 0, 0.01]}},
        {"action": "dance"},
        {"action": "grasp_towel"},
    ],
)
def test_a_malformed_plan_is_bad_plan(plan):
    out = execute_plan(_world(_scene([_obj(0, (0.0, 0.0), BOX)])), plan)
    assert out.failure == "bad_plan" and not out.success
