"""The grasp record (:class:`Grasp`: the pose, the opening, the frame a robot executes) and the
rounding every record's JSON uses (:func:`rounded`: 6 decimals, ``-0.0`` folded to ``0.0``, so
that the same input and config give the same plan byte for byte).

Conventions (docs/conventions.md): camera frame (OpenCV), metres, degrees; ``approach_axis``
from the gripper toward the table, ``closing_axis`` in the table plane with ``yaw_deg`` in
[0, 180), ``quaternion_xyzw`` x = closing, z = approach, y = z x x, scalar part >= 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mgbt.geometry.gripper_frame import gripper_axes, quaternion_xyzw

__all__ = ["NDIGITS", "rounded", "Grasp", "make_grasp"]


NDIGITS = 6


def rounded(x: Any, ndigits: int = NDIGITS) -> Any:
    """Plain-JSON copy of ``x``: arrays -> nested lists, floats rounded, ``-0.0`` -> ``0.0``.

    Non-finite floats become None (JSON has no NaN).
    """
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "iub":
            return x.tolist()
        return [rounded(v, ndigits) for v in x.tolist()] if x.ndim else rounded(float(x), ndigits)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if not math.isfinite(f):
            return None
        return round(f, ndigits) + 0.0
    if isinstance(x, (list, tuple)):
        return [rounded(v, ndigits) for v in x]
    if isinstance(x, dict):
        return {str(k): rounded(v, ndigits) for k, v in x.items()}
    if x is None or isinstance(x, str):
        return x
    if hasattr(x, "to_json"):
        return x.to_json()
    raise TypeError(f"rounded: cannot convert {type(x).__name__}")


@dataclass(frozen=True, eq=False)
class Grasp:
    """A parallel-jaw grasp (the plan's ``grasp``, docs/formats.md#grasp-and-grasp_base).

    Attributes:
        position: (3,) point between the fingertips at grasp depth.
        closing_axis: (3,) unit, in the table plane, canonical sign (see module doc).
        approach_axis: (3,) unit, from the gripper toward the table (= -table normal).
        opening: finger opening, metres.
        yaw_deg: closing-axis angle in the table plane from the basis u axis, [0, 180).
        quaternion_xyzw: (4,) gripper orientation (x closing, z approach).
        kind: ``"rigid"`` or ``"towel"``.
        press_m: towel pinches: how far below ``position`` the hand may press on, force-guarded,
            where its pads do not press cloth yet (None: the executor's own limit).
        lift_axis: (3,) unit, towel pinches: the direction the hand lifts in, away from the
            table (None: straight up, ``-approach_axis``).
        closing_speed_mps: towel pinches: each finger closes at this speed (None: the hand's).
    """

    position: np.ndarray
    closing_axis: np.ndarray
    approach_axis: np.ndarray
    opening: float
    yaw_deg: float
    quaternion_xyzw: np.ndarray
    kind: str = "rigid"
    press_m: float | None = None
    lift_axis: np.ndarray | None = None
    closing_speed_mps: float | None = None

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) gripper frame, columns x (closing), y, z (approach)."""
        return gripper_axes(self.closing_axis, self.approach_axis)

    def to_json(self) -> dict:
        out = {
            "position": rounded(self.position),
            "closing_axis": rounded(self.closing_axis),
            "approach_axis": rounded(self.approach_axis),
            "yaw_deg": rounded(self.yaw_deg),
            "quaternion_xyzw": rounded(self.quaternion_xyzw),
            "opening": rounded(self.opening),
        }
        # a towel pinch's descent and lift; absent where not planned (a rigid grasp's plan is as before)
        if self.press_m is not None:
            out["press_m"] = rounded(self.press_m)
        if self.lift_axis is not None:
            out["lift_axis"] = rounded(self.lift_axis)
        if self.closing_speed_mps is not None:
            out["closing_speed_mps"] = rounded(self.closing_speed_mps)
        return out


def make_grasp(
    position: np.ndarray,
    closing_axis: np.ndarray,
    basis: np.ndarray,
    opening: float,
    kind: str = "rigid",
) -> Grasp:
    """Build a :class:`Grasp` with canonical closing sign, yaw and quaternion.

    Args:
        position: (3,) camera frame.
        closing_axis: (3,) any vector; its in-plane part is used.
        basis: (3, 3) table basis, rows u, v, n (n toward the camera).
        opening: metres.
    """
    basis = np.asarray(basis, dtype=np.float64)
    c = np.asarray(closing_axis, dtype=np.float64)
    cu, cv = float(c @ basis[0]), float(c @ basis[1])
    yaw = math.degrees(math.atan2(cv, cu)) % 180.0
    if yaw >= 180.0 - 1e-9:
        yaw = 0.0
    r = math.radians(yaw)
    x = math.cos(r) * basis[0] + math.sin(r) * basis[1]
    x /= np.linalg.norm(x)
    z = -basis[2] / np.linalg.norm(basis[2])
    rot = gripper_axes(x, z)
    return Grasp(
        position=np.asarray(position, dtype=np.float64).reshape(3),
        closing_axis=x,
        approach_axis=z,
        opening=float(opening),
        yaw_deg=float(yaw),
        quaternion_xyzw=quaternion_xyzw(rot),
        kind=kind,
    )
