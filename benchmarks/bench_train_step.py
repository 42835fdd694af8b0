"""One training step of the shipped network, side by side: float32 as before (contiguous),
float32 channels-last, bf16 autocast (``train.precision: auto`` on a CPU with bf16 units) and
bf16 compiled (``train.compile: true``). Prints a table of medians.

    python benchmarks/bench_train_step.py [--data data/def2k] [--frames 96] [--rounds 3]

A step is what ``mgbt train`` runs for one batch: the forward pass, the loss (with the ProbIoU
term at weight 2), backward, gradient clipping, AdamW and the EMA, on batches of the data set's
augmented training frames (``train.scale_range_px_per_m=[330,520]``, as the shipped weights
were trained); the data column is the augmentation and targets of one batch. The modes are
interleaved over ``--rounds`` so a busy spell of the machine falls on all of them. bf16 on a
CPU without bf16 units runs, slowly: ``auto`` would pick float32 there.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("data/def2k"), help="a data set with train frames (mgbt synth)")
    ap.add_argument("--frames", type=int, default=96, help="training frames to time on (batches of 8)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    import torch

    from mgbt.config import load_config
    from mgbt.perception import train as T
    from mgbt.perception.data import collate
    from mgbt.perception.distributed import Dist
    from mgbt.perception.loss import LossWeights, yolo_loss

    cfg = load_config(None, ["train.scale_range_px_per_m=[330,520]"])
    torch.set_num_threads(args.threads)
    T._seed_all(0)
    dist_ = Dist()
    from mgbt.geometry.plane import TableFit
    from mgbt.perception.data import network_scales

    ds_, train, _, swap_rb = T._read_one(args.data, cfg, dist_)  # step 2 for the first frames only
    n = min(args.frames, len(train)) // 8 * 8
    train = train[:n]
    dc = cfg.detector
    # each frame's network long side and table px/m, as mgbt train sizes them (train_data.read_data)
    scales = network_scales(train, dc.image_size, cfg.train.scale_range_px_per_m, TableFit.of(cfg.table), dc.max_image_size)
    data = T._Data([ds_], train, [], swap_rb, sum(len(s.boxes) for s in train), [n for n, _ in scales], [], [p for _, p in scales])
    net = T._build_network(cfg, data, None, {}, dist_)
    ds = T._make_loaders(cfg, data, net.anchors, dist_).train_ds
    batches = [collate([ds[i] for i in range(b, b + 8)]) for b in range(0, n, 8)]
    t = time.perf_counter()
    for _ in range(5):
        collate([ds[i] for i in range(8)])
    data_ms = (time.perf_counter() - t) / 5 * 1e3
    weights = LossWeights(probiou=2.0)
    cpu = torch.device("cpu")

    def steps(model, precision: str | None) -> list[float]:
        out = []
        for imgs, pos, ign, _, _ in batches:
            t0 = time.perf_counter()
            x = imgs.float().div_(255.0)
            outs = model(x) if precision is None else T.forward_at(model, x, precision, cpu)
            loss, _ = yolo_loss(outs, pos, ign, net.anchors, net.spec.num_classes, weights, 0.5)
            net.opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.model.parameters(), 10.0)
            net.opt.step()
            net.ema.update(net.model)
            out.append((time.perf_counter() - t0) * 1e3)
        return out

    compiled = torch.compile(net.model)
    t = time.perf_counter()
    steps(compiled, "bf16")  # compiles (or reads the compile cache)
    compile_s = time.perf_counter() - t
    res: dict[str, list[float]] = {}
    warm = min(2, len(batches) - 1)  # steps after a change of layout warm its kernels up
    for _ in range(args.rounds):
        net.model.to(memory_format=torch.contiguous_format)
        res.setdefault("float32, as before (contiguous)", []).extend(steps(net.model, None)[warm:])
        net.model.to(memory_format=torch.channels_last)
        res.setdefault("float32, channels-last", []).extend(steps(net.model, "fp32")[warm:])
        res.setdefault("bf16 autocast", []).extend(steps(net.model, "bf16")[warm:])
        res.setdefault("bf16, compiled", []).extend(steps(compiled, "bf16"))
    print(f"{n} frames of {args.data}, batch 8, {args.threads} threads; data per batch {data_ms:.0f} ms; "
          f"compile + first pass {compile_s:.0f} s; auto here: {T.resolve_precision('auto', cpu)}")
    base = float(np.median(res["float32, as before (contiguous)"])) + data_ms
    print(f"| mode | ms a step (with data) | steps a minute | |\n|---|---|---|---|")
    for name, v in res.items():
        ms = float(np.median(v)) + data_ms
        print(f"| {name} | {ms:.0f} | {60e3 / ms:.0f} | {base / ms:.2f}x |")


if __name__ == "__main__":
    main()
