"""An unknown region wider than the hand (mgbt.grasping.perceive): things that touch at their
feet (two boxes on a tray, a can standing in a bowl) read as one region no opening spans; it is
split at rising heights into the tops that stand apart, each an unknown object the hand can
take. With ``unknown.split_step_m: null`` it stays one object, and nothing is grasped."""

from __future__ import annotations

import numpy as np

from tests.grasping.grasp_tabletop import BoxSpec, Camera, render
from mgbt.config import load_config
from mgbt.detections import Detections
from mgbt.grasping.perceive import perceive
from mgbt.grasping.reference import plan_reference
from mgbt.grasping.scene import build_planning_scene

TRAY = BoxSpec(0.0, 0.0, 0.22, 0.13, 0.04)  # 4 cm high (no sheet of cloth): one region with what stands on it
TALL = (BoxSpec(-0.06, 0.0, 0.04, 0.035, 0.12), BoxSpec(0.06, 0.0, 0.04, 0.035, 0.12))


def _unknown(cfg):
    cam = Camera(tilt_deg=0.0)
    depth = render(cam, [TRAY, *TALL])
    scene = build_planning_scene((depth, cam.K), cfg)
    seen = perceive(scene, Detections(), cfg)
    return cam, scene, [o for o in seen.objects if o.role == "unknown"]


def test_a_region_wider_than_the_hand_splits_into_the_tops_that_stand_apart(cfg):
    cam, scene, unknown = _unknown(cfg)
    assert len(unknown) == 2, [o.note for o in unknown]
    xs = sorted(float((cam.R_wc @ scene.to_camera(np.array([*o.center_uv, 0.0])) + cam.eye)[0]) for o in unknown)
    assert abs(xs[0] + 0.06) < 0.015 and abs(xs[1] - 0.06) < 0.015  # one on each tall box
    assert all("a top standing apart" in o.note and o.top > 0.11 for o in unknown)
    assert all(min(o.length, o.width) < cfg.gripper.max_opening_m for o in unknown)
    out = plan_reference(scene, Detections(), cfg)
    assert out.action == "grasp_rigid", out.reason


def test_without_the_split_the_region_stays_one_object_no_opening_spans():
    off = load_config(None, ["unknown.split_step_m=null"])
    _, scene, unknown = _unknown(off)
    assert len(unknown) == 1 and min(unknown[0].length, unknown[0].width) > off.gripper.max_opening_m
    assert plan_reference(scene, Detections(), off).action != "grasp_rigid"
