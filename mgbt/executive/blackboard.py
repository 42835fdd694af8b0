"""The blackboard keys of the mixed-grasp tree, and short summaries of their values.

Every key lives under one namespace, :data:`NAMESPACE` (``/mgbt``), so that the tree
shares py_trees' process-wide blackboard with nothing else. A leaf's port that the tree
file does not wire explicitly is wired to the key of the same name (``scene`` ->
``/mgbt/scene``); see :mod:`mgbt.executive.loader`.

Seeded by the runner before the first tick (never written by a leaf):

========== ====================================================================
``frame``     the :class:`mgbt.frame.Frame` being planned
``config``    the :class:`mgbt.config.Config`
``detector``  the detector (``.detect(frame) -> Detections``)
========== ====================================================================

Written by the leaves (see each behaviour's ports for who writes what):

============== ================================================================
``scene``       the planning scene (points, table plane, spatial index)  BuildScene
``detections``  :class:`mgbt.detections.Detections`                       Detect
``objects``     the lifted objects (3D boxes, ``h_r``, ``w_r``, liftable) Lift
``exclusion``   C(sob) and C'(rob): the regions removed, with point counts ExcludeCovered
``towel``       the towel search (wrinkles, grasp or why not)            TowelGrasp
``rigid``       the plain rigid search so far (every attempt)            RigidCandidate
``rotated``     the rotate-90 search so far                              RotatedGrasp
``failures``    why each branch that ran gave up: ``((branch, reason), ...)``
``outcome``     the chosen action (grasp, push or none), branch, reason  the deciding leaf
``result``      the frame's complete Outcome (everything attached)       EmitPlan
============== ================================================================
"""

from __future__ import annotations

from typing import Any

import numpy as np

NAMESPACE = "/mgbt"

FRAME = "frame"
CONFIG = "config"
DETECTOR = "detector"
SEEDED = (FRAME, CONFIG, DETECTOR)

SCENE = "scene"
DETECTIONS = "detections"
OBJECTS = "objects"
EXCLUSION = "exclusion"
TOWEL = "towel"
RIGID = "rigid"
ROTATED = "rotated"
FAILURES = "failures"
OUTCOME = "outcome"
RESULT = "result"


def key(name: str) -> str:
    """The absolute blackboard key of ``name``: ``"scene"`` -> ``"/mgbt/scene"``."""
    return f"{NAMESPACE}/{name}"


def seed(values: dict[str, Any]) -> None:
    """Write the runner's inputs (``frame``, ``config``, ``detector``) under the namespace."""
    import py_trees

    for name, value in values.items():
        py_trees.blackboard.Blackboard.set(key(name), value)


def clear_namespace() -> None:
    """Drop every value under :data:`NAMESPACE` (the registered clients stay).

    Called before and after each frame, so that nothing of one frame leaks into the next
    and memory stays flat over long runs.
    """
    import py_trees

    storage = py_trees.blackboard.Blackboard.storage
    prefix = NAMESPACE + "/"
    for k in [k for k in storage if k.startswith(prefix)]:
        del storage[k]


def summarize(value: Any, limit: int = 120) -> str:
    """A short, deterministic, one-line description of a blackboard value.

    Arrays become ``array(shape, dtype)``, records their ``summary()`` when they have one,
    sequences their length and first item; never a whole array.
    """
    text = _summary(value, depth=0)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _summary(value: Any, depth: int) -> str:
    if value is None or isinstance(value, (bool, int, str)):
        return repr(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, np.ndarray):
        return f"array{tuple(value.shape)} {value.dtype}"
    special = _SUMMARIES.get(type(value).__name__)
    if special is not None:
        try:
            return special(value)
        except Exception:  # a summary must never break a trace
            pass
    summary = getattr(value, "summary", None)
    if callable(summary):
        try:
            return str(summary())
        except Exception:  # a summary must never break a trace
            pass
    if isinstance(value, (list, tuple)):
        if not value:
            return "[]"
        if depth >= 1:
            return f"[{len(value)} items]"
        first = _summary(value[-1], depth + 1)
        return f"[{len(value)} items, last: {first}]"
    if isinstance(value, dict):
        return "{" + ", ".join(sorted(str(k) for k in value)[:6]) + ("" if len(value) <= 6 else ", ...") + "}"
    name = type(value).__name__
    n = getattr(value, "__len__", None)
    if callable(n):
        try:
            return f"{name}(n={len(value)})"
        except Exception:
            pass
    return name


def _attempt(a: Any) -> str:
    if a.feasible:
        what = "free"
    else:
        bits = (["collides"] if a.collision else []) + (["over the opening limit"] if not a.within_limit else [])
        what = " and ".join(bits) or (a.reason or "rejected")
    rot = " rotated" if a.rotated else ""
    return f"Attempt(det {a.target} sample {a.sample}{rot}: N(L)={a.n_left} N(R)={a.n_right}, {what})"


def _rigid(r: Any) -> str:
    n = len(r.attempts)
    if r.grasp is not None:
        return f"RigidResult(found: det {r.target} sample {r.sample}, {n} attempts)"
    last = f", last: {_attempt(r.attempts[-1])}" if r.attempts else ""
    return f"RigidResult({r.reason}, {n} attempts{last})"


def _outcome(o: Any) -> str:
    return f"Outcome({o.action}, branch {o.branch}: {o.reason})"


_SUMMARIES = {
    "PlanningScene": lambda s: (
        f"PlanningScene({s.n_points} points, {s.n_above} above the table)" if s.valid else f"PlanningScene(invalid: {s.reason})"
    ),
    "Detections": lambda d: f"Detections({len(d)} boxes)",
    "LiftedObject": lambda o: f"LiftedObject({'unknown' if o.role == 'unknown' else 'det'} {o.index}, {'lifted' if o.liftable else 'not liftable'}, {o.n_points} points)",
    "Attempt": _attempt,
    "RigidResult": _rigid,
    "TowelResult": lambda t: (
        f"TowelResult({'grasp' if t.grasp is not None else 'no grasp'}, {len(t.wrinkles)} wrinkles, "
        f"{len(t.excluded)} regions excluded: {t.reason})"
    ),
    "ExcludedRegion": lambda r: f"ExcludedRegion({r.kind}, det {r.target}, {r.n_points} points)",
    "PushPlan": lambda p: f"PushPlan(det {p.target}, {p.mode})",
    "Outcome": _outcome,
    "Frame": lambda f: f"Frame({f.name}, {f.width}x{f.height})",
}
