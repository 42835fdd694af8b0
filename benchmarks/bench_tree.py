"""Tree overhead: what ticking the behaviour tree costs beyond the geometry it calls.

    python benchmarks/bench_tree.py [FRAME.npz] [--repeats 30]

Default frame: ``fixtures/rigid_crowded_*.npz`` (the crowded fixture: nine failed
attempts, then a grasp, ten ticks), or a constructed crowded frame while the fixtures
are not there. Detector: ``labels``.

Two measures, both medians over the repeats:

* **direct**: each run of the tree, minus the time spent inside the geometry and detector
  calls it makes (the functions the leaves call are wrapped with timers for the run).
  What is left is py_trees' ticking, the ports and the blackboard, the leaves' own code
  (feedback strings, records) and assembling the plan.
* **versus the reference**: the tree's run minus, on the same frame and interleaved with
  it, ``detect`` + :func:`mgbt.grasping.reference.plan_reference` (the same policy in
  straight-line code). Both get the same precomputed planning scene (the tree's
  ``BuildScene`` is handed it), because building the scene (RANSAC over 300k points,
  ~120 ms here) varies by tens of ms from run to run on a shared machine and would drown
  the difference. Still the noisier of the two: a difference of two numbers that are
  mostly geometry.

Target: < 2 ms.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _frame_path(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    found = sorted((REPO / "fixtures").glob("rigid_crowded_*.npz"))
    if found:
        return found[0]
    sys.path.insert(0, str(REPO / "tests" / "executive"))
    import bt_scenes

    out = Path("/tmp") / "mgbt_bench_crowded.npz"
    return bt_scenes.make_frame("crowded", out)


class _Timed:
    """Wrap the callables the leaves use; sum the time spent inside them."""

    NAMES = (
        "build_planning_scene",
        "lift_detections",
        "rigid_plan_steps",
        "rigid_attempt",
        "push_search",
        "towel_grasp",
        "exclusion_regions",
        "excluded_mask",
    )

    def __init__(self, module, detector) -> None:
        self.module = module
        self.detector = detector
        self.total = 0.0
        self.saved = {}

    def _wrap(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total += time.perf_counter() - t0

        return timed

    def __enter__(self):
        for name in self.NAMES:
            self.saved[name] = getattr(self.module, name)
            setattr(self.module, name, self._wrap(self.saved[name]))
        self.saved_detect = self.detector.detect
        self.detector.detect = self._wrap(self.saved_detect)
        return self

    def __exit__(self, *exc):
        for name, fn in self.saved.items():
            setattr(self.module, name, fn)
        self.detector.detect = self.saved_detect


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("frame", nargs="?")
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()

    from mgbt.config import load_config
    from mgbt.executive import behaviours
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame
    from mgbt.grasping.reference import plan_reference
    from mgbt.grasping.scene import build_planning_scene

    path = _frame_path(args.frame)
    cfg = load_config(None, ["detector.kind=labels"])
    planner = Planner(cfg, REPO / "trees" / "mixed_grasp.xml")
    frame = load_frame(path)
    det = planner.detector

    for _ in range(3):  # warm-up
        planner.run(frame)
        plan_reference(build_planning_scene(frame, cfg), det.detect(frame), cfg)

    tree_ms, geo_ms, direct, ref_ms, paired = [], [], [], [], []
    ticks = 0
    for _ in range(args.repeats):
        with _Timed(behaviours, det) as timed:
            run = planner.run(frame)
        total = run.timing_ms["total"]
        tree_ms.append(total)
        geo_ms.append(timed.total * 1e3)
        direct.append(total - timed.total * 1e3)
        ticks = run.ticks

    scene = build_planning_scene(frame, cfg)
    real_build = behaviours.build_planning_scene
    behaviours.build_planning_scene = lambda _frame, _cfg: scene
    try:
        for _ in range(args.repeats):
            run2 = planner.run(frame)
            t0 = time.perf_counter()
            ref = plan_reference(scene, det.detect(frame), cfg)
            r = (time.perf_counter() - t0) * 1e3
            ref_ms.append(r)
            paired.append(run2.timing_ms["total"] - r)
    finally:
        behaviours.build_planning_scene = real_build
    assert ref.action == run.plan.action and ref.branch == run.plan.branch

    med = statistics.median

    def iqr(xs: list[float]) -> str:
        q = statistics.quantiles(xs, n=4)
        return f"IQR {q[0]:.3f}..{q[2]:.3f}"

    print(f"frame: {path.name}  ({frame.width}x{frame.height}, {ticks} ticks, action {run.plan.action}, branch {run.plan.branch})")
    print(f"repeats: {args.repeats}")
    print(f"tree run (ticking to the end):         median {med(tree_ms):8.2f} ms")
    print(f"  geometry + detector inside it:       median {med(geo_ms):8.2f} ms")
    print(f"  tree overhead (direct):              median {med(direct):8.3f} ms  {iqr(direct)}  ({med(direct) / ticks:.3f} ms a tick)")
    print(f"reference policy, same scene given:    median {med(ref_ms):8.2f} ms")
    print(f"  tree minus reference (paired):       median {med(paired):8.3f} ms  {iqr(paired)}")
    ok = med(direct) < 2.0
    print(f"target < 2 ms: {'met' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
