"""The judge's own searches on the true shapes: is some rigid grasp feasible, has a towel a free patch?

:func:`feasible_rigid_grasps` tries the paper's grasp family (:class:`~mgbt.sim.judge.params.GraspFamily`)
on every uncovered object with :func:`~mgbt.sim.judge.rules.judge_rigid`; a push or a ``none`` is
judged against what it finds.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from mgbt.geometry.polygon import points_polygon_distance
from mgbt.sim.judge.params import GraspFamily, GripperModel, JudgeMargins
from mgbt.sim.judge.rules import judge_rigid
from mgbt.sim.judge.shapes import Solid
from mgbt.sim.judge.truth import GroundTruth

__all__ = ["feasible_rigid_grasps", "towel_graspable"]


def _family_grasps(ob: Solid, gripper: GripperModel, family: GraspFamily) -> Iterable[dict]:
    u = ob.axes[:, 0].copy()
    u[2] = 0.0
    if np.linalg.norm(u) < 1e-6:
        return
    u = u / np.linalg.norm(u)
    v = np.array([-u[1], u[0], 0.0])
    L, W, H = (float(s) for s in ob.size)
    top = ob.top
    height = top - ob.zlo
    tip = top - min(family.depth_fraction * height, gripper.finger_depth_m)
    tip = max(tip, family.table_clearance_m)
    down = np.array([0.0, 0.0, -1.0])
    base = np.array([ob.center[0], ob.center[1], tip])
    for mode, closing, shift_axis, span, opening in (
        ("across", v, u, L, family.opening_factor * W),
        ("along", u, v, W, family.rotated_opening_factor * L),
    ):
        if opening > gripper.max_opening_m:
            if not family.clamp_opening:
                continue
            opening = gripper.max_opening_m  # judge_rigid then says whether it still clears the object
        for s in family.offsets:
            yield {
                "object": ob.id,
                "mode": mode,
                "offset": s,
                "position": base + s * span * shift_axis,
                "closing_axis": closing,
                "approach_axis": down,
                "opening": opening,
            }


def feasible_rigid_grasps(
    gt: GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
    first_only: bool = True,
) -> list[dict]:
    """The judge's own search: grasps of the paper's family that succeed on the true shapes.

    Returns:
        The successful candidates (``object``, ``mode`` across|along, ``offset``, ``position``,
        ``closing_axis``, ``approach_axis``, ``opening``; table frame), at most one when
        ``first_only``.
    """
    key = ("rigid", gripper, family, margins, first_only)
    if key in gt._cache:
        return list(gt._cache[key])
    found = []
    gt._cache[key] = found
    for ob in gt.objects:
        if ob.hidden or not ob.in_view:
            continue
        for g in _family_grasps(ob, gripper, family):
            o = judge_rigid(gt, g["position"], g["closing_axis"], g["approach_axis"], g["opening"], gripper, margins)
            if o.success and o.target == ob.id:
                found.append(g)
                break
        if found and first_only:
            break
    return list(found)


def towel_graspable(
    gt: GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
) -> bool:
    """Has some towel a free patch: a grid point on it whose disc, of the radius of the
    gripper's footprint (half the diagonal of (opening + 2 thickness) × width) plus
    ``towel_margin_m``, holds no rigid object? (Conservative: any closing direction fits.)"""
    key = ("towel", gripper, family, margins)
    if key not in gt._cache:
        gt._cache[key] = _towel_graspable(gt, gripper, family, margins)
    return gt._cache[key]


def _towel_graspable(gt: GroundTruth, gripper: GripperModel, family: GraspFamily, margins: JudgeMargins) -> bool:
    radius = 0.5 * math.hypot(family.towel_opening_m + 2 * gripper.finger_thickness_m, gripper.finger_width_m)
    need = radius + margins.towel_margin_m
    step = margins.towel_search_step_m
    for tw in gt.towels:
        lo, hi = tw.poly.min(0), tw.poly.max(0)
        xs = np.arange(lo[0], hi[0] + step, step)
        ys = np.arange(lo[1], hi[1] + step, step)
        P = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        P = P[points_polygon_distance(P, tw.poly) <= -margins.towel_edge_m]
        ok = np.ones(len(P), bool)
        for ob in gt.objects:
            ok &= points_polygon_distance(P, ob.footprint()) >= need
        if ok.any():
            return True
    return False
