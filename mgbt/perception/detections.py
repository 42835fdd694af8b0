"""The detector interface: what every detector returns, and the ground-truth detector.

``labels`` reads a synthetic frame's ``gt_rboxes`` / ``gt_classes`` (score 1.0): the
planner can be tested and benchmarked apart from the learned detector, which returns
the same :class:`Detections`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mgbt.errors import FrameError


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


class Detector(Protocol):
    """Anything that turns a frame into detections."""

    name: str

    def detect(self, frame) -> Detections:  # frame: mgbt.frame.Frame
        ...


class LabelsDetector:
    """Ground truth as detections: ``gt_rboxes`` and ``gt_classes`` of a synthetic frame."""

    name = "labels"

    def __init__(self, num_classes: int) -> None:
        self.num_classes = num_classes

    def detect(self, frame) -> Detections:
        if frame.gt_rboxes is None or frame.gt_classes is None:
            raise FrameError(f"{frame.path}: gt_rboxes: missing; --detector labels needs a frame with ground truth")
        classes = np.asarray(frame.gt_classes, dtype=np.int64)
        bad = (classes < 0) | (classes >= self.num_classes)
        if bad.any():
            raise FrameError(
                f"{frame.path}: gt_classes: class {int(classes[bad][0])} is not in the config's {self.num_classes} classes"
            )
        return Detections(frame.gt_rboxes, classes, np.ones(len(classes)))
