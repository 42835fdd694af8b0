"""Benchmark of one plan per camera frame (not a test): end-to-end latency of ``Planner.run``
on held-out bench frames, side by side for each network runtime and thread count, on a quiet
machine and beside one competing busy process.

    python benchmarks/bench_latency.py                    # 40 frames of seed 9000, idle and --load
    python benchmarks/bench_latency.py --frames 60 --no-load
    python benchmarks/bench_latency.py --variants onnx:2,torch:2
    python benchmarks/bench_latency.py --variants default,nocrop --no-load   # the object crop
    python benchmarks/bench_latency.py --variants default,nocrop --no-load --camera wide_640_far
    python benchmarks/bench_latency.py --variants default,set:detector.scale_target=nearest --no-load --camera d435_848
    python benchmarks/bench_latency.py --variants "default,set:detector.scale_range_px_per_m=[330,520]" --no-load
    PYTHONPATH=/old/checkout python benchmarks/bench_latency.py --variants default,labels   # older code

Every variant plans every frame in turn (frame-major), so a slow moment of the machine hits
all of them alike; each variant first plans 3 frames unmeasured. ``labels`` is the planner
with ground-truth boxes (the planning alone: scene, lift, tree); ``nocrop`` the shipped
config with the network run on the whole frame (``detector.crop_to_objects: false``). Columns, milliseconds:

  total p50 / p90   Planner.run wall time, frame in memory to plan
  detect p50        the detector (compose the GBD input, network, decode, NMS)
  network p50       the network alone
  plan p50          total - detect (scene, lift, tree)

``--load``: the same again with one other process spinning on a core (``while True: pass``),
as a robot's computer runs a camera driver and a controller beside the planner.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v), q)) if v else float("nan")


def split_variants(text: str) -> list[str]:
    """``--variants`` split on the commas outside brackets, so a ``set:`` value may be a list
    (``set:detector.scale_range_px_per_m=[330,520]``)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return out + [cur]


def make_planners(variants: list[str]) -> dict:
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    planners = {}
    for v in variants:
        if v == "labels":
            cfg = load_config(None, ["detector.kind=labels"])
        elif v == "default":  # the config as shipped (also what older checkouts understand)
            cfg = load_config(None)
        elif v == "nocrop":  # the shipped config, the network on the whole frame
            cfg = load_config(None, ["detector.crop_to_objects=false"])
        elif v.startswith("set:"):  # the shipped config with overrides: set:KEY=VALUE+KEY=VALUE
            cfg = load_config(None, v[4:].split("+"))
        else:
            rt, threads = v.split(":")
            cfg = load_config(None, [f"detector.runtime={rt}", f"detector.num_threads={threads}"])
        planners[v] = Planner(cfg, resolve_tree_path(cfg))
    return planners


def measure(planners: dict, frames: list, warmup: int = 3) -> dict:
    rows = {v: {"total": [], "detect": [], "network": []} for v in planners}
    for i, frame in enumerate(frames):
        for v, planner in planners.items():
            t0 = time.perf_counter()
            res = planner.run(frame)
            total = (time.perf_counter() - t0) * 1e3
            if i < warmup:
                continue
            t = res.plan.to_dict().get("timing_ms") or {}
            rows[v]["total"].append(total)
            rows[v]["detect"].append(float(t.get("detect", 0.0)))
            det = getattr(planner, "detector", None)
            rows[v]["network"].append(float(getattr(det, "last_timing_ms", {}).get("network", 0.0)))
    return rows


def table(rows: dict, title: str) -> str:
    lines = [f"### {title}", "", "| variant | total p50 | total p90 | detect p50 | network p50 | plan p50 |",
             "|---|---|---|---|---|---|"]
    for v, r in rows.items():
        plan = [a - b for a, b in zip(r["total"], r["detect"])]
        lines.append(
            f"| {v} | {statistics.median(r['total']):.1f} | {pct(r['total'], 90):.1f} | "
            f"{statistics.median(r['detect']):.1f} | {statistics.median(r['network']):.1f} | {statistics.median(plan):.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--seed", type=int, default=9000)
    ap.add_argument("--camera", default=None, help="a camera preset (mgbt synth --camera); default: the default camera")
    ap.add_argument("--variants", default="openvino:1,openvino:2,onnx:1,onnx:2,torch:1,torch:2,labels",
                    help="runtime:threads, comma-separated; 'labels' for planning with ground-truth boxes, "
                    "'default' for the shipped config, 'nocrop' for it without detector.crop_to_objects, "
                    "'set:KEY=VALUE+KEY=VALUE' for it with overrides")
    ap.add_argument("--no-load", action="store_true", help="skip the run beside a busy process")
    ap.add_argument("--load-only", action="store_true", help="only the run beside a busy process")
    a = ap.parse_args()

    from mgbt.bench import generate_scenes
    from mgbt.config import load_config

    cfg = load_config(None)
    frames = [s.frame for s in generate_scenes(a.frames, a.seed, cfg, camera=a.camera)]
    planners = make_planners(split_variants(a.variants))
    sizes = sorted({f"{f.depth.shape[1]}x{f.depth.shape[0]}" for f in frames})
    print(f"{len(frames)} frames of seed {a.seed} ({a.camera or 'the default camera'}, {', '.join(sizes)}), "
          f"{os.cpu_count()} CPUs, first 3 unmeasured\n")
    if not a.load_only:
        print(table(measure(planners, frames), "quiet machine"), "\n", flush=True)
    if not a.no_load:
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            time.sleep(1.0)
            print(table(measure(planners, frames), "beside one busy process (--load)"), flush=True)
        finally:
            busy.kill()
            busy.wait()


if __name__ == "__main__":
    main()
