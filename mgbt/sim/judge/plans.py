"""Judge one whole plan (``mgbt.plan/v1``, camera frame) on a scene: the entry point of the judge."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from mgbt.geometry.polygon import points_polygon_distance
from mgbt.sim.judge.params import GraspFamily, GripperModel, JudgeMargins
from mgbt.sim.judge.rules import NONE_FAILURES, PUSH_FAILURES, Outcome, grasp_in_table, outcome_of, judge_rigid, judge_towel
from mgbt.sim.judge.search import feasible_rigid_grasps, towel_graspable
from mgbt.sim.judge.truth import GroundTruth

__all__ = ["judge_plan"]


def judge_plan(
    plan: Mapping[str, Any],
    scene: Mapping[str, Any] | GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge one plan (an ``mgbt.plan/v1`` dict, docs/formats.md#plan; camera frame) on a scene (dict or :class:`GroundTruth`).

    The gripper comes from the config (``GripperModel.from_config(cfg)``); the family and
    margins are the judge's own defaults, never the planner's tuning.
    """
    gt = scene if isinstance(scene, GroundTruth) else GroundTruth.from_scene(scene)
    action = str(plan.get("action"))
    try:
        if action in ("grasp_rigid", "grasp_towel"):
            p, c, a, o = grasp_in_table(gt, plan["grasp"])
            fn = judge_rigid if action == "grasp_rigid" else judge_towel
            return fn(gt, p, c, a, o, gripper, margins)
        if action == "push":
            return _judge_push(gt, plan["push"], gripper, family, margins)
        if action == "none":
            return _judge_none(gt, gripper, family, margins)
    except (KeyError, TypeError, ValueError) as exc:
        return Outcome(action, False, "bad_plan", ("bad_plan",), None, {"error": f"{type(exc).__name__}: {exc}"})
    return Outcome(action, False, "bad_plan", ("bad_plan",), None, {"error": f"unknown action {action!r}"})


def _search_detail(g: dict) -> dict:
    return {
        "object": g["object"],
        "mode": g["mode"],
        "offset": g["offset"],
        "position": np.round(g["position"], 6).tolist(),
        "opening": round(float(g["opening"]), 6),
    }


def _judge_push(gt: GroundTruth, push: Mapping[str, Any], gripper, family, margins) -> Outcome:
    end = gt.point(push["end"])
    gt.point(push["start"])  # validated
    fails: list[str] = []
    detail: dict[str, Any] = {}
    found = feasible_rigid_grasps(gt, gripper, family, margins)
    pushable = [ob for ob in gt.objects if not ob.hidden and ob.in_view]
    if found:
        detail["feasible"] = _search_detail(found[0])
    if found or not pushable:
        fails.append("needless_push")
    target = None
    best = math.inf
    for ob in gt.objects:
        d = float(points_polygon_distance(end[None, :2], ob.footprint())[0])
        if d < best:
            best, target = d, ob.id
    if best > margins.push_tol_m:
        fails.append("push_miss")
        target = None
    return outcome_of("push", fails, PUSH_FAILURES, target, detail)


def _judge_none(gt: GroundTruth, gripper, family, margins) -> Outcome:
    fails: list[str] = []
    detail: dict[str, Any] = {}
    found = feasible_rigid_grasps(gt, gripper, family, margins)
    if found:
        detail["feasible"] = _search_detail(found[0])
    towel = towel_graspable(gt, gripper, family, margins)
    detail["towel_graspable"] = towel
    if found or towel:
        fails.append("missed_grasp")
    elif any(not ob.hidden and ob.in_view for ob in gt.objects):
        fails.append("missed_push")
    return outcome_of("none", fails, NONE_FAILURES, None, detail)
