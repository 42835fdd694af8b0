"""The plan's reason sentences, written once: the tree's leaves (:mod:`mgbt.executive.behaviours`)
and the straight-line policy (:mod:`mgbt.grasping.reference`) both word their plans here.

Each search (rigid, towel, push) words what it found or why it found nothing; these
functions put in front of it what the policy tried before, so that a reader of a plan sees
the path that led to it ("every grasp failed; push ...").
"""

from __future__ import annotations

__all__ = ["NOTHING_ABOVE", "NOTHING_IN_WORKSPACE", "EMPTY_WORKSPACE", "NO_TOWEL", "no_scene", "towel_reason", "rotated_reason", "push_reason"]

#: The towel search's reason on a table with nothing on it (the plan says only that).
NOTHING_ABOVE = "nothing above the table"
#: ... on a table whose only objects lie beyond the workspace (the table's edge, the user's region).
NOTHING_IN_WORKSPACE = "nothing above the table in the workspace"
#: ... when the user's region (a polygon or mask) holds no pixel of the frame.
EMPTY_WORKSPACE = "the workspace holds no pixel of the frame: its polygon or mask lies outside the image"
#: Why there is no towel grasp when nothing in the workspace is cloth (towels are seen, not assumed).
NO_TOWEL = "no towel in view: nothing above the table in the workspace is cloth, and nothing rigid could be grasped"


def no_scene(scene_reason: str) -> str:
    """A frame without a planning scene (no depth, no table)."""
    return f"no planning scene: {scene_reason}"


def towel_reason(search_reason: str, n_covered: int, excluded: bool, n_objects: int, found: bool) -> str:
    """A towel grasp's reason (or why there is none).

    Args:
        search_reason: the towel search's own reason.
        n_covered: covered shapes among the lifted objects.
        excluded: the covered regions were excluded (the covered-towel branch).
        n_objects: the grasp candidates among the lifted objects (0: the towel-only branch with
            nothing else to grasp; towel detections and ignored ones are no candidates).
        found: the search found a grasp.
    """
    if excluded and n_covered:
        return f"{n_covered} covered shapes inside a towel; {search_reason}"
    if not excluded and found:
        if not n_objects:
            return f"a towel is seen and nothing else; {search_reason}"
        return f"a towel is seen and no rigid object could be grasped; {search_reason}"
    return search_reason


def rotated_reason(search_reason: str, plain_ran: bool) -> str:
    """A rotate-90 grasp's reason: the plain search failed first when it ran."""
    return ("every plain grasp failed; " if plain_ran else "") + search_reason


def push_reason(search_reason: str, plain_ran: bool, rotated_ran: bool) -> str:
    """A push's reason: which grasp searches failed before it."""
    if plain_ran and rotated_ran:
        return f"every grasp and rotated grasp failed; {search_reason}"
    if plain_ran:
        return f"every grasp failed; {search_reason}"
    return search_reason
