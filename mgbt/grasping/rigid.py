"""Rigid grasps by PCA with finger-box collision counts (paper §III-C, §IV-C).

* Candidates: the non-covered detections, highest score first (ties by index).
* Grasp of a candidate: at its footprint centre P_c, closing across the main axis,
  opening ``1.5 w_r`` (or ``rigid.fixed_opening_m``), three samples P_c, P_c - 0.3 h_r,
  P_c + 0.3 h_r along the main axis (docs/paper.md#readings: the paper's all-coordinates offset
  means "along the primary direction"). The first sample whose fingers hold at most
  C_T points each wins; if all three collide, the next candidate.
* An opening above ``gripper.max_opening_m`` is infeasible; the samples share the
  opening, so the search makes one such attempt per candidate and skips its other
  samples (likewise one attempt for a candidate that could not be lifted).
* Opening clamp (``rigid.clamp_opening``; not in the paper, which would reject the
  grasp): when the factor's opening is over the limit but the object's extent across
  the closing axis plus ``rigid.min_clearance_m`` on each side fits, the gripper opens
  to its limit instead (a 60 mm can in an 85 mm gripper: 1.5 x 60 = 90 mm is over,
  60 + 2 x 5 = 70 mm fits). The attempt records ``clamped``. Off in ``paper.yaml``.
* Rotate-90 (the paper's first solution): closing axis along the main axis, opening
  ``1.2 h_r`` (clamped the same way, against ``h_r``); opening-limit and collision tests
  again. ``rigid.rotated_samples`` (default 1, the paper) adds samples offset by
  ``sample_offset * w_r`` across.
* Grasp depth (docs/formats.md#grasp-depth): the fingertips are ``min(depth_fraction * top,
  finger_depth - finger_box_above_top_m)`` below the object's top, at least
  ``table_clearance_m`` above the table.
* (not in the paper) The hand's body: a sample whose body box V(P) above the fingers
  (:func:`mgbt.grasping.gripper.palm_box`, the real hand's body, as the physics referee's)
  holds more than C_T points collides too (a neighbour taller than the fingers' reach),
  unless the grasp can rise until the body clears it (:func:`body_rise`) with at least
  ``rigid.min_grip_depth_m`` of the object still between the pads: then it is tried there.

**Step API** (the one source of the search's rules, used by :func:`rigid_search` and by
the behaviour tree's leaves, which take one step per tick):
:func:`rigid_plan_steps` lists the candidate x sample steps in the order the search
tries them, with the skip records; :func:`rigid_attempt` runs one step;
:func:`rigid_result` / :func:`final_reason` say what the steps so far amount to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.grasping.collision import finger_collision, hole_weight_at, unseen_continuation
from mgbt.grasping.gripper import finger_boxes, near_part, palm_box
from mgbt.geometry.box3d import Box3D
from mgbt.grasping.records import Attempt, Grasp, LiftedObject, RigidResult, hand_sized, make_grasp
from mgbt.grasping.scene import PlanningScene, count_points_in_boxes, points_in_box

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config, GripperConfig

__all__ = [
    "SAMPLE_SIGNS",
    "RIGID_SAMPLES",
    "RigidStep",
    "body_count",
    "body_rise",
    "grasp_tip_height",
    "rigid_candidates",
    "rigid_opening",
    "rigid_plan_steps",
    "straddled",
    "count_candidates",
    "rigid_attempt",
    "rigid_result",
    "final_reason",
    "rigid_search",
    "sample_count",
]

#: sample index -> sign of the offset (0 = P_c, 1 = minus, 2 = plus).
SAMPLE_SIGNS = (0.0, -1.0, 1.0)
#: Samples the plain rigid grasp tries per candidate (P_c and P_c -+ 0.3 h_r, paper §III-C):
#: the one count, which the runner's tick bound reads too.
RIGID_SAMPLES = len(SAMPLE_SIGNS)
_EPS = 1e-9


def grasp_tip_height(top: float, cfg: "Config") -> float:
    """Fingertip height above the table for an object whose top is at ``top`` (metres): at
    most ``finger_depth_m - finger_box_above_top_m`` deep, so that the hand's body stays that
    far above the object's top (:func:`mgbt.grasping.gripper.palm_box`)."""
    gc = cfg.gripper
    depth = min(cfg.rigid.depth_fraction * top, max(gc.finger_depth_m - gc.finger_box_above_top_m, 0.0))
    return float(max(top - depth, cfg.rigid.table_clearance_m))


def rigid_candidates(objects: Sequence[LiftedObject]) -> list[LiftedObject]:
    """Non-covered objects the planner acts on (not ignored), highest score first, ties by
    index (objects no detection explains score 0: after the detected ones)."""
    cands = [o for o in objects if o.active and not o.covered]
    return sorted(cands, key=lambda o: (-o.score, o.index))


def sample_count(rotated: bool, cfg: "Config") -> int:
    """How many samples a candidate gets: :data:`RIGID_SAMPLES` (3), or
    ``rigid.rotated_samples`` when rotated."""
    return int(cfg.rigid.rotated_samples) if rotated else RIGID_SAMPLES


def rigid_opening(obj: LiftedObject, rotated: bool, cfg: "Config") -> tuple[float, bool]:
    """The opening of a candidate's grasp, shared by its samples.

    Plain: ``rigid.fixed_opening_m``, else ``opening_factor * w_r``; rotated:
    ``rotated_opening_factor * h_r``. With ``rigid.clamp_opening``, an opening over
    ``gripper.max_opening_m`` becomes the limit when the extent across the closing axis
    (``w_r``, rotated ``h_r``) plus ``rigid.min_clearance_m`` on each side fits in it.

    Returns:
        ``(opening in metres, clamped)``.
    """
    rc, gc = cfg.rigid, cfg.gripper
    if rotated:
        extent = obj.length
        opening = rc.rotated_opening_factor * obj.length
    else:
        extent = obj.width
        opening = rc.fixed_opening_m if rc.fixed_opening_m is not None else rc.opening_factor * obj.width
    if (
        rc.clamp_opening
        and not _within_limit(opening, gc)
        and _within_limit(extent + 2.0 * rc.min_clearance_m, gc)
    ):
        return float(gc.max_opening_m), True
    return float(opening), False


def _within_limit(opening: float, gc: "GripperConfig") -> bool:
    return bool(opening <= gc.max_opening_m + _EPS)


def _over_limit_reason(opening: float, gc: "GripperConfig") -> str:
    return f"opening {opening:.4f} m exceeds the gripper's {gc.max_opening_m:.4f} m"


def _not_liftable_reason(obj: LiftedObject) -> str:
    return f"not liftable: {obj.reason}"


def _straddle_reason(held: Sequence[int]) -> str:
    return f"its box holds detections {held[0]} and {held[1]}: two objects, not one"


def straddled(objects: Sequence[LiftedObject], inside: float | None) -> dict[int, tuple[int, int]]:
    """Detections whose 2D box holds two others: detection index -> the first two held.

    A box laid across two objects side by side (a detector's false positive that NMS keeps,
    its overlap with each being small) reads as one object whose points are both: a grasp
    planned on it closes on two. ``inside``: the share of another box's area that must lie
    inside it (None: off).
    """
    from mgbt.geometry.iou import intersection_area_pairs

    objects = [o for o in objects if o.active]
    if inside is None or len(objects) < 3:
        return {}
    boxes = np.array([o.rbox for o in objects], dtype=np.float64).reshape(-1, 5)
    n = len(objects)
    ii, jj = np.divmod(np.arange(n * n), n)  # every ordered pair (i holds j?), row-major
    inter = intersection_area_pairs(boxes[ii], boxes[jj]).reshape(n, n)
    held = inter >= float(inside) * np.maximum(boxes[:, 2] * boxes[:, 3], 1e-12)[None, :]
    np.fill_diagonal(held, False)
    out: dict[int, tuple[int, int]] = {}
    for i in np.flatnonzero(held.sum(axis=1) >= 2):
        a, b = np.flatnonzero(held[i])[:2]
        out[int(objects[i].index)] = (int(objects[a].index), int(objects[b].index))
    return out


@dataclass(frozen=True, eq=False)
class RigidStep:
    """One step of a rigid search: try ``sample`` of the candidate ``obj``.

    Attributes:
        obj: the candidate (a lifted, non-covered detection).
        sample: 0 = P_c, 1 = P_c - offset, 2 = P_c + offset.
        skip: the skip record: "" when the candidate's other samples follow as steps of
            their own, else why this step is the candidate's only attempt (it could not
            be lifted, or its opening is over the limit, which the samples share).
        skipped: the samples not tried because of ``skip``.
        held: the two detections the candidate's box holds (:func:`straddled`); not grasped.
    """

    obj: LiftedObject
    sample: int
    skip: str = ""
    skipped: tuple[int, ...] = ()
    held: tuple[int, ...] = ()

    @property
    def target(self) -> int:
        """The candidate's detection index."""
        return int(self.obj.index)


def rigid_plan_steps(objects: Sequence[LiftedObject], cfg: "Config", rotated: bool = False) -> list[RigidStep]:
    """Every candidate x sample a rigid search tries, in order, until one is feasible.

    Candidates by :func:`rigid_candidates`; per candidate the samples ``0 ..
    sample_count - 1``, except that an unliftable candidate and one whose opening
    (:func:`rigid_opening`) is over the limit get a single step (sample 0) with a skip
    record. The search stops at the first feasible step; the plan does not depend on
    the point cloud.
    """
    n = sample_count(rotated, cfg)
    rest = tuple(range(1, n))
    steps: list[RigidStep] = []
    # a detection wider than the hand holds more than its object: no box straddles it (records.hand_sized)
    two = straddled(hand_sized(objects, cfg), cfg.rigid.straddle_inside)
    for obj in rigid_candidates(objects):
        if not obj.liftable:
            steps.append(RigidStep(obj, 0, _not_liftable_reason(obj), rest))
            continue
        if obj.index in two:
            steps.append(RigidStep(obj, 0, _straddle_reason(two[obj.index]), rest, two[obj.index]))
            continue
        opening, _ = rigid_opening(obj, rotated, cfg)
        if not _within_limit(opening, cfg.gripper):
            steps.append(RigidStep(obj, 0, _over_limit_reason(opening, cfg.gripper), rest))
            continue
        steps.extend(RigidStep(obj, s) for s in range(n))
    return steps


def count_candidates(steps: Sequence[RigidStep]) -> int:
    """How many candidates a list of steps covers."""
    return len({st.target for st in steps})


def rigid_attempt(
    scene: PlanningScene, obj: LiftedObject, sample: int, rotated: bool, cfg: "Config", held: Sequence[int] = ()
) -> Attempt:
    """One grasp sample of one object, with the opening-limit and collision tests.

    Args:
        scene: the planning scene.
        obj: a lifted object.
        sample: 0 = P_c, 1 = P_c - offset, 2 = P_c + offset; the offset is
            ``sample_offset * h_r`` along the main axis, or (rotated)
            ``sample_offset * w_r`` along the width axis.
        rotated: the rotate-90 fallback (closing along the main axis, opening 1.2 h_r).
        cfg: reads ``cfg.rigid`` and ``cfg.gripper``.
        held: the detections the object's box holds (:attr:`RigidStep.held`): not grasped.

    Returns:
        An :class:`Attempt`; ``attempt.feasible`` when within the limit and free.
    """
    if sample not in (0, 1, 2):
        raise ValueError(f"sample must be 0, 1 or 2, got {sample}")
    rc, gc = cfg.rigid, cfg.gripper
    if not obj.liftable:
        return Attempt(obj.index, sample, rotated, -1, -1, False, 0.0, False, _not_liftable_reason(obj))
    if held:
        return Attempt(obj.index, sample, rotated, -1, -1, False, 0.0, False, _straddle_reason(held))
    main = scene.direction(obj.axis_uv)
    minor = scene.direction(obj.minor_uv)
    opening, clamped = rigid_opening(obj, rotated, cfg)
    if rotated:
        closing, shift_dir = main, obj.minor_uv
        shift = SAMPLE_SIGNS[sample] * rc.sample_offset * obj.width
    else:
        closing, shift_dir = minor, obj.axis_uv
        shift = SAMPLE_SIGNS[sample] * rc.sample_offset * obj.length
    tip = grasp_tip_height(obj.top, cfg)
    uv = obj.center_uv + shift * shift_dir
    position = scene.to_camera(np.array([uv[0], uv[1], tip]))
    grasp = make_grasp(position, closing, scene.basis, opening, kind="rigid")
    within = _within_limit(opening, gc)
    ct = scene.scaled_count(rc.collision_threshold)
    n_palm = -1
    if rc.collision_test:
        # the hand's body above the fingers, the same box the referee's hand has: points only
        n_palm = body_count(scene, grasp, gc)
        if n_palm > ct:  # a taller neighbour under the body: grasp higher, if the object still fits between the pads
            rise = body_rise(scene, obj, position, grasp, ct, cfg)
            if rise <= max(obj.top - tip, 0.0) - rc.min_grip_depth_m:
                tip += rise
                position = scene.to_camera(np.array([uv[0], uv[1], tip]))
                grasp = make_grasp(position, closing, scene.basis, opening, kind="rigid")
                n_palm = body_count(scene, grasp, gc)
    above = max(obj.top - tip, 0.0)
    boxes = finger_boxes(position, grasp.closing_axis, grasp.approach_axis, opening, above, gc)
    if rc.collision_test:
        unseen = unseen_continuation(scene, obj.rbox, scene.pixels[obj.point_index])
        hw = hole_weight_at(scene, obj, cfg)
        near = (near_part(boxes[0], above, gc), near_part(boxes[1], above, gc))
        col = finger_collision(scene, boxes, ct, hw, unseen, near)
        nl, nr, collision = col.n_left, col.n_right, col.collision
    else:
        nl, nr, collision = -1, -1, False
    reasons = []
    if not within:
        reasons.append(_over_limit_reason(opening, gc))
    if collision:
        holes = f" (holes {col.holes_left}, {col.holes_right} x {hw:g})" if hw > 0 else ""
        if col.unseen_left or col.unseen_right:
            holes += f" (out of view where the object runs on: {col.unseen_left}, {col.unseen_right})"
        reasons.append(f"collision: N(L)={nl}, N(R)={nr}{holes}, C_T={ct}")
    if n_palm > ct:
        collision = True
        reasons.append(f"the hand's body meets {n_palm} points above the fingers (N(P) > C_T={ct})")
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
        clamped=clamped,
        threshold=ct,
        target_label=obj.label,
    )


def body_count(scene: PlanningScene, grasp: Grasp, gc: "GripperConfig") -> int:
    """N(P): the above-table points in the hand's body box V(P) at a grasp (a rigid grasp's or
    a towel pinch's)."""
    return int(count_points_in_boxes(scene, (palm_box(grasp.position, grasp.closing_axis, grasp.approach_axis, gc),))[0])


def body_rise(scene: PlanningScene, obj: LiftedObject, position: np.ndarray, grasp: Grasp, threshold: int, cfg: "Config") -> float:
    """How far (metres, >= 0) a grasp at ``position`` (3,) must rise along the table normal for
    the hand's body (:func:`mgbt.grasping.gripper.palm_box`) to hold at most ``threshold``
    points: the (threshold + 1)-th highest point under the body's footprint, the target's own
    (inside its lifted box grown by the clearance) left out, must lie the clearance below the
    body's padded bottom."""
    gc = cfg.gripper
    pad = float(gc.clearance_m)
    body = palm_box(position, grasp.closing_axis, grasp.approach_axis, gc)
    up = -body.rotation[:, 2]
    reach = float(gc.finger_depth_m) + float(gc.body_height_m) + pad  # fingertips to the body's top
    column = Box3D(np.asarray(position, np.float64) + up * (0.5 * reach), body.rotation,
                   np.array([body.extents[0], body.extents[1], reach]))
    pts = scene.points_at(points_in_box(scene, column))
    if obj.box is not None:
        pts = pts[~obj.box.grown(pad).contains(pts)]
    if len(pts) <= threshold:
        return 0.0
    h = np.sort((pts - np.asarray(position, np.float64)) @ up)[::-1]  # above the fingertips, highest first
    return max(float(h[threshold]) + 2.0 * pad - float(gc.finger_depth_m), 0.0)


def final_reason(rotated: bool, n_candidates: int, winner: Attempt | None = None) -> str:
    """The sentence a rigid search ends with: the feasible ``winner``, or why none was."""
    if winner is not None:
        how = "rotated 90 degrees, " if rotated else ""
        clamp = f", opening clamped to the gripper's {winner.opening:.4f} m" if winner.clamped else ""
        return (
            f"{winner.target_label or f'detection {winner.target}'}: {how}sample {winner.sample} is collision free "
            f"(N(L)={winner.n_left}, N(R)={winner.n_right}){clamp}"
        )
    if n_candidates == 0:
        return "no rigid candidates"
    what = "rotated grasp" if rotated else "grasp"
    return f"no collision-free {what} within the opening limit on {n_candidates} candidates"


def rigid_result(attempts: Sequence[Attempt], rotated: bool, n_candidates: int, finished: bool = True) -> RigidResult:
    """What the attempts so far amount to.

    Found when the last attempt is feasible; otherwise, ``finished`` (every step was
    tried) gives the final failure, not finished a result whose reason is "searching".
    """
    atts = tuple(attempts)
    if atts and atts[-1].feasible:
        w = atts[-1]
        return RigidResult(w.grasp, w.target, atts, rotated, w.sample, final_reason(rotated, n_candidates, w))
    if not finished:
        return RigidResult(None, None, atts, rotated, None, "searching")
    return RigidResult(None, None, atts, rotated, None, final_reason(rotated, n_candidates))


def rigid_search(
    scene: PlanningScene, objects: Sequence[LiftedObject], cfg: "Config", rotated: bool = False
) -> RigidResult:
    """The paper's rigid grasp search (plain or rotate-90): the steps of
    :func:`rigid_plan_steps` in order, until the first feasible attempt.

    Returns:
        A :class:`RigidResult` with every attempt made, in order.
    """
    steps = rigid_plan_steps(objects, cfg, rotated)
    attempts: list[Attempt] = []
    for st in steps:
        att = rigid_attempt(scene, st.obj, st.sample, rotated, cfg, st.held)
        attempts.append(att)
        if att.feasible:
            break
    return rigid_result(attempts, rotated, count_candidates(steps))
