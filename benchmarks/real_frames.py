"""Plans on real camera frames, scored against what a person expects of each (not a test).

    python benchmarks/real_frames.py DIR                      # DIR holds NAME.npz and expect.json
    python benchmarks/real_frames.py DIR --sheet sheet.png --json out.json [--set key=value ...]
    python benchmarks/real_frames.py DIR --detections [--set detector.weights=W.pt ...]

Each frame is planned with the shipped config and detector (``mgbt plan``'s planner) and judged
by :func:`mgbt.bench.real.score_plan` (``expect.json``'s format is in that module and in
docs/cameras.md): the right kind of action, a towel grasp on the towel, a rigid target that
stands on the table. Prints one row a frame and a summary per camera group; ``--sheet`` writes
the overlays side by side. ``--detections`` scores the detector instead
(:func:`mgbt.bench.real.score_detections`): per frame its boxes, the false ones (an object
class on a towel alone, a covered class where no towel lies) and whether a towel-class box
was found on a towel frame. The frames are not the project's to ship: point it at a folder
(``MGBT_REAL_FRAMES`` in the tests).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--sheet", type=Path, default=None, help="write the overlays side by side to this PNG")
    ap.add_argument("--json", type=Path, default=None, help="write the per-frame verdicts here")
    ap.add_argument("--set", action="append", default=[], help="config override key=value (as mgbt plan --set)")
    ap.add_argument("--detections", action="store_true", help="score the detector's boxes, not the plans")
    args = ap.parse_args(argv)
    if args.detections:
        return detections(args.folder, args.set)

    from mgbt.bench.real import contact_sheet, describe, load_expectations, score_plan, summary_rows
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner
    from mgbt.frame.npz import load_frame
    from mgbt.viz import draw_plan, write_png

    exp = load_expectations(args.folder)
    cfg = load_config(None, args.set)
    planner = Planner(cfg, resolve_tree_path(cfg))
    scores, images, times = [], [], []
    for name, e in exp.items():
        frame = load_frame(args.folder / f"{name}.npz")
        t0 = time.perf_counter()
        run = planner.run(frame)
        times.append(time.perf_counter() - t0)
        plan = run.plan.to_dict()
        s = score_plan(plan, e, frame.rgb, frame.K)
        scores.append(s)
        print(f"{name:18s} {e.group:12s} {e.kind:11s} {plan['action']:12s} {'right' if s.right else 'WRONG':6s} {s.why}")
        if args.sheet is not None:
            images.append(draw_plan(frame, run, cfg))
    print()
    print("| group | right | of |")
    print("|---|---|---|")
    for g, ok, n in summary_rows(scores):
        print(f"| {g} | {ok} | {n} |")
    print(f"\nplan time per frame: median {1000 * float(np.median(times)):.0f} ms")
    if args.sheet is not None:
        write_png(args.sheet, contact_sheet(images))
        print(f"wrote {args.sheet}")
    if args.json is not None:
        args.json.write_text(json.dumps([describe(s) for s in scores], indent=1) + "\n", encoding="utf-8")
    return 0 if all(s.right for s in scores) else 1


def detections(folder: Path, settings: list[str]) -> int:
    """Score the detector on every frame of ``folder``; 0 when every frame is right."""
    from mgbt.bench.real import load_expectations, score_detections
    from mgbt.config import load_config
    from mgbt.frame.npz import load_frame
    from mgbt.perception.factory import make_detector

    cfg = load_config(None, settings)
    detector = make_detector(cfg)
    rows = []
    for name, e in load_expectations(folder).items():
        det = detector.detect(load_frame(folder / f"{name}.npz"))
        s = score_detections(np.asarray(det.classes), np.asarray(det.scores), e, cfg)
        rows.append(s)
        found = {True: "yes", False: "NO", None: "-"}[s.towel_found]
        boxes = ", ".join(f"{c} {v:.2f}" for c, v in s.boxes) or "none"
        print(f"{name:18s} {e.kind:11s} false {s.false_positives}  towel {found:3s}  {boxes}")
    n = len(rows)
    fp = [r.false_positives for r in rows]
    print(f"\nframes right {sum(r.right for r in rows)} of {n}; false positives per frame: mean {np.mean(fp):.2f}, "
          f"total {sum(fp)} (on a towel alone {sum(r.false_on_towel for r in rows)}, covered without a towel "
          f"{sum(r.covered_without_towel for r in rows)}, a towel where none lies {sum(r.towel_without_towel for r in rows)}); towel frames with a towel box "
          f"{sum(r.towel_found is True for r in rows)} of {sum(r.towel_found is not None for r in rows)}")
    return 0 if all(r.right for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
