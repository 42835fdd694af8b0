"""Pick the detector the config names (``detector.kind``).

``labels`` (the default until weights ship) reads a synthetic frame's ground truth;
``yolo`` is the learned rotated-box detector, imported only when asked for (it pulls in
torch), so that planning from labels never pays for it.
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
        MgbtError: unknown kind, or the yolo detector is not available.
    """
    kind = cfg.detector.kind
    if kind == "labels":
        return LabelsDetector(num_classes=len(cfg.classes))
    if kind == "yolo":
        try:
            from mgbt.perception.detector import YoloDetector
        except ModuleNotFoundError as exc:
            if exc.name is not None and exc.name.startswith("mgbt"):
                raise MgbtError("the yolo detector is not built yet; use --detector labels") from None
            raise MgbtError(f"the yolo detector needs {exc.name}, which is not installed") from None
        except ImportError:
            raise MgbtError("the yolo detector is not built yet; use --detector labels") from None
        return YoloDetector.from_config(cfg)
    raise MgbtError(f"detector.kind: unknown detector {kind!r} (known: {', '.join(KINDS)})")
