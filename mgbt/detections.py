"""The detections record: what every detector returns and the planner reads.

Plain numpy beside the frame and the plan records, so that perception (which makes it) and
grasping (which reads it) see it without importing each other (geometry -> perception /
grasping -> executive). :mod:`mgbt.perception.detections` holds the detector interface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Detections"]


@dataclass(frozen=True)
class Detections:
    """Rotated boxes in pixels (docs/conventions.md#rotated-boxes), class indices into the config's classes, scores.

    Attributes:
        rboxes: (N, 5) float64 ``(cx, cy, length, width, angle_deg)``.
        classes: (N,) int64.
        scores: (N,) float64 in [0, 1].
    """

    rboxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    classes: np.ndarray = field(default_factory=lambda: np.zeros((0,), np.int64))
    scores: np.ndarray = field(default_factory=lambda: np.zeros((0,)))

    def __post_init__(self) -> None:
        r = np.asarray(self.rboxes, dtype=np.float64).reshape(-1, 5)
        c = np.asarray(self.classes, dtype=np.int64).reshape(-1)
        s = np.asarray(self.scores, dtype=np.float64).reshape(-1)
        if not (len(r) == len(c) == len(s)):
            raise ValueError(f"Detections: {len(r)} boxes, {len(c)} classes, {len(s)} scores")
        object.__setattr__(self, "rboxes", r)
        object.__setattr__(self, "classes", c)
        object.__setattr__(self, "scores", s)

    def __len__(self) -> int:
        return len(self.rboxes)

    def subset(self, index: np.ndarray) -> "Detections":
        return Detections(self.rboxes[index], self.classes[index], self.scores[index])

    def by_score(self) -> np.ndarray:
        """Indices, highest score first; ties by index (deterministic)."""
        return np.lexsort((np.arange(len(self)), -self.scores))
