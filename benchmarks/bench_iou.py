"""Timings of the exact rotated IoU, ArIOU and rotated NMS (median of a few runs).

    python benchmarks/bench_iou.py [--repeats 5] [--seed 0]

Cases:
  * 1000 x 1000 boxes scattered over a 640 x 480 image, lengths 20-160 px, aspect 0.25-1
    (the pair prefilter rejects most pairs, as in a real scene);
  * 300 x 300 and 1000 x 1000 boxes piled on one spot, so every pair overlaps and is
    clipped (the worst case);
  * NMS of 2000 detector-like boxes: 100 objects x 20 jittered proposals.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from mgbt.geometry.iou import ariou, rotated_iou, rotated_nms


def scene_boxes(rng: np.random.Generator, n: int, w: float = 640.0, h: float = 480.0) -> np.ndarray:
    """(n, 5) boxes over a w x h image with realistic object sizes."""
    length = rng.uniform(20.0, 160.0, n)
    width = length * rng.uniform(0.25, 1.0, n)
    return np.c_[rng.uniform(0, w, n), rng.uniform(0, h, n), length, width, rng.uniform(0, 180, n)]


def piled_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 5) boxes whose centres lie within 2 px of one point: every pair overlaps."""
    b = scene_boxes(rng, n)
    b[:, :2] = 320.0 + rng.uniform(-2.0, 2.0, (n, 2))
    return b


def proposals(rng: np.random.Generator, objects: int = 100, per: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Detector-like output before NMS: jittered copies of each object, random scores."""
    base = scene_boxes(rng, objects)
    jitter = rng.normal(0.0, [3.0, 3.0, 4.0, 2.0, 8.0], (objects * per, 5))
    boxes = np.repeat(base, per, axis=0) + jitter
    boxes[:, 2:4] = np.abs(boxes[:, 2:4]) + 1.0
    return boxes, rng.uniform(0.0, 1.0, objects * per)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    a, b = scene_boxes(rng, 1000), scene_boxes(rng, 1000)
    pa, pb = piled_boxes(rng, 300), piled_boxes(rng, 300)
    qa, qb = piled_boxes(rng, 1000), piled_boxes(rng, 1000)
    nb, ns = proposals(rng)

    rows: list[tuple[str, str, float, str]] = []

    def case(name: str, pairs: int, fn: Callable[[], object], note: Callable[[], str], repeats: int) -> None:
        t = median_time(fn, repeats)
        rows.append((name, f"{pairs:,}", t, note()))

    overlap = lambda x, y: f"{(rotated_iou(x, y) > 0).mean():.1%} of pairs overlap"  # noqa: E731
    case("rotated_iou 1000x1000 scene", 10**6, lambda: rotated_iou(a, b), lambda: overlap(a, b), args.repeats)
    case("ariou       1000x1000 scene", 10**6, lambda: ariou(a, b), lambda: "", args.repeats)
    case("rotated_iou 300x300 all overlap", 90_000, lambda: rotated_iou(pa, pb), lambda: overlap(pa, pb), args.repeats)
    case(
        "rotated_iou 1000x1000 all overlap",
        10**6,
        lambda: rotated_iou(qa, qb),
        lambda: overlap(qa, qb),
        max(1, min(args.repeats, 3)),
    )
    for metric in ("ariou", "iou"):
        case(
            f"rotated_nms 2000 boxes ({metric}, 0.3)",
            2000,
            lambda m=metric: rotated_nms(nb, ns, 0.3, metric=m),  # type: ignore[misc]
            lambda m=metric: f"{len(rotated_nms(nb, ns, 0.3, metric=m))} kept",  # type: ignore[misc]
            args.repeats,
        )

    print(f"{'case':38s} {'pairs/boxes':>12s} {'median s':>10s}  note")
    for name, n, t, note in rows:
        print(f"{name:38s} {n:>12s} {t:10.4f}  {note}")


if __name__ == "__main__":
    main()
