"""Benchmark of the grasp planning steps (not a test): median milliseconds per step.

    python benchmarks/bench_planning.py                 # fixtures/*.npz, else the fixtures' scenes
                                                        # rendered in memory, else random frames
    python benchmarks/bench_planning.py f1.npz f2.npz --runs 9

Detections are the frames' ground truth (``gt_rboxes``, score 1.0), so the detector is
not timed. Steps:

  scene      build_planning_scene (back-projection, RANSAC plane, table coordinates, grid)
  lift       lift_detections (all detections)
  collide    one collision test: N(L), N(R) of one grasp's two finger boxes
  count10    10 finger boxes, grid counter; and the same 10 boxes by naive numpy over
             every point (naive10) and by open3d's OrientedBoundingBox (o3d10)
  rigid      one full rigid_search (plain; candidates x samples until the first free)
  towel      one towel_grasp (with exclusion when the frame has covered shapes)
  plan       the whole reference plan: scene + lift + the branch it takes
"""

from __future__ import annotations

import os

# One BLAS thread, set before numpy loads (override from the environment): the planner's
# arrays are small, and OpenBLAS threads on a few shared cores make the RANSAC plane's
# products 3-10x slower (measured: plane fit 6 -> 2.3 ms, scene 23 -> 9.4 ms at 640x480).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mgbt.config import load_config  # noqa: E402
from mgbt.grasping.gripper import finger_boxes  # noqa: E402
from mgbt.grasping.lift import lift_detections  # noqa: E402
from mgbt.grasping.reference import plan_reference  # noqa: E402
from mgbt.grasping.rigid import rigid_attempt, rigid_candidates, rigid_search  # noqa: E402
from mgbt.grasping.scene import build_planning_scene, count_points_in_boxes  # noqa: E402
from mgbt.grasping.towel import towel_grasp  # noqa: E402
from mgbt.perception.detections import Detections  # noqa: E402


def _frames(paths: list[str], cfg):
    """(name, depth, K, detections) of each frame: files given, fixtures, or synthetic."""
    from mgbt.frame import load_frame

    files = [Path(p) for p in paths] or sorted((ROOT / "fixtures").glob("*.npz"))
    out = []
    for f in files:
        fr = load_frame(f)
        n = 0 if fr.gt_rboxes is None else len(fr.gt_rboxes)
        det = Detections(fr.gt_rboxes, fr.gt_classes, np.ones(n)) if n else Detections()
        out.append((f.name, fr.depth, fr.K, det))
    if out:
        return out
    try:  # the fixtures' hand-laid scenes, rendered in memory
        from mgbt.sim.fixtures import FIXTURES, make_fixture

        for spec in FIXTURES:
            sf = make_fixture(spec.name)
            n = len(sf.gt_rboxes)
            det = Detections(sf.gt_rboxes, sf.gt_classes, np.ones(n)) if n else Detections()
            out.append((f"fixture:{spec.name}", sf.render.depth, sf.K, det))
        return out
    except ImportError:
        pass
    from mgbt.sim.scene import KINDS, sample_scene
    from mgbt.sim.synth import synthesize

    for k, kind in enumerate(KINDS):
        rng = np.random.default_rng([7, 0, k])
        sf = synthesize(sample_scene(rng, kind=kind), rng)
        n = len(sf.gt_rboxes)
        det = Detections(sf.gt_rboxes, sf.gt_classes, np.ones(n)) if n else Detections()
        out.append((f"synthetic:{kind}", sf.render.depth, sf.K, det))
    return out


def _time(fn, runs: int) -> tuple[float, float, object]:
    ts = []
    res = None
    for _ in range(runs):
        t = time.perf_counter()
        res = fn()
        ts.append(1000.0 * (time.perf_counter() - t))
    return statistics.median(ts), min(ts), res


def _naive_count(points: np.ndarray, boxes) -> list[int]:
    out = []
    for b in boxes:
        loc = np.abs((points - b.center.astype(np.float32)) @ b.rotation.astype(np.float32))
        out.append(int(np.all(loc <= b.half.astype(np.float32), axis=1).sum()))
    return out


def _o3d_count(pcd, boxes) -> list[int]:
    import open3d as o3d

    out = []
    for b in boxes:
        obb = o3d.geometry.OrientedBoundingBox(b.center, b.rotation, b.extents)
        out.append(len(obb.get_point_indices_within_bounding_box(pcd.points)))
    return out


def _ten_boxes(scene, objects, cfg):
    """10 finger boxes around the first liftable objects' grasps (5 grasps x 2)."""
    boxes = []
    cands = [o for o in rigid_candidates(objects) if o.liftable] or [o for o in objects if o.liftable]
    k = 0
    while cands and len(boxes) < 10:
        o = cands[k % len(cands)]
        a = rigid_attempt(scene, o, k % 3, bool((k // 3) % 2), cfg)
        boxes.extend(a.finger_boxes)
        k += 1
    if not boxes:  # no object: boxes at random places over the cloud
        rng = np.random.default_rng(0)
        for _ in range(5):
            c = scene.points[rng.integers(scene.n_points)].astype(np.float64)
            boxes.extend(finger_boxes(c, scene.basis[0], -scene.basis[2], 0.05, 0.03, cfg.gripper))
    return boxes[:10]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("frames", nargs="*", help="frame files (default: fixtures/*.npz, else synthetic)")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--config", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="config override")
    ap.add_argument("--no-o3d", action="store_true", help="skip the open3d comparison")
    args = ap.parse_args(argv)
    cfg = load_config(args.config, args.overrides)
    frames = _frames(args.frames, cfg)
    cols = ["scene", "lift", "collide", "count10", "naive10", "o3d10", "rigid", "towel", "plan"]
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; "
          f"table.sample_points={cfg.table.sample_points}")
    print(f"{'frame':34s} {'pts':>7s} {'det':>3s} " + " ".join(f"{c:>8s}" for c in cols) + "  branch")
    print(" " * 47 + "(median ms over %d runs; min in the summary)" % args.runs)
    allrows: dict[str, list[tuple[float, float]]] = {c: [] for c in cols}
    for name, depth, K, det in frames:
        row: dict[str, tuple[float, float]] = {}
        row["scene"] = _time(lambda: build_planning_scene((depth, K), cfg), args.runs)[:2]
        scene = build_planning_scene((depth, K), cfg)
        med, mn, objects = _time(lambda: lift_detections(scene, det, cfg), args.runs)
        row["lift"] = (med, mn)
        boxes = _ten_boxes(scene, objects, cfg) if scene.valid else []
        if boxes:
            row["collide"] = _time(lambda: count_points_in_boxes(scene, boxes[:2]), args.runs * 5)[:2]
            row["count10"] = _time(lambda: count_points_in_boxes(scene, boxes), args.runs * 3)[:2]
            above = scene.points[scene.above_index]
            ref = _naive_count(above, boxes)
            got = count_points_in_boxes(scene, boxes).tolist()
            assert got == ref or max(abs(a - b) for a, b in zip(got, ref)) <= 2, (got, ref)
            row["naive10"] = _time(lambda: _naive_count(scene.points, boxes), args.runs)[:2]
            if not args.no_o3d:
                import open3d as o3d

                pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene.points.astype(np.float64)))
                row["o3d10"] = _time(lambda: _o3d_count(pcd, boxes), args.runs)[:2]
        if any(not o.covered for o in objects):
            row["rigid"] = _time(lambda: rigid_search(scene, objects, cfg), args.runs)[:2]
        covered = any(o.covered for o in objects)
        if covered or not objects:
            row["towel"] = _time(lambda: towel_grasp(scene, objects, cfg, exclude=covered), args.runs)[:2]

        def _plan():
            sc = build_planning_scene((depth, K), cfg)
            return plan_reference(sc, det, cfg)

        med, mn, out = _time(_plan, args.runs)
        row["plan"] = (med, mn)
        for c, v in row.items():
            allrows[c].append(v)
        cells = " ".join(f"{row[c][0]:8.2f}" if c in row else f"{'-':>8s}" for c in cols)
        print(f"{name[:34]:34s} {scene.n_points:7d} {len(det):3d} {cells}  {out.branch}")
    print("\nsummary (median of the per-frame medians / best single run, ms):")
    for c in cols:
        v = allrows[c]
        if v:
            print(f"  {c:8s} {statistics.median(m for m, _ in v):8.2f}  {min(n for _, n in v):8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
