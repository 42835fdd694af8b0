"""Tick a loaded tree over a frame until it finishes, and turn the result into a plan.

:class:`Planner` loads the tree once and plans any number of frames with it: for each
frame it clears the ``/mgbt`` blackboard namespace and what the frame carries from an
earlier run (``Frame.derived``: its table plane, fitted once per run for the scene and the
detector's input alike), seeds ``frame``, ``config`` and ``detector``, resets the tree, and ticks the root until it is SUCCESS or FAILURE, at most
:func:`tick_bound` times: ``cfg.planner.max_ticks`` plus one tick per candidate x sample
the rigid branches may try for the frame's detections (more is a runaway tree: an
:class:`~mgbt.errors.MgbtError` naming the tree and the bound). The leaf ``EmitPlan``
leaves the frame's complete :class:`~mgbt.grasping.records.Outcome` under ``result``; a
tree that ends without one (a user's tree without ``EmitPlan``, or one whose every branch
failed) gives a ``none`` plan that says why.

Tracing (a :class:`~mgbt.executive.trace.Tracer`) only observes: the plan is the same
with and without it.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mgbt.errors import MgbtError, TreeError
from mgbt.executive import blackboard as bb
from mgbt.executive.loader import LoadedTree, load_tree

log = logging.getLogger("mgbt.executive")


@dataclass
class RunResult:
    """What one frame's run produced."""

    plan: Any  # mgbt.plan.Plan
    outcome: Any  # mgbt.grasping.records.Outcome (complete)
    detections: Any
    scene: Any
    ticks: int
    timing_ms: dict[str, float]


def ticks_per_detection(cfg: Any) -> int:
    """One tick per rigid sample and one per rotate-90 sample (the tree tries one
    candidate x sample a tick)."""
    from mgbt.grasping.rigid import sample_count

    return sample_count(False, cfg) + sample_count(True, cfg)


def tick_bound(cfg: Any, n_detections: int) -> int:
    """Ticks a frame may take: ``planner.max_ticks`` plus :func:`ticks_per_detection` for
    each detection, so that a crowded frame of many detections is not mistaken for a
    runaway tree."""
    return int(cfg.planner.max_ticks) + ticks_per_detection(cfg) * max(int(n_detections), 0)


#: One run on the process-wide blackboard at a time (Planner.run).
_BLACKBOARD_TURN = threading.RLock()


class Planner:
    """A loaded tree, a config and a detector, ready to plan frames.

    Args:
        cfg: the config.
        tree: a tree file path, or an already :class:`LoadedTree`.
        detector: the detector (default: :func:`mgbt.perception.factory.make_detector`).
    """

    def __init__(self, cfg: Any, tree: str | Path | LoadedTree, detector: Any = None) -> None:
        self.cfg = cfg
        self.tree = tree if isinstance(tree, LoadedTree) else load_tree(tree)
        if detector is None:
            from mgbt.perception.factory import make_detector

            detector = make_detector(cfg)
        self.detector = detector
        self.leaves = [n for n in self.tree.nodes if n.mgbt.kind == "leaf"]

    def run(self, frame: Any, tracer: Any = None, keep: bool = False) -> RunResult:
        """Plan one frame.

        py_trees' blackboard is one per process, and every tree keeps its keys under
        ``/mgbt``: runs of any planners in one process take turns (threads wait for each
        other), so one frame's values never mix with another's.

        Args:
            frame: a :class:`~mgbt.frame.Frame`.
            tracer: an optional :class:`~mgbt.executive.trace.Tracer`.
            keep: leave the blackboard as it is after the run (tests, benchmarks).
        """
        with _BLACKBOARD_TURN:
            return self._run(frame, tracer, keep)

    def _run(self, frame: Any, tracer: Any, keep: bool) -> RunResult:
        from py_trees.common import Status

        from mgbt.plan import build_plan

        root = self.tree.root
        bound = tick_bound(self.cfg, 0)  # grows once the detections are on the blackboard
        bb.clear_namespace()
        # The frame's table plane is fitted once per run and shared by BuildScene and Detect
        # (mgbt.frame.derived); a frame planned again (bench variants, warm-ups) pays for its
        # fit again, so every run's timing is a whole frame's.
        derived = getattr(frame, "derived", None)
        if isinstance(derived, dict):
            derived.clear()
        root.stop(Status.INVALID)
        for leaf in self.leaves:
            leaf.reset_timing()
        bb.seed({bb.FRAME: frame, bb.CONFIG: self.cfg, bb.DETECTOR: self.detector})
        if tracer is not None:
            tracer.begin_frame(frame.name)
        ticks = 0
        t0 = time.perf_counter()
        try:
            while True:
                if ticks >= bound:
                    n_det = _n_detections()
                    bound = tick_bound(self.cfg, n_det)
                    if ticks >= bound:
                        raise MgbtError(
                            f"{self.tree.path}: the tree is still {root.status.name} after {bound} ticks "
                            f"(planner.max_ticks={self.cfg.planner.max_ticks} + "
                            f"{ticks_per_detection(self.cfg)} x {n_det} detections); a runaway tree?"
                        )
                ticks += 1
                if tracer is None:
                    for _ in root.tick():
                        pass
                else:
                    tracer.begin_tick(ticks)
                    for node in root.tick():
                        tracer.visit(node)
                    tracer.end_tick(self.tree.nodes)
                if root.status in (Status.SUCCESS, Status.FAILURE):
                    break
                if root.status == Status.INVALID:
                    raise MgbtError(f"{self.tree.path}: the root returned INVALID on tick {ticks}")
            total_ms = (time.perf_counter() - t0) * 1e3
            result = self._result(root.status)
            storage = bb_storage()
            detections = storage.get(bb.key(bb.DETECTIONS))
            scene = storage.get(bb.key(bb.SCENE))
        except TreeError as exc:
            msg = str(exc)
            raise TreeError(msg if msg.startswith(str(self.tree.path)) else f"{self.tree.path}: {msg}") from None
        finally:
            if not keep:
                bb.clear_namespace()
        timing = self._timing(total_ms)
        plan = build_plan(
            frame=frame,
            outcome=result,
            detections=detections,
            class_names=self.cfg.class_names,
            ticks=ticks,
            timing_ms=timing,
            tree=self.tree.name,
            detector=getattr(self.detector, "name", type(self.detector).__name__),
        )
        return RunResult(plan=plan, outcome=result, detections=detections, scene=scene, ticks=ticks, timing_ms=timing)

    def _result(self, root_status: Any) -> Any:
        from mgbt.executive.behaviours import complete_outcome, none_reason
        from mgbt.grasping.records import Outcome

        storage = bb_storage()
        result = storage.get(bb.key(bb.RESULT))
        if result is not None:
            return result
        outcome = storage.get(bb.key(bb.OUTCOME))
        failures = storage.get(bb.key(bb.FAILURES)) or ()
        if outcome is None:
            reason = none_reason(failures)
            if root_status.name == "FAILURE":
                reason = f"the tree ended in FAILURE without choosing an action; {reason}"
            outcome = Outcome(action="none", branch=self.tree.root.name, reason=reason)
        log.debug("%s: no EmitPlan result; assembling the plan from the blackboard", self.tree.path)
        return complete_outcome(
            outcome,
            objects=storage.get(bb.key(bb.OBJECTS)),
            rigid=storage.get(bb.key(bb.RIGID)),
            rotated=storage.get(bb.key(bb.ROTATED)),
            towel=storage.get(bb.key(bb.TOWEL)),
        )

    def _timing(self, total_ms: float) -> dict[str, float]:
        parts = {"detect": 0.0, "scene": 0.0, "lift": 0.0}
        for leaf in self.leaves:
            if leaf.TIMING in parts:
                parts[leaf.TIMING] += leaf.elapsed_ms
        plan_ms = max(total_ms - sum(parts.values()), 0.0)
        return {**parts, "plan": plan_ms, "total": total_ms}


def _n_detections() -> int:
    """Number of detections on the blackboard (0 before the detector has run)."""
    dets = bb_storage().get(bb.key(bb.DETECTIONS))
    try:
        return len(dets) if dets is not None else 0
    except TypeError:
        return 0


def bb_storage() -> dict:
    import py_trees

    return py_trees.blackboard.Blackboard.storage
