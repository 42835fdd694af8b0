"""The frame record: one validated RGB-D view of the table (schema ``mgbt.frame/v1``).

The keys of the frame table (docs/formats.md#frame) and :class:`Frame`, whose arrays have one
canonical dtype each and are read-only. Reading, checking and writing frames is
:mod:`mgbt.frame.npz` and :mod:`mgbt.frame.validate`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FRAME_SCHEMA", "IMAGE_KEYS", "KNOWN_KEYS", "Frame"]

FRAME_SCHEMA = "mgbt.frame/v1"

#: Keys of the frame table (docs/formats.md#frame). Anything else is ignored with a warning.
KNOWN_KEYS: tuple[str, ...] = (
    "depth",
    "K",
    "rgb",
    "depth_scale",
    "T_base_camera",
    "gt_rboxes",
    "gt_classes",
    "instance_ids",
    "scene",
    "mask",
)
IMAGE_KEYS = ("depth", "rgb", "instance_ids", "mask")


@dataclass(frozen=True, eq=False)
class Frame:
    """One validated RGB-D frame. All arrays are read-only; copy before editing.

    Attributes:
        path: the file it came from (or the ``source`` given to :func:`validate_arrays`).
        depth: ``(H, W) float32`` metres, NaN where there is no reading.
        K: ``(3, 3) float64`` intrinsics of the camera ``depth`` is aligned to.
        rgb: ``(H, W, 3) uint8`` RGB order, or None.
        T_base_camera: ``(4, 4) float64`` camera pose in the robot base frame, or None.
        gt_rboxes: ``(N, 5) float32`` ground-truth rotated boxes ``(cx, cy, l, w, angle)``, or None.
        gt_classes: ``(N,) int64`` class indices, or None.
        instance_ids: ``(H, W) int32`` per-pixel instance id (-1 table), or None.
        scene: the parsed scene JSON object, or None.
        mask: ``(H, W) bool`` the workspace (True: the robot may act there), or None.
        warnings: one line per thing that was ignored (unknown keys) or looks off (a principal point outside the image).
    """

    path: Path
    depth: np.ndarray
    K: np.ndarray
    rgb: np.ndarray | None = None
    T_base_camera: np.ndarray | None = None
    gt_rboxes: np.ndarray | None = None
    gt_classes: np.ndarray | None = None
    instance_ids: np.ndarray | None = None
    scene: dict | None = None
    mask: np.ndarray | None = None
    warnings: tuple[str, ...] = ()
    #: Values derived from the (read-only) arrays, computed once by whoever needs them first
    #: (:func:`mgbt.frame.derived.frame_table_plane`): the detector's input and the planning
    #: scene share one table plane this way. Not part of the record: never saved or compared.
    derived: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    @property
    def name(self) -> str:
        """The file name (no directory), as written into plans."""
        return self.path.name

    @property
    def valid_mask(self) -> np.ndarray:
        """``(H, W) bool``: True where the depth has a reading."""
        return np.isfinite(self.depth)

    def arrays(self) -> dict[str, Any]:
        """The frame as keyword arguments of :func:`save_frame` (absent keys left out)."""
        out: dict[str, Any] = {"depth": self.depth, "K": self.K}
        for key in ("rgb", "T_base_camera", "gt_rboxes", "gt_classes", "instance_ids", "scene"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out

