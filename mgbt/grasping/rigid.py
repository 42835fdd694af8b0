"""Rigid grasps by PCA with finger-box collision counts (paper §III-C, §IV-C).

* Candidates: the non-covered detections, highest score first (ties by index).
* Grasp of a candidate: at its footprint centre P_c, closing across the main axis,
  opening ``1.5 w_r`` (or ``rigid.fixed_opening_m``), three samples P_c, P_c - 0.3 h_r,
  P_c + 0.3 h_r along the main axis (DESIGN §6: the paper's all-coordinates offset
  means "along the primary direction"). The first sample whose fingers hold at most
  C_T points each wins; if all three collide, the next candidate.
* An opening above ``gripper.max_opening_m`` is infeasible; the samples share the
  opening, so the search records one such attempt per candidate and moves on.
* Rotate-90 (the paper's first solution): closing axis along the main axis, opening
  ``1.2 h_r``; opening-limit and collision tests again. ``rigid.rotated_samples``
  (default 1, the paper) adds samples offset by ``sample_offset * w_r`` across.
* Grasp depth (DESIGN §5): the fingertips are ``min(depth_fraction * top,
  finger_depth)`` below the object's top, at least ``table_clearance_m`` above the
  table.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.grasping.collision import finger_collision
from mgbt.grasping.gripper import finger_boxes
from mgbt.grasping.records import Attempt, LiftedObject, RigidResult, make_grasp
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["SAMPLE_SIGNS", "grasp_tip_height", "rigid_candidates", "rigid_attempt", "rigid_search", "sample_count"]

#: sample index -> sign of the offset (0 = P_c, 1 = minus, 2 = plus).
SAMPLE_SIGNS = (0.0, -1.0, 1.0)
_EPS = 1e-9


def grasp_tip_height(top: float, cfg: "Config") -> float:
    """Fingertip height above the table for an object whose top is at ``top`` (metres)."""
    depth = min(cfg.rigid.depth_fraction * top, cfg.gripper.finger_depth_m)
    return float(max(top - depth, cfg.rigid.table_clearance_m))


def rigid_candidates(objects: Sequence[LiftedObject]) -> list[LiftedObject]:
    """Non-covered objects, highest score first, ties by detection index."""
    cands = [o for o in objects if not o.covered]
    return sorted(cands, key=lambda o: (-o.score, o.index))


def sample_count(rotated: bool, cfg: "Config") -> int:
    """How many samples a candidate gets: 3, or ``rigid.rotated_samples`` when rotated."""
    return int(cfg.rigid.rotated_samples) if rotated else 3


def rigid_attempt(scene: PlanningScene, obj: LiftedObject, sample: int, rotated: bool, cfg: "Config") -> Attempt:
    """One grasp sample of one object, with the opening-limit and collision tests.

    Args:
        scene: the planning scene.
        obj: a lifted object.
        sample: 0 = P_c, 1 = P_c - offset, 2 = P_c + offset; the offset is
            ``sample_offset * h_r`` along the main axis, or (rotated)
            ``sample_offset * w_r`` along the width axis.
        rotated: the rotate-90 fallback (closing along the main axis, opening 1.2 h_r).
        cfg: reads ``cfg.rigid`` and ``cfg.gripper``.

    Returns:
        An :class:`Attempt`; ``attempt.feasible`` when within the limit and free.
    """
    if sample not in (0, 1, 2):
        raise ValueError(f"sample must be 0, 1 or 2, got {sample}")
    rc, gc = cfg.rigid, cfg.gripper
    if not obj.liftable:
        return Attempt(obj.index, sample, rotated, -1, -1, False, 0.0, False, f"not liftable: {obj.reason}")
    main = scene.direction(obj.axis_uv)
    minor = scene.direction(obj.minor_uv)
    if rotated:
        closing, shift_dir = main, obj.minor_uv
        opening = rc.rotated_opening_factor * obj.length
        shift = SAMPLE_SIGNS[sample] * rc.sample_offset * obj.width
    else:
        closing, shift_dir = minor, obj.axis_uv
        opening = rc.fixed_opening_m if rc.fixed_opening_m is not None else rc.opening_factor * obj.width
        shift = SAMPLE_SIGNS[sample] * rc.sample_offset * obj.length
    tip = grasp_tip_height(obj.top, cfg)
    uv = obj.center_uv + shift * shift_dir
    position = scene.to_camera(np.array([uv[0], uv[1], tip]))
    grasp = make_grasp(position, closing, scene.basis, opening, kind="rigid")
    boxes = finger_boxes(position, grasp.closing_axis, grasp.approach_axis, opening, max(obj.top - tip, 0.0), gc)
    within = bool(opening <= gc.max_opening_m + _EPS)
    if rc.collision_test:
        col = finger_collision(scene, boxes, rc.collision_threshold)
        nl, nr, collision = col.n_left, col.n_right, col.collision
    else:
        nl, nr, collision = -1, -1, False
    reasons = []
    if not within:
        reasons.append(f"opening {opening:.4f} m exceeds the gripper's {gc.max_opening_m:.4f} m")
    if collision:
        reasons.append(f"collision: N(L)={nl}, N(R)={nr}, C_T={rc.collision_threshold}")
    return Attempt(
        target=obj.index,
        sample=sample,
        rotated=rotated,
        n_left=nl,
        n_right=nr,
        collision=collision,
        opening=float(opening),
        within_limit=within,
        reason="; ".join(reasons),
        grasp=grasp,
        finger_boxes=boxes,
    )


def rigid_search(
    scene: PlanningScene, objects: Sequence[LiftedObject], cfg: "Config", rotated: bool = False
) -> RigidResult:
    """The paper's rigid grasp search (plain or rotate-90).

    Candidates by score, highest first (covered classes never); per candidate the samples
    0, 1, 2 (rotated: ``rigid.rotated_samples`` of them); the first feasible attempt wins.
    A candidate whose opening is over the limit is given up after its first attempt (the
    samples share the opening); an unliftable one is recorded with one attempt.

    Returns:
        A :class:`RigidResult` with every attempt made, in order.
    """
    cands = rigid_candidates(objects)
    attempts: list[Attempt] = []
    if not cands:
        return RigidResult(None, None, (), rotated, None, "no rigid candidates")
    for obj in cands:
        for s in range(sample_count(rotated, cfg)):
            att = rigid_attempt(scene, obj, s, rotated, cfg)
            attempts.append(att)
            if att.feasible:
                how = "rotated 90 degrees, " if rotated else ""
                return RigidResult(
                    att.grasp,
                    obj.index,
                    tuple(attempts),
                    rotated,
                    s,
                    f"detection {obj.index}: {how}sample {s} is collision free (N(L)={att.n_left}, N(R)={att.n_right})",
                )
            if not obj.liftable or not att.within_limit:
                break
    what = "rotated grasp" if rotated else "grasp"
    return RigidResult(
        None, None, tuple(attempts), rotated, None, f"no collision-free {what} within the opening limit on {len(cands)} candidates"
    )
