"""Per-class score thresholds (issue 35 item 4, "know when unsure"): what
``detector.class_score_thresholds`` says as one value a class, and how ``mgbt eval
--choose-thresholds`` picks them from a validation set.

A detector's score is ``sigmoid(objectness) x sigmoid(class)``; one global threshold treats a
toothpaste score of 0.4 like a can's, though the classes are not equally sure of themselves
(a can at 0.99 on a toy elephant). Chosen per class on held-out frames, a threshold says what a
score of that class means there:

- ``precision=P`` (default P = 0.9): the lowest score at which the detections of that class,
  from that score up, are at least P precise: the most recall that precision allows. A class
  that never reaches P gets its max-F1 threshold instead, and says so (``reached: false``);
  one with no true positive at all gets 1.0 (its boxes held back).
- ``f1``: the score of the highest F1 (precision and recall weighed alike).

A detection is a true positive when it overlaps an unmatched ground-truth box of its class by
ArIOU >= 0.5 (paper eq. 2), matched greedily by score as AP matches them
(:func:`mgbt.perception.matching.match_class`).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from mgbt.errors import MgbtError

__all__ = ["resolve_class_thresholds", "parse_rule", "choose_class_thresholds", "format_thresholds"]


def resolve_class_thresholds(
    spec: Mapping[str, float] | Sequence[float] | None, class_names: Sequence[str], default: float
) -> np.ndarray | None:
    """``detector.class_score_thresholds`` as ``(C,)`` float64 in ``class_names``' order (a
    class the map omits keeps ``default``); None when unset, so that decoding runs as before.

    Raises:
        MgbtError: a name not among the classes, or a list of another length (one line).
    """
    if spec is None:
        return None
    names = list(class_names)
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(names))
        if unknown:
            raise MgbtError(f"detector.class_score_thresholds: {unknown} not among the classes {names}")
        return np.array([float(spec.get(n, default)) for n in names], np.float64)
    vals = [float(v) for v in spec]
    if len(vals) != len(names):
        raise MgbtError(f"detector.class_score_thresholds: {len(vals)} values for {len(names)} classes (one each, in order)")
    return np.array(vals, np.float64)


def parse_rule(text: str) -> tuple[str, float | None]:
    """``f1`` | ``precision`` | ``precision=0.95`` -> ``(rule, target precision or None)``.

    Raises:
        MgbtError: anything else (one line).
    """
    t = text.strip().lower()
    if t == "f1":
        return "f1", None
    if t == "precision":
        return "precision", 0.9
    if t.startswith("precision="):
        try:
            p = float(t.split("=", 1)[1])
        except ValueError:
            p = -1.0
        if 0.0 < p <= 1.0:
            return "precision", p
    raise MgbtError(f"--choose-thresholds {text}: expected f1, precision or precision=P with 0 < P <= 1")


def _curve(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision and recall of "score >= t" at each distinct score t (decreasing): ``(t, P, R)``.
    Detections of equal score pass or fail together, so only the last of each run counts."""
    ctp = np.cumsum(tp)
    n = np.arange(1, len(tp) + 1)
    last = np.r_[scores[1:] != scores[:-1], True]
    return scores[last], (ctp / n)[last], (ctp / max(n_gt, 1))[last]


def choose_class_thresholds(
    dets,
    gts: Sequence[tuple[np.ndarray, np.ndarray]],
    class_names: Sequence[str],
    rule: str = "precision",
    target: float | None = 0.9,
    default: float = 0.3,
) -> dict:
    """Each class's threshold from detections scored down to a low threshold.

    Args:
        dets: per frame :class:`~mgbt.perception.detections.Detections` as planning decodes them
            (each candidate's best class), at a score threshold below any worth choosing.
        gts: per frame ``(boxes (N, 5), classes (N,))``, the same pixels as ``dets``.
        class_names: the classes, in order.
        rule: ``precision`` (the lowest score giving precision >= ``target``) or ``f1``.
        default: what a class without ground truth or detections keeps (the global threshold).

    Returns:
        ``{"rule", "target_precision", "thresholds": {name: t}, "per_class": {name: {threshold,
        precision, recall, f1, gt, reached, source}}}``; ``thresholds`` is what
        ``detector.class_score_thresholds`` takes.
    """
    from mgbt.geometry.iou import ariou

    from .matching import match_class

    gts = [(np.asarray(b, np.float64).reshape(-1, 5), np.asarray(c, np.int64).reshape(-1)) for b, c in gts]
    per: dict[str, dict] = {}
    for c, name in enumerate(class_names):
        scores, tp, n_gt, _ = match_class(dets, gts, c, ariou, 0.5)
        if n_gt == 0 or len(scores) == 0:
            # nothing to measure on: the global threshold, said as such
            per[name] = {"threshold": float(default), "gt": int(n_gt), "source": "no ground truth" if n_gt == 0 else "no detections"}
            continue
        t, p, r = _curve(scores, tp, n_gt)
        f1 = 2 * p * r / np.maximum(p + r, 1e-12)
        best_f1 = int(np.argmax(f1))  # ties: the highest threshold (curve is by decreasing score)
        i, reached = best_f1, None
        if rule == "precision":
            ok = np.flatnonzero(p >= float(target))
            reached = bool(ok.size)
            if ok.size:
                i = int(ok[-1])  # the lowest score that keeps precision >= target: most recall
        if float(f1[best_f1]) == 0.0 and not reached:
            # not one detection of the class is right here: it is held back (1.0), not let through
            per[name] = {"threshold": 1.0, "precision": 0.0, "recall": 0.0, "f1": 0.0, "gt": int(n_gt),
                         "source": "no true positive: held back"}
            if reached is not None:
                per[name]["reached"] = False
            continue
        per[name] = {
            "threshold": float(t[i]),
            "precision": float(p[i]),
            "recall": float(r[i]),
            "f1": float(f1[i]),
            "gt": int(n_gt),
            "source": rule if reached is not False else "f1 (precision never reached the target)",
        }
        if reached is not None:
            per[name]["reached"] = reached
    return {
        "rule": rule,
        "target_precision": target if rule == "precision" else None,
        "thresholds": {n: round(v["threshold"], 4) for n, v in per.items()},
        "per_class": per,
    }


def format_thresholds(chosen: dict) -> str:
    """What ``mgbt eval`` prints: a line per class and the ``--set`` that applies them."""
    rule = chosen["rule"] if chosen["rule"] == "f1" else f"precision >= {chosen['target_precision']}"
    lines = [f"class score thresholds chosen ({rule}, ArIOU 0.5):"]
    for name, v in chosen["per_class"].items():
        if "precision" in v:
            lines.append(
                f"  {name}: {v['threshold']:.3f} (precision {v['precision']:.3f}, recall {v['recall']:.3f}, "
                f"F1 {v['f1']:.3f}, {v['gt']} boxes; {v['source']})"
            )
        else:
            lines.append(f"  {name}: {v['threshold']:.3f} (the global threshold: {v['source']})")
    body = ", ".join(f"{n}: {t}" for n, t in chosen["thresholds"].items())
    lines.append(f"  --set 'detector.class_score_thresholds={{{body}}}'")
    return "\n".join(lines)
