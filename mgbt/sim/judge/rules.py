"""The rules that name a grasp's outcome (:func:`judge_rigid`, :func:`judge_towel`), table frame.

The rules and their order are in :mod:`mgbt.sim.judge`'s docstring.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from mgbt.geometry.polygon import points_polygon_distance, polygon_distance
from mgbt.sim.judge.params import GripperModel, JudgeMargins
from mgbt.sim.judge.shapes import Solid, grasp_volumes
from mgbt.sim.judge.truth import GroundTruth, unit

__all__ = [
    "RIGID_FAILURES",
    "TOWEL_FAILURES",
    "PUSH_FAILURES",
    "NONE_FAILURES",
    "FAILURE_NAMES",
    "Outcome",
    "judge_rigid",
    "judge_towel",
    "outcome_of",
    "grasp_in_table",
]

RIGID_FAILURES = ("over_limit", "miss", "under_towel", "too_narrow", "collision", "multi_object")
TOWEL_FAILURES = ("hit_covered", "hit_visible", "not_on_towel")
PUSH_FAILURES = ("needless_push", "push_miss")
NONE_FAILURES = ("missed_grasp", "missed_push")
FAILURE_NAMES = RIGID_FAILURES + TOWEL_FAILURES + PUSH_FAILURES + NONE_FAILURES + ("bad_plan",)

_EPS = 1e-12

@dataclass
class Outcome:
    """What the judge decided for one plan.

    Attributes:
        action: the plan's action.
        success: the plan succeeds by the rules.
        failure: the first failing rule's name (None on success).
        failures: every failing rule's name, in rule order.
        target: the ground-truth object id the grasp or push acted on, if any.
        detail: what the rules saw (ids of hit objects, extents, the grasp found by the search).
    """

    action: str
    success: bool
    failure: str | None = None
    failures: tuple[str, ...] = ()
    target: int | None = None
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["failures"] = list(self.failures)
        return d


def outcome_of(action: str, fails: list[str], order: Sequence[str], target: int | None, detail: dict) -> Outcome:
    """The outcome of the failing rules ``fails``, named in the rules' ``order``."""
    ordered = tuple(f for f in order if f in fails)
    return Outcome(action, not ordered, ordered[0] if ordered else None, ordered, target, detail)


def grasp_in_table(gt: GroundTruth, grasp: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A plan's ``grasp`` (camera frame) as position (3,), closing axis (3,), approach (3,)
    in the table frame and the opening; ValueError when not finite."""
    p = gt.point(grasp["position"])
    c = gt.direction(grasp["closing_axis"])
    a = gt.direction(grasp["approach_axis"])
    o = float(grasp["opening"])
    if not (np.all(np.isfinite(p)) and math.isfinite(o)):
        raise ValueError("non-finite grasp")
    return p, c, a, o


def judge_rigid(
    gt: GroundTruth,
    position: np.ndarray,
    closing_axis: np.ndarray,
    approach_axis: np.ndarray,
    opening: float,
    gripper: GripperModel = GripperModel(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge a rigid grasp given in the table frame (rules in the module docstring)."""
    m = margins
    vols = grasp_volumes(position, closing_axis, approach_axis, opening, gripper, m.palm_height_m)
    p = np.asarray(position, dtype=np.float64)
    x = np.asarray(closing_axis, dtype=np.float64) - (np.asarray(closing_axis) @ unit(approach_axis)) * unit(approach_axis)
    x2 = x[:2] / max(float(np.linalg.norm(x[:2])), _EPS)
    fails: list[str] = []
    detail: dict[str, Any] = {"opening": round(float(opening), 6), "tip_z": round(float(p[2]), 6)}
    tip = min(vols["left"].zlo, vols["right"].zlo, vols["between"].zlo)

    if opening > gripper.max_opening_m + m.opening_tol_m:
        fails.append("over_limit")

    # 2. the target: the object under the grasp point, reaching above the fingertips
    target: Solid | None = None
    for ob in gt.objects:
        if points_polygon_distance(p[None, :2], ob.footprint())[0] <= m.target_tol_m and ob.top > p[2] + m.height_tol_m:
            if target is None or ob.top > target.top:
                target = ob
    if target is None:
        fails.append("miss")
    else:
        detail["target_class"] = target.cls
        if target.hidden:
            fails.append("under_towel")
        between = vols["between"]
        fp = target.slab(between.zlo, between.zhi, 0.0)
        if fp is not None:
            proj = fp @ x2
            extent = float(proj.max() - proj.min())
            detail["target_extent"] = round(extent, 6)
            if opening <= extent + m.width_clearance_m:
                fails.append("too_narrow")

    # 6. other objects between the fingers
    pen_between = {
        ob.id: pen
        for ob in gt.objects
        if (target is None or ob.id != target.id) and (pen := ob.meets(vols["between"], m)) is not None
    }
    others = sorted(pen_between)
    if others:
        detail["between"] = others
        detail["between_penetration_m"] = round(max(pen_between.values()), 6)
        if target is not None:
            fails.append("multi_object")
        elif len(others) >= 2:  # no target under the point, but the fingers close on two objects
            fails.append("multi_object")

    # 5. fingers and palm
    pen_hits: dict[int, float] = {}
    for ob in gt.objects:
        for part in ("left", "right", "palm"):
            pen = ob.meets(vols[part], m)
            if pen is not None:
                pen_hits[ob.id] = max(pen, pen_hits.get(ob.id, 0.0))
    hits = sorted(pen_hits)
    if hits:
        detail["collides_with"] = hits
        detail["collision_penetration_m"] = round(max(pen_hits.values()), 6)
    if tip < -m.table_tol_m:
        detail["below_table"] = round(float(-tip), 6)
    if hits or tip < -m.table_tol_m:
        fails.append("collision")
    return outcome_of("grasp_rigid", fails, RIGID_FAILURES, None if target is None else target.id, detail)


def judge_towel(
    gt: GroundTruth,
    position: np.ndarray,
    closing_axis: np.ndarray,
    approach_axis: np.ndarray,
    opening: float,
    gripper: GripperModel = GripperModel(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge a towel grasp given in the table frame (rules in the module docstring)."""
    m = margins
    vols = grasp_volumes(position, closing_axis, approach_axis, opening, gripper, m.palm_height_m)
    p = np.asarray(position, dtype=np.float64)
    fails: list[str] = []
    detail: dict[str, Any] = {}
    near_cov, near_vis = [], []
    clearance = math.inf
    for ob in gt.objects:
        fp = ob.footprint()
        d = min(polygon_distance(fp, vols[k].poly) for k in ("left", "right", "between"))
        clearance = min(clearance, d)
        # the fingers near it (in the plane: the cloth is pressed onto it), or the body on it
        if d < m.towel_margin_m or ob.meets(vols["palm"], m) is not None:
            (near_cov if ob.hidden else near_vis).append(ob.id)
    if math.isfinite(clearance):
        detail["clearance_m"] = round(clearance, 6)  # to the nearest rigid object; negative: overlapping
    if near_cov:
        fails.append("hit_covered")
        detail["near_covered"] = near_cov
    if near_vis:
        fails.append("hit_visible")
        detail["near_visible"] = near_vis
    on = [tw.id for tw in gt.towels if points_polygon_distance(p[None, :2], tw.poly)[0] <= -m.towel_edge_m]
    if on:
        detail["towel"] = on[0]
    else:
        fails.append("not_on_towel")
    return outcome_of("grasp_towel", fails, TOWEL_FAILURES, on[0] if on else None, detail)
