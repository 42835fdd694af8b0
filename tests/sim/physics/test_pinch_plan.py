"""The referee executes a towel pinch's planned descent, closing speed and lift
(mgbt/sim/physics/execute.py: ``press_m``, ``closing_speed_mps``, ``lift_axis``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.sim.physics.execute import execute_plan
from tests.sim.physics.test_cloth_grasp import CREST_XY, RIDGE, _pinch, _towel_scene, _world

pytest.importorskip("mujoco")


def _crest(w) -> float:
    return float(w.towel_vertices(0)[:, 2].max())


def test_press_m_bounds_the_guarded_descent():
    w = _world(_towel_scene(RIDGE))
    high = _crest(w) + 0.005  # above the crest: the pads press on no cloth there
    plan = _pinch(high, xy=CREST_XY)
    out = execute_plan(w, plan)
    assert out.detail["guarded_m"] > 0.005  # no press_m: the referee presses on (up to 3 cm)
    w = _world(_towel_scene(RIDGE))
    plan["grasp"]["press_m"] = 0.0
    out = execute_plan(w, plan)
    assert out.detail["guarded_m"] < 0.001  # press_m 0: the fingertips stay where planned
    assert out.failure == "missed_cloth"  # ... closing over the crest


def test_the_lift_follows_the_plans_lift_axis():
    t = math.radians(30)
    axis = [math.sin(t), 0.0, math.cos(t)]  # the base frame is the camera frame here (T = I)
    w = _world(_towel_scene(RIDGE))
    plan = _pinch(_crest(w) - 0.01, xy=CREST_XY)
    plan["grasp"]["lift_axis"] = axis
    out = execute_plan(w, plan)
    assert out.detail["lift_axis"] == pytest.approx(axis, abs=1e-3)
    hand = w.data.mocap_pos[w.hand_mocap]
    rise = float(hand[2])
    # lifted as high as straight up would (the towel must hang free), and as far across as the tilt
    assert rise > out.detail["lift_m"] and float(hand[0]) - CREST_XY[0] == pytest.approx(math.tan(t) * out.detail["lift_m"], abs=0.01)
    assert out.success, out.to_dict()


@pytest.mark.parametrize(
    "key, value",
    [("lift_axis", [1.0, 0.0, 0.2]), ("lift_axis", [0.0, 0.0, -1.0]), ("press_m", -0.01), ("closing_speed_mps", 0.0)],
)
def test_a_bad_pinch_field_is_a_bad_plan(key, value):
    w = _world(_towel_scene(RIDGE))
    plan = _pinch(0.02, xy=CREST_XY)
    plan["grasp"][key] = value
    out = execute_plan(w, plan)
    assert out.failure == "bad_plan" and key in out.detail["error"]


def test_the_plans_closing_speed_sets_the_fingers():
    w = _world(_towel_scene(RIDGE))
    plan = _pinch(_crest(w) - 0.01, xy=CREST_XY)
    plan["grasp"]["closing_speed_mps"] = 0.1
    out = execute_plan(w, plan)
    assert out.detail["closing_speed_mps"] == 0.1
    assert out.success, out.to_dict()
    # the finger joints' damping is the hand's again afterwards
    sv = w.servo
    assert all(float(w.model.dof_damping[v]) == pytest.approx(sv.damping) for v in w.finger_dof)
    # never faster than the referee's hand
    w = _world(_towel_scene(RIDGE))
    plan["grasp"]["closing_speed_mps"] = 50.0
    assert execute_plan(w, plan).detail["closing_speed_mps"] == w.params.finger_speed_mps
