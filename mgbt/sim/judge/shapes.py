"""The ground truth's shapes (2.5D prisms in the table frame) and the gripper's volumes.

A solid is a convex polygon in the table plane times a height interval (a vertical prism);
see :mod:`mgbt.sim.judge` for how boxes and lying cylinders become prisms, and how the
fingers, the closing region and the palm are placed (:func:`grasp_volumes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np

from mgbt.geometry.gripper_frame import gripper_frame
from mgbt.geometry.polygon import convex_hull, rectangle, sat_penetration
from mgbt.sim.judge.params import GripperModel, JudgeMargins

__all__ = ["Prism", "Solid", "TowelShape", "grasp_volumes"]


@dataclass(frozen=True, eq=False)
class Prism:
    """A vertical prism in the table frame: convex polygon (k, 2) × heights [zlo, zhi]."""

    poly: np.ndarray
    zlo: float
    zhi: float

    def to_dict(self) -> dict:
        return {"poly": np.round(self.poly, 6).tolist(), "zlo": round(self.zlo, 6), "zhi": round(self.zhi, 6)}


def _box_prism(center: np.ndarray, axes: np.ndarray, extents: Sequence[float]) -> Prism:
    """A 3D box (table frame; ``axes`` columns, full ``extents``) bounded by a vertical prism."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners = np.asarray(center, dtype=np.float64) + (signs * (0.5 * np.asarray(extents, dtype=np.float64))) @ axes.T
    return Prism(convex_hull(corners[:, :2]), float(corners[:, 2].min()), float(corners[:, 2].max()))


@dataclass(frozen=True, eq=False)
class Solid:
    """One rigid object of the ground truth, in the table frame.

    Attributes:
        id: the scene's object id (instance id).
        cls: class name.
        shape: ``box`` | ``cylinder``.
        center: (3,) table frame.
        axes: (3, 3) columns: length, width, height axes (table frame).
        size: (3,) full extents.
        hidden: a towel lies over it (``covered``, ``under_towel`` or a towel's ``covers``).
        in_view: the scene says the camera sees it (objects off the image are not searched).
    """

    id: int
    cls: str
    shape: str
    center: np.ndarray
    axes: np.ndarray
    size: np.ndarray
    hidden: bool = False
    in_view: bool = True

    @property
    def upright(self) -> bool:
        return abs(float(self.axes[2, 2])) > 0.999

    @property
    def lying_cylinder(self) -> bool:
        return self.shape == "cylinder" and abs(float(self.axes[2, 0])) < 1e-3

    @property
    def zlo(self) -> float:
        return self.prism().zlo

    @property
    def top(self) -> float:
        return self.prism().zhi

    def prism(self) -> Prism:
        """The whole solid as a prism (exact for upright boxes and lying cylinders)."""
        return self._prism

    def footprint(self) -> np.ndarray:
        return self._prism.poly

    @cached_property
    def _prism(self) -> Prism:
        if self.lying_cylinder:
            r = 0.5 * float(self.size[1])
            return Prism(
                rectangle(self.center, self.axes[:2, 0], 0.5 * float(self.size[0]), r),
                float(self.center[2]) - r,
                float(self.center[2]) + r,
            )
        return _box_prism(self.center, self.axes, self.size)

    def slab(self, zlo: float, zhi: float, tol: float = 0.0) -> np.ndarray | None:
        """The footprint of the part of the solid between heights ``zlo`` and ``zhi``.

        ``None`` when the solid's height interval overlaps ``[zlo, zhi]`` by ``tol`` or less.
        A lying cylinder's slab is its axis' length times the chord of its circle at the
        slab height nearest the axis.
        """
        whole = self.prism()
        if min(whole.zhi, zhi) - max(whole.zlo, zlo) <= tol:
            return None
        if not self.lying_cylinder:
            return whole.poly
        r = 0.5 * float(self.size[1])
        zc = float(self.center[2])
        dz = 0.0 if zlo <= zc <= zhi else min(abs(zlo - zc), abs(zhi - zc))
        half = math.sqrt(max(r * r - dz * dz, 0.0))
        return rectangle(self.center, self.axes[:2, 0], 0.5 * float(self.size[0]), half)

    def meets(self, prism: Prism, margins: JudgeMargins) -> float | None:
        """Penetration depth of ``prism`` into this solid, or None when they do not meet."""
        fp = self.slab(prism.zlo, prism.zhi, margins.height_tol_m)
        if fp is None:
            return None
        pen = sat_penetration(fp, prism.poly)
        return pen if pen > margins.contact_tol_m else None


@dataclass(frozen=True, eq=False)
class TowelShape:
    """A towel of the ground truth: its flat rectangle (table frame) and what it covers."""

    id: int
    poly: np.ndarray  # (4, 2)
    covers: tuple[int, ...] = ()


def grasp_volumes(
    position: np.ndarray,
    closing_axis: np.ndarray,
    approach_axis: np.ndarray,
    opening: float,
    gripper: GripperModel,
    palm_height: float = 0.30,
) -> dict[str, Prism]:
    """The gripper's volumes for a grasp, table frame (see the module docstring).

    Args:
        position: (3,) the point between the fingertips.
        closing_axis: (3,) the direction the fingers close along.
        approach_axis: (3,) from the gripper toward the table.
        opening: distance between the fingers' inner faces.
        gripper: thickness, width, depth of the fingers; the body's width and depth.
        palm_height: the body's height above the fingers (the judge's column: body and wrist).

    Returns:
        ``{"left", "right", "between", "palm"}`` -> :class:`Prism`.
    """
    axes = gripper_frame(closing_axis, approach_axis)  # x closing, y = z x x, z approach (toward the table)
    x, up = axes[:, 0], -axes[:, 2]
    p = np.asarray(position, dtype=np.float64).reshape(3)
    t, w, d = gripper.finger_thickness_m, gripper.finger_width_m, gripper.finger_depth_m
    o = float(opening)
    off = 0.5 * o + 0.5 * t
    mid = p + 0.5 * d * up  # the fingers reach from the fingertips back against the approach
    return {
        "left": _box_prism(mid - off * x, axes, (t, w, d)),
        "right": _box_prism(mid + off * x, axes, (t, w, d)),
        "between": _box_prism(mid, axes, (max(o, 0.0), w, d)),
        # the hand's body: its own size whatever the opening (the planner's V(P), the referee's)
        "palm": _box_prism(p + (d + 0.5 * palm_height) * up, axes, (gripper.body_width_m, gripper.body_depth_m, palm_height)),
    }
