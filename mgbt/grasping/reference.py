"""The paper's whole policy in straight-line code: the oracle the behaviour tree must match.

1. No planning scene (no depth, no table) -> ``none``.
2. A covered shape was detected -> towel grasp on a wrinkle, excluding C(sob) and
   C'(rob) (paper §IV-B) -> ``grasp_towel``, or ``none`` when no wrinkle is clear.
3. Rigid objects were detected -> rigid search (§III-C, §IV-C) -> rotate-90 (first
   solution) -> push (second solution) -> ``none`` when none of them could be lifted or
   no push direction is free (``push.placement: executable``).
4. Nothing detected -> towel-only grasp on the whole above-table cloud, or ``none``
   ("nothing above the table") on an empty table.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mgbt.grasping import reasons
from mgbt.grasping.perceive import no_towel_reason, perceive
from mgbt.grasping.push import push_search
from mgbt.grasping.records import Outcome
from mgbt.grasping.rigid import rigid_search
from mgbt.grasping.scene import PlanningScene
from mgbt.grasping.towel import towel_grasp

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config
    from mgbt.detections import Detections

__all__ = ["BRANCHES", "plan_reference"]

#: Branch names, in the order the policy tries them.
BRANCHES = ("towel_covered", "rigid", "rigid_rotated", "push", "towel_only", "none")


def plan_reference(scene: PlanningScene, detections: "Detections", cfg: "Config") -> Outcome:
    """Run the paper's policy on one frame.

    Args:
        scene: from :func:`~mgbt.grasping.scene.build_planning_scene`.
        detections: the detector's output (or ground truth, score 1.0).
        cfg: the config.

    Returns:
        An :class:`~mgbt.grasping.records.Outcome` with every search result it ran.
    """
    if not scene.valid:
        return Outcome("none", "none", reasons.no_scene(scene.reason))
    seen = perceive(scene, detections, cfg)
    objects = seen.objects
    cloth = seen.segmentation.cloth_mask
    covered = [o for o in objects if o.covered and o.active]
    if covered:
        towel = towel_grasp(scene, objects, cfg, exclude=True, allowed=cloth)
        reason = reasons.towel_reason(towel.reason, len(covered), True, sum(1 for o in objects if o.active), towel.grasp is not None)
        if towel.grasp is not None:
            return Outcome(
                "grasp_towel",
                "towel_covered",
                reason,
                grasp=towel.grasp,
                objects=objects,
                towel=towel,
            )
        return Outcome("none", "towel_covered", reason, objects=objects, towel=towel)
    rigid = rigid_search(scene, objects, cfg, rotated=False)
    if rigid.grasp is not None:
        return Outcome("grasp_rigid", "rigid", rigid.reason, grasp=rigid.grasp, target=rigid.target, objects=objects, rigid=rigid)
    rot = rigid_search(scene, objects, cfg, rotated=True)
    if rot.grasp is not None:
        return Outcome(
            "grasp_rigid",
            "rigid_rotated",
            reasons.rotated_reason(rot.reason, plain_ran=True),
            grasp=rot.grasp,
            target=rot.target,
            objects=objects,
            rigid=rigid,
            rotated=rot,
        )
    pushed = push_search(scene, objects, cfg)
    if pushed.push is not None:
        return Outcome(
            "push",
            "push",
            reasons.push_reason(pushed.reason, plain_ran=True, rotated_ran=True),
            push=pushed.push,
            target=pushed.push.target,
            objects=objects,
            rigid=rigid,
            rotated=rot,
        )
    # towels are seen, not assumed: the towel-only branch needs cloth in the workspace
    if seen.towel_seen:
        towel = towel_grasp(scene, objects, cfg, exclude=False, allowed=cloth)
        reason = reasons.towel_reason(towel.reason, 0, False, sum(1 for o in objects if o.active), towel.grasp is not None)
        if towel.grasp is not None:
            return Outcome("grasp_towel", "towel_only", reason, grasp=towel.grasp, objects=objects, rigid=rigid, rotated=rot, towel=towel)
        return Outcome("none", "none", reason, objects=objects, rigid=rigid, rotated=rot, towel=towel)
    why = no_towel_reason(scene, objects, True)
    return Outcome("none", "none", pushed.reason if why is None else why, objects=objects, rigid=rigid, rotated=rot)
