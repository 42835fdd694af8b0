"""The detector interface, and the ground-truth detector.

Every detector returns a :class:`~mgbt.detections.Detections` (the record lives in
:mod:`mgbt.detections`, where grasping reads it too; it is importable from here as well).
``labels`` reads a synthetic frame's ``gt_rboxes`` / ``gt_classes`` (score 1.0): the
planner can be tested and benchmarked apart from the learned detector, which returns
the same :class:`Detections`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from mgbt.detections import Detections
from mgbt.errors import FrameError

__all__ = ["Detections", "Detector", "LabelsDetector"]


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
