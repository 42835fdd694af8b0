"""The scene's ground truth in the table frame (:class:`GroundTruth`), from the one scene reader.

:func:`mgbt.sim.scene_format.read_scene` checks the ``mgbt.scene/v1`` dict; here its objects
and towels become :class:`~mgbt.sim.judge.shapes.Solid` and
:class:`~mgbt.sim.judge.shapes.TowelShape` in the table frame (z up along the table normal,
the table top at z = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mgbt.geometry.polygon import rectangle
from mgbt.sim.judge.shapes import Solid, TowelShape
from mgbt.sim.scene_format import SceneFormatError, missing, read_scene

__all__ = ["GroundTruth", "SceneFormatError"]

_EPS = 1e-12


def unit(v: Any) -> np.ndarray:
    """(3,) ``v`` made unit; ValueError for a zero or non-finite vector."""
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < _EPS:
        raise ValueError("zero-length or non-finite axis")
    return v / n


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The scene in the table frame: ``x_table = R @ x_camera + t``."""

    R: np.ndarray
    t: np.ndarray
    objects: tuple[Solid, ...]
    towels: tuple[TowelShape, ...]
    kind: str = ""
    _cache: dict = field(default_factory=dict, repr=False)  # search results, per gripper/family/margins

    # ---- frames ----------------------------------------------------------------------
    def point(self, p_cam: Any) -> np.ndarray:
        return self.R @ np.asarray(p_cam, dtype=np.float64).reshape(3) + self.t

    def direction(self, v_cam: Any) -> np.ndarray:
        return self.R @ np.asarray(v_cam, dtype=np.float64).reshape(3)

    def object(self, oid: int) -> Solid | None:
        for o in self.objects:
            if o.id == oid:
                return o
        return None

    # ---- parsing ---------------------------------------------------------------------
    @classmethod
    def from_scene(cls, scene: Mapping[str, Any], frame: str | None = None) -> "GroundTruth":
        """Read a ``mgbt.scene/v1`` dict (camera frame unless ``scene["frame"] == "base"``)
        with :func:`~mgbt.sim.scene_format.read_scene`; the judge needs each object's and
        towel's ``center`` (``rotation`` defaults to the identity).

        The table frame is the base frame of ``camera.T_base_camera`` when that frame's
        z = 0 is the table plane ``table`` (``normal``, ``offset``: the plane
        ``normal · x + offset = 0`` or ``normal · x = offset``, whichever lies in front of
        the camera), else a frame built on that plane; without ``table``, the base frame. A scene in the base frame (``frame="base"``) is used as it is, and
        the plan is moved there with ``T_base_camera``.
        """
        rec = read_scene(scene)
        frame = frame or rec.frame
        T = rec.T_base_camera if rec.T_base_camera is not None else np.eye(4)
        R_tc, t_tc = T[:3, :3], T[:3, 3]  # camera -> base
        if frame == "base":
            R_to, t_to = np.eye(3), np.zeros(3)  # scene (base = table) -> table
        else:
            if rec.table_normal is not None:
                try:
                    R_p, t_p = _table_frame_from_plane(rec.table_normal, rec.table_offset, T)
                except ValueError as exc:
                    raise SceneFormatError(f"table: normal: {exc}") from None
                # keep the base frame when it is a table frame (z up, z = 0 on the table)
                if not (float(R_p[2] @ R_tc[2]) > 1 - 1e-6 and abs(float(t_p[2] - t_tc[2])) < 1e-4):
                    R_tc, t_tc = R_p, t_p
            R_to, t_to = R_tc, t_tc
        towels = []
        covered_by: dict[int, int] = {}
        for tw in rec.towels:
            if tw.center is None:
                raise missing(f"towels[{tw.index}]: ", "center")
            rot = np.eye(3) if tw.rotation is None else tw.rotation
            c = R_to @ tw.center + t_to
            u = (R_to @ rot[:, 0])[:2]
            for k in tw.covers:
                covered_by.setdefault(k, tw.id)
            towels.append(TowelShape(tw.id, rectangle(c, u, 0.5 * float(tw.size[0]), 0.5 * float(tw.size[1])), tw.covers))
        objects = []
        for ob in rec.objects:
            if ob.center is None:
                raise missing(f"objects[{ob.index}]: ", "center")
            rot = np.eye(3) if ob.rotation is None else ob.rotation
            objects.append(
                Solid(
                    id=ob.id,
                    cls=ob.cls,
                    shape=ob.shape,
                    center=R_to @ ob.center + t_to,
                    axes=R_to @ rot,
                    size=ob.size,
                    hidden=ob.hidden or ob.id in covered_by,
                    in_view=ob.in_view,
                )
            )
        objects.extend(_distractor_solids(rec.distractors, None if frame == "base" else T, R_to, t_to))
        return cls(R=R_tc, t=t_tc, objects=tuple(objects), towels=tuple(towels), kind=rec.kind)


#: Ground-truth ids of distractors (``mgbt synth --distractors``), as their instance ids.
DISTRACTOR_ID0 = 2000


def _distractor_solids(distractors, T_base_camera: np.ndarray | None, R_to: np.ndarray, t_to: np.ndarray) -> list[Solid]:
    """The scene's distractors (objects of none of the classes, recorded in the base frame)
    as solids of class ``distractor:<kind>``: their bounding boxes (a bowl, a mug, a toy: a
    box around it; the judge is coarse there), obstacles and grasp targets as any object.
    ``T_base_camera`` moves them into the scene's camera frame first; None: the scene is in
    the base frame."""
    R_bc, t_bc = (np.eye(3), np.zeros(3)) if T_base_camera is None else (T_base_camera[:3, :3], T_base_camera[:3, 3])
    out = []
    for d, dis in enumerate(distractors):
        c, s = math.cos(dis.yaw), math.sin(dis.yaw)
        rot_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        centre_base = np.asarray(dis.center, dtype=np.float64) + np.array([0.0, 0.0, 0.5 * float(dis.size[2])])
        centre_cam = R_bc.T @ (centre_base - t_bc)  # the scene's distractors are in the base frame
        out.append(Solid(
            id=DISTRACTOR_ID0 + d, cls=f"distractor:{dis.kind}", shape="box",
            center=R_to @ centre_cam + t_to, axes=R_to @ (R_bc.T @ rot_base), size=np.asarray(dis.size, dtype=np.float64),
        ))
    return out


def _table_frame_from_plane(normal: Any, offset: float, T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera -> table frame from a plane in camera coordinates; x along the base x if known."""
    n = unit(normal)
    # the plane is {x : n.x = s}; of s = offset and s = -offset keep the one in front of the camera
    s = -offset if (-offset * n)[2] > 0 else offset
    up = -n if s > 0 else n  # toward the camera (origin): n.0 - s has the sign of -s
    p0 = s * n
    bx = T_base_camera[:3, :3].T @ np.array([1.0, 0.0, 0.0])  # base x in camera coordinates
    x = bx - (bx @ up) * up
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x = unit(x)
    y = np.cross(up, x)
    R = np.stack([x, y, up], axis=0)  # rows: table axes in camera coordinates
    return R, -R @ p0
