"""The detector on another renderer's frames (not a test): mAP50 on the same settled scenes drawn
by the project's ray-cast renderer and by MuJoCo's rasteriser, side by side.

    python benchmarks/other_renderer.py                          # 60 scenes of seed 777, d415_640
    python benchmarks/other_renderer.py --scenes 100 --camera d435_848 --json out.json

Each scene is drawn as ``mgbt eval --cameras`` draws it, its world built and settled in MuJoCo
(as ``mgbt episode`` does before its first look), then rendered twice from the same camera with
exact depth: by :func:`mgbt.sim.physics.episode.render_state` (the project's renderer, ``ideal``
sensor: its textures, decals and shading) and by :func:`mgbt.sim.physics.render.render_mujoco`
(MuJoCo's: one flat colour per body, its own lights, no texture). The ground-truth boxes are
the project's render's, moved to MuJoCo's principal point; the two depth maps agree to a
fraction of a millimetre where both see the same surface (printed). The gap between the two
rows is what the detector's learned look of one renderer costs on another. Needs an offscreen GL
context (EGL: ``libegl1``; ``MUJOCO_GL`` is set to ``egl`` unless given).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported anywhere

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--seed", type=int, default=777)
    ap.add_argument("--camera", default="d415_640")
    ap.add_argument("--weights", default=None)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--json", default=None, help="write every number here")
    args = ap.parse_args(argv)

    from mgbt.config import load_config
    from mgbt.frame import validate_arrays
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.perception.evaluate import _detectors, evaluate_detections
    from mgbt.sim.dataset import draw_scene, frame_rng, settled_state
    from mgbt.sim.physics.episode import render_state
    from mgbt.sim.physics.render import mujoco_renderer_available, render_mujoco, shift_rboxes

    if not mujoco_renderer_available():
        print("other_renderer: no offscreen GL context for MuJoCo here (install libegl1, or set MUJOCO_GL)", file=sys.stderr)
        return 2
    cfg = load_config(None, args.overrides)
    cfg, _det, eval_det = _detectors(cfg, "yolo", args.weights)
    opts = camera_synth_options(cfg, args.camera, args.seed, sensor="ideal")
    names = list(cfg.class_names)
    covered = [c.covered for c in cfg.classes]
    rows: dict[str, tuple[list, list]] = {"project renderer": ([], []), "MuJoCo renderer": ([], [])}
    depth_diff_mm: list[float] = []
    t0 = time.perf_counter()
    for i in range(args.scenes):
        scene, _ = draw_scene(i, opts)
        state = settled_state(scene, i, opts)
        sf = render_state(state, scene, frame_rng(args.seed, 10_000_000 + i), cfg, noise=False, sensor="ideal")
        arrays = sf.frame_arrays()
        H, W = sf.render.depth.shape
        rgb, depth, K_mj = render_mujoco(state, sf.K, sf.T_base_camera, W, H, scene.table_color)
        ours = validate_arrays(arrays, source=f"{args.camera}/seed{args.seed}_{i:06d}")
        mj_arrays = dict(arrays, rgb=rgb, depth=depth, K=K_mj, gt_rboxes=shift_rboxes(sf.gt_rboxes, sf.K, K_mj))
        mj_arrays.pop("instance_ids", None)
        mj = validate_arrays(mj_arrays, source=f"{args.camera}/seed{args.seed}_{i:06d} (MuJoCo)")
        for key, fr in (("project renderer", ours), ("MuJoCo renderer", mj)):
            rows[key][0].append(eval_det.detect(fr))
            rows[key][1].append((fr.gt_rboxes, fr.gt_classes))
        # the two renderers' geometry: our depth sampled where MuJoCo's pixel centres fall
        v, u = np.mgrid[0:H, 0:W]
        us = np.clip(np.round(sf.K[0, 2] + (u - K_mj[0, 2]) * sf.K[0, 0] / K_mj[0, 0]).astype(int), 0, W - 1)
        vs = np.clip(np.round(sf.K[1, 2] + (v - K_mj[1, 2]) * sf.K[1, 1] / K_mj[1, 1]).astype(int), 0, H - 1)
        d0 = sf.render.depth[vs, us]
        ok = (d0 > 0) & (depth > 0)
        if ok.any():
            depth_diff_mm.append(float(np.median(np.abs(d0[ok] - depth[ok]))) * 1e3)
        print(f"\r{i + 1}/{args.scenes} scenes", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    out = {"camera": args.camera, "seed": args.seed, "scenes": args.scenes, "seconds": time.perf_counter() - t0}
    out["depth_median_abs_diff_mm"] = float(np.median(depth_diff_mm)) if depth_diff_mm else None
    print(f"{args.scenes} settled scenes of seed {args.seed}, {args.camera}, exact depth; weights {eval_det.source}")
    print("| renderer | mAP50 ArIOU (± s.e.) | rigid | covered | IoU | " + " | ".join(names) + " |")
    print("|---|---|---|---|---|" + "---|" * len(names))
    for key, (dets, gts) in rows.items():
        r = evaluate_detections(dets, gts, names, covered, cfg.detector.score_threshold)
        out[key] = r
        per = r.get("ap50_ariou_per_class", {})

        def f(x):
            return "–" if x is None else f"{x:.3f}"

        print(
            f"| {key} | **{f(r.get('map50_ariou'))}** ± {f(r.get('map50_ariou_se'))} | {f(r.get('map50_ariou_rigid'))} | "
            f"{f(r.get('map50_ariou_covered'))} | {f(r.get('map50_iou'))} | " + " | ".join(f(per.get(n)) for n in names) + " |"
        )
    print(f"depth of the two renderers, median |difference| over pixels both hit: {out['depth_median_abs_diff_mm']:.2f} mm; {out['seconds']:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
