"""Pick the detector the config names (``detector.kind``).

``yolo`` (the default) is the learned rotated-box detector with the weights shipped in
``mgbt/resources/weights/``, imported only when asked for (it pulls in torch), so that
planning from labels never pays for it; ``labels`` reads a synthetic frame's ground-truth
boxes (the planner measured apart from perception).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mgbt.errors import MgbtError
from mgbt.perception.detections import Detector, LabelsDetector

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

KINDS = ("labels", "yolo")


def make_detector(cfg: "Config") -> Detector:
    """The detector of ``cfg.detector.kind``.

    Raises:
        MgbtError: unknown kind, or a package the yolo detector needs (torch) is missing.
    """
    kind = cfg.detector.kind
    if kind == "labels":
        return LabelsDetector(num_classes=len(cfg.classes))
    if kind == "yolo":
        try:
            from mgbt.perception.detector import YoloDetector
        except ModuleNotFoundError as exc:
            if exc.name is None or exc.name.startswith("mgbt"):
                raise  # our own module missing is a broken install, not the user's input
            raise MgbtError(
                f"the yolo detector needs {exc.name}, which is not installed (see README: set-up); "
                "or plan from ground truth with --detector labels"
            ) from None
        return YoloDetector.from_config(cfg)
    raise MgbtError(f"detector.kind: unknown detector {kind!r} (known: {', '.join(KINDS)})")
