"""What the bench measures: one variant's figures (:func:`summarise`), and whether each ablation
shows the effect the paper claims for the part it removes (:data:`CLAIMS`, :func:`effect`).
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.bench.record import Record

__all__ = ["CLAIMS", "PHYSICS_METRICS", "KIND_ORDER", "failure_names", "summarise", "percentiles", "figure", "effect"]

KIND_ORDER = ("clear_rigid", "crowded_rigid", "covered", "towel_only", "empty")

#: What the paper claims each ablated part buys, and the figures that show it when the claim
#: holds: (claim, [(metric, the direction it moves in the ablated row), ...]); the first
#: metric is the headline one (``effect.shown``), the others are reported beside it.
CLAIMS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "axis_aligned": (
        "rotated boxes locate rotated objects; upright boxes cover neighbours and shrink the free region (Fig. 2)",
        [("success_rate", "down"), ("failures.too_narrow+collision+multi_object", "up"), ("exclusion.excluded_points_p50", "up")],
    ),
    "no_exclusion": (
        "excluding C(sob) and C'(rob) keeps towel grasps off covered objects (§IV-B)",
        [("failures.hit_covered", "up"), ("success_rate", "down")],
    ),
    "no_collision_test": (
        "the finger-box collision test avoids collisions (§III-C)",
        [("failures.collision+multi_object", "up"), ("success_rate", "down")],
    ),
    "no_rotate90": (
        "the rotate-90 fallback grasps what the plain search cannot (§IV-C)",
        [("success_rate", "down"), ("push_rate", "up")],
    ),
    "no_push": ("pushing resolves tables where no grasp is free (§IV-C)", [("success_rate", "down")]),
    "fixed_opening": (
        "an opening of 1.5 w_r avoids grasping several objects at once (§I, §IV-C)",
        [("failures.multi_object", "up"), ("failures.collision+multi_object", "up"), ("success_rate", "down")],
    ),
    "learned_detector": ("the learned detector comes close to ground-truth boxes", [("success_rate", "down")]),
    "rgb_input": (
        "Green-Blue-Depth input beats RGB, above all on white-on-white tables (§IV-A)",
        [("success_rate", "down"), ("hard_case.success_rate", "down")],
    ),
    "paper_angles": ("regressed angles vs the paper's fixed anchor angles (eq. 1)", [("success_rate", "down")]),
}
#: What the geometric judge's failure names become when the plans are executed in physics.
PHYSICS_METRICS = {
    "failures.hit_covered": "failures.dragged_object",
    "failures.too_narrow+collision+multi_object": "failures.collision+multi_object+miss",
}


def percentiles(values: Sequence[float]) -> dict:
    if not values:
        return {"p50": None, "p90": None}
    a = np.asarray(values, dtype=np.float64)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p90": round(float(np.percentile(a, 90)), 3)}


def failure_names(physics: bool) -> tuple[str, ...]:
    """Every failure a judge can name (physics: the simulator's, and the judge's rules for ``none``)."""
    from mgbt.sim.judge import FAILURE_NAMES, NONE_FAILURES

    if not physics:
        return FAILURE_NAMES
    from mgbt.sim.physics.after_push import AFTER_PUSH_OUTCOMES
    from mgbt.sim.physics.execute import PUSH_OUTCOMES, RIGID_OUTCOMES, SIM_FAILURES, TOWEL_OUTCOMES

    # one name once: fell_off is both a grasp's and a push's
    return tuple(dict.fromkeys(
        RIGID_OUTCOMES + TOWEL_OUTCOMES + PUSH_OUTCOMES + AFTER_PUSH_OUTCOMES + NONE_FAILURES + ("bad_plan",) + SIM_FAILURES
    ))


def summarise(records: Sequence[Record], names: Sequence[str] | None = None) -> dict:
    """The figures of one variant: success overall and per kind, failures by name, push rate, latency."""
    FAILURE_NAMES = failure_names(False) if names is None else tuple(names)

    n = len(records)
    ok = sum(r.success for r in records)
    per_kind: dict[str, dict] = {}
    kinds = [k for k in KIND_ORDER if any(r.kind == k for r in records)]
    kinds += sorted({r.kind for r in records} - set(kinds))
    for k in kinds:
        rs = [r for r in records if r.kind == k]
        per_kind[k] = {"scenes": len(rs), "success_rate": round(sum(r.success for r in rs) / len(rs), 4)}
    hard = [r for r in records if r.hard_case]
    failures = {name: 0 for name in FAILURE_NAMES}
    failures["error"] = 0
    failures.update(Counter(r.failure for r in records if r.failure))
    actions = Counter(r.action for r in records)
    excl = [r.excluded_points for r in records if r.excluded_points is not None]
    return {
        "scenes": n,
        "success_rate": round(ok / n, 4) if n else None,
        "successes": ok,
        "per_kind": per_kind,
        "hard_case": {"scenes": len(hard), "success_rate": round(sum(r.success for r in hard) / len(hard), 4) if hard else None},
        "failures": failures,
        "push_rate": round(actions.get("push", 0) / n, 4) if n else None,
        "actions": dict(sorted(actions.items())),
        "exclusion": {
            "scenes": len(excl),
            "excluded_points_p50": round(float(np.median(excl)), 1) if excl else None,
        },
        "latency_ms": {
            key: percentiles([r.timing_ms[key] for r in records if key in r.timing_ms])
            for key in ("detect", "plan", "total", "scene", "lift", "tree")
        },
    }


def figure(summary: dict, metric: str) -> float | None:
    """A figure of a summary by name: ``success_rate``, ``failures.a+b``, ``hard_case.success_rate``."""
    if metric.startswith("failures."):
        return float(sum(summary["failures"].get(k, 0) for k in metric[len("failures."):].split("+")))
    node: Any = summary
    for part in metric.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return None if node is None else float(node)


def _verdict(a: float | None, b: float | None, direction: str) -> str:
    if a is None or b is None:
        return "not measured"
    if a == b:
        return "no difference"
    return "shown" if (b < a if direction == "down" else b > a) else "opposite"


def effect(name: str, main: dict, row: dict, physics: bool = False) -> dict:
    claim, metrics = CLAIMS[name]
    if physics:
        metrics = [(PHYSICS_METRICS.get(m, m), d) for m, d in metrics]
    checks = []
    for metric, direction in metrics:
        a, b = figure(main, metric), figure(row, metric)
        checks.append({"metric": metric, "main": a, "ablation": b, "expected": direction, "verdict": _verdict(a, b, direction)})
    head = checks[0]
    return {**head, "claim": claim, "shown": head["verdict"] == "shown", "checks": checks}

