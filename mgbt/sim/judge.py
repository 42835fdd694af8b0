"""The grasp-outcome judge: did a plan succeed on the ground truth of a synthetic scene?

Pure geometry on the **ground-truth shapes** of the frame's ``scene`` JSON (object boxes and
cylinders, towel rectangles), independent of the planner's code paths: nothing here imports
``mgbt.grasping`` or ``mgbt.executive``, and no point cloud is looked at. The finger volumes,
the polygon tests and the grasp search are this module's own.

Frames
------
Everything is judged in the **table frame**: z up along the table normal, the table top at
z = 0, metres. The scene gives the table plane (``table.normal``, ``table.offset``, camera
frame) or the camera pose ``camera.T_base_camera`` of a base frame whose z = 0 is the table;
the plan's grasp (camera frame, docs/formats.md#plan) and the objects are moved into the table frame.

Shapes (2.5D)
-------------
A solid is a convex polygon in the table plane times a height interval (a vertical prism).
Upright boxes are exact prisms. A cylinder lying on its side is exact too: for a height slab
``[z0, z1]`` its footprint is the rectangle of its axis' length and the chord width of the
circle at the slab height nearest the axis (full diameter when the slab spans the axis).
Anything tilted is bounded by the convex hull of its box corners (conservative).
Two prisms meet when their height intervals overlap by more than ``height_tol_m`` and their
polygons overlap by more than ``contact_tol_m`` (the separating-axis penetration depth: the
least overlap of the two projections over every edge normal of both polygons).

Finger volumes (:func:`grasp_volumes`)
--------------------------------------
From the plan's ``position`` p (the point between the fingertips), ``closing_axis``,
``approach_axis`` a and ``opening`` o, and the gripper of the config (thickness t, width w,
depth d). The gripper frame is the plan's (:func:`mgbt.geometry.gripper_frame.gripper_frame`,
docs/conventions.md#gripper-frame): x the closing axis made orthogonal to a, z = a (toward
the table), y = z × x. Then, as 3D boxes made into prisms (hull of the corners in the table
plane, the corners' height range):

* **left / right finger**: centre p ∓ (o/2 + t/2) x - (d/2) z, extents (t, w, d) along
  (x, y, z): the fingers, from the fingertips up to the palm;
* **closing region**: centre p - (d/2) z, extents (o, w, d): what the closing fingers sweep;
* **palm**: centre p - (d + H/2) z, extents (o + 2t, w, H), H = ``palm_height_m``: the
  gripper body above the fingers.

Rules (first failing rule in this order names the outcome; every failing rule is recorded)
----------------------------------------------------------------------------------------------
``grasp_rigid`` succeeds when none of these holds:

1. ``over_limit``   the opening exceeds ``gripper.max_opening_m`` (+ ``opening_tol_m``);
2. ``miss``         no object lies under the grasp point (its footprint, grown by
   ``target_tol_m``, contains p's xy, and the fingertips are below its top by more than
   ``height_tol_m``): the fingers close on air. That object is the *target*;
3. ``under_towel``  a towel lies over the target (the scene's ``under_towel`` or a towel's
   ``covers``): the grasp brings cloth along;
4. ``too_narrow``   the opening does not exceed the target's extent across the closing axis
   (its footprint at the fingers' heights projected on x) by ``width_clearance_m``;
5. ``collision``    a finger or the palm meets an object (visible or covered, the target
   included: a finger landing on it), or the fingertips are more than ``table_tol_m``
   below the table: the grasp fails on the way down;
6. ``multi_object`` another object meets the closing region: the fingers came down clear
   and close on more than one object. (A neighbour that a finger lands on usually also
   pokes into the closing region; that grasp is a ``collision`` first, and the record
   lists both.)

``grasp_towel`` succeeds when none of these holds:

1. ``hit_covered``  a finger or the closing region comes within ``towel_margin_m`` (in the
   table plane, whatever the heights: the cloth is pressed down onto what lies beneath) of
   an object hidden by a towel (``covered`` or ``under_towel`` or in a towel's ``covers``);
2. ``hit_visible``  the same for an object no towel lies over;
3. ``not_on_towel`` the grasp point is not on a towel (inside its rectangle by at least
   ``towel_edge_m``). The flat rectangle is the towel's shape here: a folded-back corner
   (``folded``) and the few millimetres of edge waviness are not modelled.

``push`` succeeds when neither holds:

1. ``needless_push`` the judge's own search (:func:`feasible_rigid_grasps`) finds a rigid
   grasp that succeeds by the rules above, or every rigid object on the table lies (partly)
   under a towel, or there is none (nothing to push that is free of cloth: a towel grasp or
   ``none`` was due);
2. ``push_miss``    the push does not end on a rigid object (its footprint grown by
   ``push_tol_m``).

(Issue 7 asks only for the first half of rule 1; the second half and ``push_miss`` go
beyond it: a push of an object that lies partly under a towel drags the cloth, and the
towel itself was there to grasp.)

``none`` succeeds when neither holds:

1. ``missed_grasp`` the search finds a feasible rigid grasp, or a towel has a free patch
   (:func:`towel_graspable`);
2. ``missed_push``  nothing is graspable but an uncovered rigid object lies on the table:
   the paper's policy pushes it (this rule goes beyond issue 7's wording, which accepts
   ``none`` whenever nothing is graspable; it has its own name so that a reader can
   discount it).

A plan with an unknown action or a malformed grasp / push is ``bad_plan``.

The search (:func:`feasible_rigid_grasps`) is the paper's grasp family on the true shapes:
every uncovered object, closing across it (opening 1.5 × width, the grasp point at the
centre and shifted by ``offsets`` (0, ±0.3) × length along the main axis) or along it
(opening 1.2 × length, shifted by ``offsets`` × width across), approaching along the table
normal, the fingertips half the height below the top (at most the finger depth, at least
5 mm above the table). An opening of the family beyond the gripper's limit is clamped to
the limit (``GraspFamily.clamp_opening``, always on): the search asks whether the object
*can* be grasped, and a 60 mm can fits an 85 mm gripper even though 1.5 × 60 mm does not.

The judge's parameters are its own and fixed (:class:`GraspFamily`, :class:`JudgeMargins`):
none of them is read from the planner's configuration, so that changing the planner's
tuning (``--set rigid.opening_factor=2``, ``rigid.clamp_opening=false``) changes the plans
and never the referee. Only the gripper's physical size and opening limit
(:class:`GripperModel`, from ``gripper.*``) come from the config: the hand the plans are
for is the hand they are judged with.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from mgbt.geometry.gripper_frame import gripper_frame

__all__ = [
    "RIGID_FAILURES",
    "TOWEL_FAILURES",
    "PUSH_FAILURES",
    "NONE_FAILURES",
    "FAILURE_NAMES",
    "JudgeMargins",
    "GripperModel",
    "GraspFamily",
    "Prism",
    "Solid",
    "TowelShape",
    "GroundTruth",
    "SceneFormatError",
    "Outcome",
    "grasp_volumes",
    "judge_plan",
    "judge_rigid",
    "judge_towel",
    "feasible_rigid_grasps",
    "towel_graspable",
    "sat_penetration",
    "polygon_distance",
]

RIGID_FAILURES = ("over_limit", "miss", "under_towel", "too_narrow", "collision", "multi_object")
TOWEL_FAILURES = ("hit_covered", "hit_visible", "not_on_towel")
PUSH_FAILURES = ("needless_push", "push_miss")
NONE_FAILURES = ("missed_grasp", "missed_push")
FAILURE_NAMES = RIGID_FAILURES + TOWEL_FAILURES + PUSH_FAILURES + NONE_FAILURES + ("bad_plan",)

_EPS = 1e-12


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class JudgeMargins:
    """Tolerances of the rules (metres). The defaults are what the benchmark uses."""

    contact_tol_m: float = 0.001  # polygons overlapping by less than this only touch
    height_tol_m: float = 0.001  # height intervals overlapping by less than this only touch
    width_clearance_m: float = 0.002  # the opening must exceed the target's extent by this
    opening_tol_m: float = 1e-4  # over_limit only beyond max_opening + this
    target_tol_m: float = 0.0  # the grasp point may lie this far outside the target's footprint
    table_tol_m: float = 0.002  # rigid grasps: fingertips may reach this far below the table
    palm_height_m: float = 0.30  # the gripper body above the fingers
    towel_margin_m: float = 0.010  # towel grasps keep this far from every rigid object
    towel_edge_m: float = 0.0  # the towel grasp point lies this far inside the towel
    push_tol_m: float = 0.010  # a push ends on an object's footprint grown by this
    towel_search_step_m: float = 0.01  # grid of the free-towel-patch search


@dataclass(frozen=True)
class GripperModel:
    """The two-finger gripper (config section ``gripper``)."""

    max_opening_m: float = 0.085
    finger_thickness_m: float = 0.010
    finger_width_m: float = 0.022
    finger_depth_m: float = 0.040

    @classmethod
    def from_config(cls, cfg: Any) -> "GripperModel":
        g = cfg.gripper
        return cls(
            max_opening_m=float(g.max_opening_m),
            finger_thickness_m=float(g.finger_thickness_m),
            finger_width_m=float(g.finger_width_m),
            finger_depth_m=float(g.finger_depth_m),
        )


@dataclass(frozen=True)
class GraspFamily:
    """The grasps the judge's own search tries: the paper's family on true shapes, with the
    paper's numbers fixed here (1.5 w, rotated 1.2 h, samples at 0 and +-0.3 h, half the
    height deep, an 85 mm opening clamped to the limit). The referee never reads the
    planner's tuning (``rigid.*``, ``towel.*``): ``--set rigid.opening_factor=...`` moves the
    planner, not the bar it is judged against. Only the gripper's physical limits
    (:class:`GripperModel`, from the config's ``gripper``) come from the config."""

    opening_factor: float = 1.5
    rotated_opening_factor: float = 1.2
    offsets: tuple[float, ...] = (0.0, -0.3, 0.3)
    depth_fraction: float = 0.5
    table_clearance_m: float = 0.005
    towel_opening_m: float = 0.030
    clamp_opening: bool = True  # an opening over the limit becomes the limit (the gripper opens fully)


# ----------------------------------------------------------------------------- 2D geometry


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """(n, 2) -> (k, 2) convex hull, counter-clockwise (monotone chain); degenerate input kept."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), 12), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    ln = np.linalg.norm(n, axis=1)
    keep = ln > _EPS
    return n[keep] / ln[keep, None]


def sat_penetration(a: np.ndarray, b: np.ndarray) -> float:
    """Penetration depth of two convex polygons by the separating-axis test.

    Args:
        a, b: (k, 2) convex polygons (any vertex order; a segment or a point is allowed).

    Returns:
        The least overlap of the two projections over the edge normals of both polygons:
        > 0 when they overlap (by at least that much in every direction tested), <= 0 when an
        axis separates them (the negative value is the widest gap seen along an axis).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    axes = [n for n in (_edge_normals(a), _edge_normals(b)) if len(n)]
    if not axes:
        d = a.mean(0) - b.mean(0)
        axes = [np.array([[1.0, 0.0], [0.0, 1.0]]) if np.linalg.norm(d) < _EPS else (np.array([d]) / np.linalg.norm(d))]
    n = np.concatenate(axes)
    pa = a @ n.T
    pb = b @ n.T
    overlap = np.minimum(pa.max(0), pb.max(0)) - np.maximum(pa.min(0), pb.min(0))
    return float(overlap.min())


def _point_segment_dist(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """Distances (n, m) of points p (n, 2) to segments s0[j]-s1[j] (m, 2)."""
    d = s1 - s0
    dd = np.maximum((d * d).sum(-1), _EPS)
    t = np.clip(((p[:, None, :] - s0[None]) * d[None]).sum(-1) / dd[None], 0.0, 1.0)
    q = s0[None] + t[..., None] * d[None]
    return np.linalg.norm(p[:, None, :] - q, axis=-1)


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two convex polygons; minus the SAT penetration if they overlap."""
    pen = sat_penetration(a, b)
    if pen > 0:
        return -pen
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    da = _point_segment_dist(a, b, np.roll(b, -1, axis=0)).min()
    db = _point_segment_dist(b, a, np.roll(a, -1, axis=0)).min()
    return float(min(da, db))


def points_polygon_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed distance (n,) of points (n, 2) to a convex polygon: negative inside."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    poly = _convex_hull(poly)
    d = _point_segment_dist(p, poly, np.roll(poly, -1, axis=0)).min(1)
    if len(poly) < 3:
        return d
    e = np.roll(poly, -1, axis=0) - poly
    r = p[:, None, :] - poly[None]
    cross = e[None, :, 0] * r[..., 1] - e[None, :, 1] * r[..., 0]
    inside = np.all(cross >= 0, axis=1)  # hull is counter-clockwise
    return np.where(inside, -d, d)


def _rect(center: np.ndarray, u: np.ndarray, half_u: float, half_v: float) -> np.ndarray:
    """(4, 2) rectangle centred at ``center`` with unit axis ``u`` (2D), half extents."""
    u = np.asarray(u, dtype=np.float64)
    u = u / max(float(np.linalg.norm(u)), _EPS)
    v = np.array([-u[1], u[0]])
    c = np.asarray(center, dtype=np.float64)[:2]
    return np.array(
        [c - half_u * u - half_v * v, c + half_u * u - half_v * v, c + half_u * u + half_v * v, c - half_u * u + half_v * v]
    )


# ----------------------------------------------------------------------------- solids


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
    return Prism(_convex_hull(corners[:, :2]), float(corners[:, 2].min()), float(corners[:, 2].max()))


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
                _rect(self.center, self.axes[:2, 0], 0.5 * float(self.size[0]), r),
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
        return _rect(self.center, self.axes[:2, 0], 0.5 * float(self.size[0]), half)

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


# ----------------------------------------------------------------------------- the scene


class SceneFormatError(ValueError):
    """A scene JSON the judge cannot read; the message names the key and the object
    (``objects[2]: center: missing``)."""


def _req(d: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in d or d[key] is None:
        raise SceneFormatError(f"{where}{key}: missing")
    return d[key]


def _opt(d: Mapping[str, Any], key: str, where: str, default: Any) -> Any:
    v = d.get(key)
    return default if v is None else v


def _list(d: Mapping[str, Any], key: str, where: str = "") -> list:
    v = d.get(key)
    if v is None:
        return []
    if not isinstance(v, (list, tuple)):
        raise SceneFormatError(f"{where}{key}: not a list")
    return list(v)


#: Largest magnitude a scene number may have (sizes and positions in metres, boxes in pixels):
#: beyond it products overflow and the geometry means nothing.
MAX_SCENE_VALUE = 1e6


def _numbers(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    """``value`` as finite float64 numbers of ``shape`` (``(-1,)``: any length)."""
    if isinstance(value, (str, bytes, Mapping)) or isinstance(value, bool):
        raise SceneFormatError(f"{where}: expected numbers")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SceneFormatError(f"{where}: expected numbers") from None
    n = math.prod(shape)
    if shape == (-1,):
        a = a.reshape(-1)
    elif a.size != n:
        raise SceneFormatError(f"{where}: expected {n} number{'s' if n != 1 else ''}, got {a.size}")
    else:
        a = a.reshape(shape)
    if not np.isfinite(a).all():
        raise SceneFormatError(f"{where}: not finite")
    if a.size and float(np.abs(a).max()) > MAX_SCENE_VALUE:  # metres, pixels, unit vectors: nothing a table holds
        raise SceneFormatError(f"{where}: a value beyond {MAX_SCENE_VALUE:g} (not a table-top scene)")
    return a


def _int(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value != int(value):
        raise SceneFormatError(f"{where}: expected an integer, got {' '.join(repr(value).split())[:40]}")
    return int(value)


def _unit(v: Any) -> np.ndarray:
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
        """Read a ``mgbt.scene/v1`` dict (camera frame unless ``scene["frame"] == "base"``).

        The table frame is the base frame of ``camera.T_base_camera`` when that frame's
        z = 0 is the table plane ``table`` (``normal``, ``offset``: the plane
        ``normal · x + offset = 0`` or ``normal · x = offset``, whichever lies in front of
        the camera), else a frame built on that plane; without ``table``, the base frame. A scene in the base frame (``frame="base"``) is used as it is, and
        the plan is moved there with ``T_base_camera``.
        """
        if not isinstance(scene, Mapping):
            raise SceneFormatError("not a JSON object")
        frame = frame or str(scene.get("frame", "camera"))
        cam = _opt(scene, "camera", "", {})
        if not isinstance(cam, Mapping):
            raise SceneFormatError("camera: not a JSON object")
        T = _numbers(cam.get("T_base_camera", np.eye(4)), (4, 4), "camera: T_base_camera")
        if frame == "base":
            R_tc, t_tc = T[:3, :3], T[:3, 3]  # camera -> base (= table)
            R_to, t_to = np.eye(3), np.zeros(3)  # scene (base) -> table
        else:
            table = scene.get("table")
            R_tc, t_tc = T[:3, :3], T[:3, 3]
            if table is not None and not isinstance(table, Mapping):
                raise SceneFormatError("table: not a JSON object")
            if table is not None and "normal" in table:
                normal = _numbers(table["normal"], (3,), "table: normal")
                offset = float(_numbers(table.get("offset", 0.0), (), "table: offset"))
                try:
                    R_p, t_p = _table_frame_from_plane(normal, offset, T)
                except ValueError as exc:
                    raise SceneFormatError(f"table: normal: {exc}") from None
                # keep the base frame when it is a table frame (z up, z = 0 on the table)
                if not (float(R_p[2] @ R_tc[2]) > 1 - 1e-6 and abs(float(t_p[2] - t_tc[2])) < 1e-4):
                    R_tc, t_tc = R_p, t_p
            R_to, t_to = R_tc, t_tc
        towels = []
        covered_by: dict[int, int] = {}
        for j, tw in enumerate(_list(scene, "towels")):
            w = f"towels[{j}]: "
            if not isinstance(tw, Mapping):
                raise SceneFormatError(f"towels[{j}]: not a JSON object")
            tid = _int(tw.get("id", 1000 + j), w + "id")
            rot = _numbers(tw.get("rotation", np.eye(3)), (3, 3), w + "rotation")
            c = R_to @ _numbers(_req(tw, "center", w), (3,), w + "center") + t_to
            u = (R_to @ rot[:, 0])[:2]
            size = _numbers(_req(tw, "size", w), (-1,), w + "size")
            if len(size) < 2 or not (size[:2] > 0).all():
                raise SceneFormatError(f"{w}size: expected two positive sides (metres)")
            covers = tuple(_int(k, w + "covers") for k in (_list(tw, "covers", w)))
            for k in covers:
                covered_by.setdefault(k, tid)
            towels.append(TowelShape(tid, _rect(c, u, 0.5 * float(size[0]), 0.5 * float(size[1])), covers))
        objects = []
        for k, ob in enumerate(_list(scene, "objects")):
            w = f"objects[{k}]: "
            if not isinstance(ob, Mapping):
                raise SceneFormatError(f"objects[{k}]: not a JSON object")
            oid = _int(ob.get("id", k), w + "id")
            rot = _numbers(ob.get("rotation", np.eye(3)), (3, 3), w + "rotation")
            center = R_to @ _numbers(_req(ob, "center", w), (3,), w + "center") + t_to
            size = _numbers(_req(ob, "size", w), (3,), w + "size")
            if not (size > 0).all():
                raise SceneFormatError(f"{w}size: each extent must be positive (metres)")
            shape = str(ob.get("shape", "box"))
            if shape not in ("box", "cylinder"):
                raise SceneFormatError(f"{w}shape: {shape[:40]!r} is not box or cylinder")
            hidden = bool(ob.get("covered", False)) or ob.get("under_towel") is not None or oid in covered_by
            objects.append(
                Solid(
                    id=oid,
                    cls=str(ob.get("class", "")),
                    shape=shape,
                    center=center,
                    axes=R_to @ rot,
                    size=size,
                    hidden=hidden,
                    in_view=bool(ob.get("in_view", True)),
                )
            )
        return cls(R=R_tc, t=t_tc, objects=tuple(objects), towels=tuple(towels), kind=str(scene.get("kind", "")))


def _table_frame_from_plane(normal: Any, offset: float, T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera -> table frame from a plane in camera coordinates; x along the base x if known."""
    n = _unit(normal)
    # the plane is {x : n.x = s}; of s = offset and s = -offset keep the one in front of the camera
    s = -offset if (-offset * n)[2] > 0 else offset
    up = -n if s > 0 else n  # toward the camera (origin): n.0 - s has the sign of -s
    p0 = s * n
    bx = T_base_camera[:3, :3].T @ np.array([1.0, 0.0, 0.0])  # base x in camera coordinates
    x = bx - (bx @ up) * up
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x = _unit(x)
    y = np.cross(up, x)
    R = np.stack([x, y, up], axis=0)  # rows: table axes in camera coordinates
    return R, -R @ p0


# ----------------------------------------------------------------------------- finger volumes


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
        gripper: thickness, width, depth of the fingers.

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
        "palm": _box_prism(p + (d + 0.5 * palm_height) * up, axes, (max(o, 0.0) + 2 * t, w, palm_height)),
    }


# ----------------------------------------------------------------------------- outcomes


@dataclass
class Outcome:
    """What the judge decided for one plan.

    Attributes:
        action: the plan's action.
        success: the plan succeeds by the rules.
        failure: the first failing rule's name (None on success).
        failures: every failing rule's name, in rule order.
        target: the ground-truth object id the grasp or push acted on, if any.
        detail: what the rules saw (ids of hit objects, extents, the grasp found by the search).
    """

    action: str
    success: bool
    failure: str | None = None
    failures: tuple[str, ...] = ()
    target: int | None = None
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["failures"] = list(self.failures)
        return d


def _outcome(action: str, fails: list[str], order: Sequence[str], target: int | None, detail: dict) -> Outcome:
    ordered = tuple(f for f in order if f in fails)
    return Outcome(action, not ordered, ordered[0] if ordered else None, ordered, target, detail)


def _grasp_parts(gt: GroundTruth, grasp: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    p = gt.point(grasp["position"])
    c = gt.direction(grasp["closing_axis"])
    a = gt.direction(grasp["approach_axis"])
    o = float(grasp["opening"])
    if not (np.all(np.isfinite(p)) and math.isfinite(o)):
        raise ValueError("non-finite grasp")
    return p, c, a, o


def judge_rigid(
    gt: GroundTruth,
    position: np.ndarray,
    closing_axis: np.ndarray,
    approach_axis: np.ndarray,
    opening: float,
    gripper: GripperModel = GripperModel(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge a rigid grasp given in the table frame (rules in the module docstring)."""
    m = margins
    vols = grasp_volumes(position, closing_axis, approach_axis, opening, gripper, m.palm_height_m)
    p = np.asarray(position, dtype=np.float64)
    x = np.asarray(closing_axis, dtype=np.float64) - (np.asarray(closing_axis) @ _unit(approach_axis)) * _unit(approach_axis)
    x2 = x[:2] / max(float(np.linalg.norm(x[:2])), _EPS)
    fails: list[str] = []
    detail: dict[str, Any] = {"opening": round(float(opening), 6), "tip_z": round(float(p[2]), 6)}
    tip = min(vols["left"].zlo, vols["right"].zlo, vols["between"].zlo)

    if opening > gripper.max_opening_m + m.opening_tol_m:
        fails.append("over_limit")

    # 2. the target: the object under the grasp point, reaching above the fingertips
    target: Solid | None = None
    for ob in gt.objects:
        if points_polygon_distance(p[None, :2], ob.footprint())[0] <= m.target_tol_m and ob.top > p[2] + m.height_tol_m:
            if target is None or ob.top > target.top:
                target = ob
    if target is None:
        fails.append("miss")
    else:
        detail["target_class"] = target.cls
        if target.hidden:
            fails.append("under_towel")
        between = vols["between"]
        fp = target.slab(between.zlo, between.zhi, 0.0)
        if fp is not None:
            proj = fp @ x2
            extent = float(proj.max() - proj.min())
            detail["target_extent"] = round(extent, 6)
            if opening <= extent + m.width_clearance_m:
                fails.append("too_narrow")

    # 6. other objects between the fingers
    pen_between = {
        ob.id: pen
        for ob in gt.objects
        if (target is None or ob.id != target.id) and (pen := ob.meets(vols["between"], m)) is not None
    }
    others = sorted(pen_between)
    if others:
        detail["between"] = others
        detail["between_penetration_m"] = round(max(pen_between.values()), 6)
        if target is not None:
            fails.append("multi_object")
        elif len(others) >= 2:  # no target under the point, but the fingers close on two objects
            fails.append("multi_object")

    # 5. fingers and palm
    pen_hits: dict[int, float] = {}
    for ob in gt.objects:
        for part in ("left", "right", "palm"):
            pen = ob.meets(vols[part], m)
            if pen is not None:
                pen_hits[ob.id] = max(pen, pen_hits.get(ob.id, 0.0))
    hits = sorted(pen_hits)
    if hits:
        detail["collides_with"] = hits
        detail["collision_penetration_m"] = round(max(pen_hits.values()), 6)
    if tip < -m.table_tol_m:
        detail["below_table"] = round(float(-tip), 6)
    if hits or tip < -m.table_tol_m:
        fails.append("collision")
    return _outcome("grasp_rigid", fails, RIGID_FAILURES, None if target is None else target.id, detail)


def judge_towel(
    gt: GroundTruth,
    position: np.ndarray,
    closing_axis: np.ndarray,
    approach_axis: np.ndarray,
    opening: float,
    gripper: GripperModel = GripperModel(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge a towel grasp given in the table frame (rules in the module docstring)."""
    m = margins
    vols = grasp_volumes(position, closing_axis, approach_axis, opening, gripper, m.palm_height_m)
    p = np.asarray(position, dtype=np.float64)
    fails: list[str] = []
    detail: dict[str, Any] = {}
    near_cov, near_vis = [], []
    clearance = math.inf
    for ob in gt.objects:
        fp = ob.footprint()
        d = min(polygon_distance(fp, vols[k].poly) for k in ("left", "right", "between"))
        clearance = min(clearance, d)
        if d < m.towel_margin_m:
            (near_cov if ob.hidden else near_vis).append(ob.id)
    if math.isfinite(clearance):
        detail["clearance_m"] = round(clearance, 6)  # to the nearest rigid object; negative: overlapping
    if near_cov:
        fails.append("hit_covered")
        detail["near_covered"] = near_cov
    if near_vis:
        fails.append("hit_visible")
        detail["near_visible"] = near_vis
    on = [tw.id for tw in gt.towels if points_polygon_distance(p[None, :2], tw.poly)[0] <= -m.towel_edge_m]
    if on:
        detail["towel"] = on[0]
    else:
        fails.append("not_on_towel")
    return _outcome("grasp_towel", fails, TOWEL_FAILURES, on[0] if on else None, detail)


# ----------------------------------------------------------------------------- searches


def _family_grasps(ob: Solid, gripper: GripperModel, family: GraspFamily) -> Iterable[dict]:
    u = ob.axes[:, 0].copy()
    u[2] = 0.0
    if np.linalg.norm(u) < 1e-6:
        return
    u = u / np.linalg.norm(u)
    v = np.array([-u[1], u[0], 0.0])
    L, W, H = (float(s) for s in ob.size)
    top = ob.top
    height = top - ob.zlo
    tip = top - min(family.depth_fraction * height, gripper.finger_depth_m)
    tip = max(tip, family.table_clearance_m)
    down = np.array([0.0, 0.0, -1.0])
    base = np.array([ob.center[0], ob.center[1], tip])
    for mode, closing, shift_axis, span, opening in (
        ("across", v, u, L, family.opening_factor * W),
        ("along", u, v, W, family.rotated_opening_factor * L),
    ):
        if opening > gripper.max_opening_m:
            if not family.clamp_opening:
                continue
            opening = gripper.max_opening_m  # judge_rigid then says whether it still clears the object
        for s in family.offsets:
            yield {
                "object": ob.id,
                "mode": mode,
                "offset": s,
                "position": base + s * span * shift_axis,
                "closing_axis": closing,
                "approach_axis": down,
                "opening": opening,
            }


def feasible_rigid_grasps(
    gt: GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
    first_only: bool = True,
) -> list[dict]:
    """The judge's own search: grasps of the paper's family that succeed on the true shapes.

    Returns:
        The successful candidates (``object``, ``mode`` across|along, ``offset``, ``position``,
        ``closing_axis``, ``approach_axis``, ``opening``; table frame), at most one when
        ``first_only``.
    """
    key = ("rigid", gripper, family, margins, first_only)
    if key in gt._cache:
        return list(gt._cache[key])
    found = []
    gt._cache[key] = found
    for ob in gt.objects:
        if ob.hidden or not ob.in_view:
            continue
        for g in _family_grasps(ob, gripper, family):
            o = judge_rigid(gt, g["position"], g["closing_axis"], g["approach_axis"], g["opening"], gripper, margins)
            if o.success and o.target == ob.id:
                found.append(g)
                break
        if found and first_only:
            break
    return list(found)


def towel_graspable(
    gt: GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
) -> bool:
    """Has some towel a free patch: a grid point on it whose disc, of the radius of the
    gripper's footprint (half the diagonal of (opening + 2 thickness) × width) plus
    ``towel_margin_m``, holds no rigid object? (Conservative: any closing direction fits.)"""
    key = ("towel", gripper, family, margins)
    if key not in gt._cache:
        gt._cache[key] = _towel_graspable(gt, gripper, family, margins)
    return gt._cache[key]


def _towel_graspable(gt: GroundTruth, gripper: GripperModel, family: GraspFamily, margins: JudgeMargins) -> bool:
    radius = 0.5 * math.hypot(family.towel_opening_m + 2 * gripper.finger_thickness_m, gripper.finger_width_m)
    need = radius + margins.towel_margin_m
    step = margins.towel_search_step_m
    for tw in gt.towels:
        lo, hi = tw.poly.min(0), tw.poly.max(0)
        xs = np.arange(lo[0], hi[0] + step, step)
        ys = np.arange(lo[1], hi[1] + step, step)
        P = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        P = P[points_polygon_distance(P, tw.poly) <= -margins.towel_edge_m]
        ok = np.ones(len(P), bool)
        for ob in gt.objects:
            ok &= points_polygon_distance(P, ob.footprint()) >= need
        if ok.any():
            return True
    return False


# ----------------------------------------------------------------------------- plans


def judge_plan(
    plan: Mapping[str, Any],
    scene: Mapping[str, Any] | GroundTruth,
    gripper: GripperModel = GripperModel(),
    family: GraspFamily = GraspFamily(),
    margins: JudgeMargins = JudgeMargins(),
) -> Outcome:
    """Judge one plan (an ``mgbt.plan/v1`` dict, docs/formats.md#plan; camera frame) on a scene (dict or :class:`GroundTruth`).

    The gripper comes from the config (``GripperModel.from_config(cfg)``); the family and
    margins are the judge's own defaults, never the planner's tuning.
    """
    gt = scene if isinstance(scene, GroundTruth) else GroundTruth.from_scene(scene)
    action = str(plan.get("action"))
    try:
        if action in ("grasp_rigid", "grasp_towel"):
            p, c, a, o = _grasp_parts(gt, plan["grasp"])
            fn = judge_rigid if action == "grasp_rigid" else judge_towel
            return fn(gt, p, c, a, o, gripper, margins)
        if action == "push":
            return _judge_push(gt, plan["push"], gripper, family, margins)
        if action == "none":
            return _judge_none(gt, gripper, family, margins)
    except (KeyError, TypeError, ValueError) as exc:
        return Outcome(action, False, "bad_plan", ("bad_plan",), None, {"error": f"{type(exc).__name__}: {exc}"})
    return Outcome(action, False, "bad_plan", ("bad_plan",), None, {"error": f"unknown action {action!r}"})


def _search_detail(g: dict) -> dict:
    return {
        "object": g["object"],
        "mode": g["mode"],
        "offset": g["offset"],
        "position": np.round(g["position"], 6).tolist(),
        "opening": round(float(g["opening"]), 6),
    }


def _judge_push(gt: GroundTruth, push: Mapping[str, Any], gripper, family, margins) -> Outcome:
    end = gt.point(push["end"])
    gt.point(push["start"])  # validated
    fails: list[str] = []
    detail: dict[str, Any] = {}
    found = feasible_rigid_grasps(gt, gripper, family, margins)
    pushable = [ob for ob in gt.objects if not ob.hidden and ob.in_view]
    if found:
        detail["feasible"] = _search_detail(found[0])
    if found or not pushable:
        fails.append("needless_push")
    target = None
    best = math.inf
    for ob in gt.objects:
        d = float(points_polygon_distance(end[None, :2], ob.footprint())[0])
        if d < best:
            best, target = d, ob.id
    if best > margins.push_tol_m:
        fails.append("push_miss")
        target = None
    return _outcome("push", fails, PUSH_FAILURES, target, detail)


def _judge_none(gt: GroundTruth, gripper, family, margins) -> Outcome:
    fails: list[str] = []
    detail: dict[str, Any] = {}
    found = feasible_rigid_grasps(gt, gripper, family, margins)
    if found:
        detail["feasible"] = _search_detail(found[0])
    towel = towel_graspable(gt, gripper, family, margins)
    detail["towel_graspable"] = towel
    if found or towel:
        fails.append("missed_grasp")
    elif any(not ob.hidden and ob.in_view for ob in gt.objects):
        fails.append("missed_push")
    return _outcome("none", fails, NONE_FAILURES, None, detail)
