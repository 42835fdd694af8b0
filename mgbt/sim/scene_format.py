"""The one reader of the ``mgbt.scene/v1`` ground truth (docs/formats.md#scene).

A frame's ``scene`` JSON is read by two referees: the geometric judge
(:class:`mgbt.sim.judge.GroundTruth`, in the table frame) and the simulator
(:func:`mgbt.sim.physics.world.state_from_scene`, in the base frame). Both read it through
:func:`read_scene`, which checks every key it returns — types, counts, finite numbers of a
table-top's magnitude — and hands back plain records in the scene's own frames. What each
referee *needs* (the judge a camera-frame ``center``, the simulator a camera pose) and its
own limits (the simulator's largest object) it checks itself, with the same one-line
messages: ``objects[2]: center: missing``.

Numbers stay as stored (float64); no frame is changed here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mgbt.sim.scene_fields import MAX_SCENE_VALUE, SceneFormatError, missing, numbers  # noqa: F401 (re-exported)

__all__ = [
    "MAX_SCENE_VALUE",
    "SceneFormatError",
    "SceneObject",
    "SceneTowel",
    "SceneRecord",
    "read_scene",
    "numbers",
    "integer",
    "missing",
]


def integer(value: Any, where: str) -> int:
    """``value`` as an int (a float with no fraction is one; a bool is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value != int(value):
        raise SceneFormatError(f"{where}: expected an integer, got {' '.join(repr(value).split())[:40]}")
    return int(value)


def _list(d: Mapping[str, Any], key: str, where: str = "") -> list:
    v = d.get(key)
    if v is None:
        return []
    if not isinstance(v, (list, tuple)):
        raise SceneFormatError(f"{where}{key}: not a list")
    return list(v)


def _opt_numbers(d: Mapping[str, Any], key: str, shape: tuple[int, ...], where: str) -> np.ndarray | None:
    v = d.get(key)
    return None if v is None else numbers(v, shape, where + key)


def _colour(d: Mapping[str, Any], where: str) -> tuple[float, ...] | None:
    c = _opt_numbers(d, "color", (-1,), where)
    if c is None or len(c) == 0:
        return None
    if len(c) < 3:
        raise SceneFormatError(f"{where}color: expected three numbers (RGB in [0, 1])")
    return tuple(float(x) for x in c[:3])


@dataclass(frozen=True, eq=False)
class SceneObject:
    """``objects[index]`` as stored (camera frame unless the scene's ``frame`` is ``base``).

    Attributes:
        index: its position in ``objects``.
        id: ``id`` (default: the index).
        cls: ``class`` ("" when absent).
        shape: ``box`` | ``cylinder``.
        size: (3,) full extents, each > 0.
        center, rotation: (3,), (3, 3) columns length, width, height axes; None when absent.
        center_base, rotation_base: the same in the base frame; None when absent.
        covered: ``covered``; under_towel: ``under_towel`` (a towel id, or None).
        in_view: ``in_view`` (default True).
        color: RGB in [0, 1], or None.
    """

    index: int
    id: int
    cls: str
    shape: str
    size: np.ndarray
    center: np.ndarray | None
    rotation: np.ndarray | None
    center_base: np.ndarray | None
    rotation_base: np.ndarray | None
    covered: bool = False
    under_towel: Any = None
    in_view: bool = True
    color: tuple[float, ...] | None = None

    @property
    def hidden(self) -> bool:
        """A towel lies over it by its own keys (a towel's ``covers`` may say so too)."""
        return self.covered or self.under_towel is not None


@dataclass(frozen=True, eq=False)
class SceneTowel:
    """``towels[index]`` as stored.

    Attributes:
        index: its position in ``towels`` (the lying order).
        id: ``id`` (default: the index, as docs/formats.md#scene writes it).
        size: (2,) length and width of the flat cloth, each > 0.
        center, rotation: camera frame (columns length, width, normal); None when absent.
        center_base, yaw_base_deg: the base frame; None when absent.
        covers: ids of the objects it covers.
        thickness: metres, or None.
        wrinkles: ``wrinkles`` as stored (a list; the simulator reads its items).
        color: RGB in [0, 1], or None.
    """

    index: int
    id: int
    size: np.ndarray
    center: np.ndarray | None
    rotation: np.ndarray | None
    center_base: np.ndarray | None
    yaw_base_deg: float | None
    covers: tuple[int, ...] = ()
    thickness: float | None = None
    wrinkles: tuple = ()
    color: tuple[float, ...] | None = None


@dataclass(frozen=True, eq=False)
class SceneRecord:
    """A whole ``mgbt.scene/v1`` dict, read.

    Attributes:
        frame: ``camera`` (default) or ``base``: the frame of ``center`` / ``rotation``.
        kind: ``kind`` ("" when absent).
        camera: the ``camera`` object as stored (None when absent).
        T_base_camera: (4, 4), or None when the scene gives no camera pose.
        table_normal: (3,) the plane ``table.normal``, or None; table_offset: ``table.offset``.
        objects, towels: in stored order.
        table_extent: the finite table top (:class:`~mgbt.sim.world_records.TableExtent`,
            base frame) of ``table_extent``; None when absent: the table is unbounded, as in
            every scene before issue 35.
        distractors: ``distractors`` (objects of none of the classes), () when absent.
    """

    frame: str
    kind: str
    camera: Mapping[str, Any] | None
    T_base_camera: np.ndarray | None
    table_normal: np.ndarray | None
    table_offset: float
    objects: tuple[SceneObject, ...]
    towels: tuple[SceneTowel, ...]
    table_extent: Any = None
    distractors: tuple = ()


def _object(k: int, ob: Any) -> SceneObject:
    w = f"objects[{k}]: "
    if not isinstance(ob, Mapping):
        raise SceneFormatError(f"objects[{k}]: not a JSON object")
    oid = integer(ob.get("id", k), w + "id")
    if ob.get("size") is None:
        raise missing(w, "size")
    size = numbers(ob["size"], (3,), w + "size")
    if not (size > 0).all():
        raise SceneFormatError(f"{w}size: each extent must be positive (metres)")
    shape = str(ob.get("shape", "box"))
    if shape not in ("box", "cylinder"):
        raise SceneFormatError(f"{w}shape: {shape[:40]!r} is not box or cylinder")
    return SceneObject(
        index=k,
        id=oid,
        cls=str(ob.get("class", "")),
        shape=shape,
        size=size,
        center=_opt_numbers(ob, "center", (3,), w),
        rotation=_opt_numbers(ob, "rotation", (3, 3), w),
        center_base=_opt_numbers(ob, "center_base", (3,), w),
        rotation_base=_opt_numbers(ob, "rotation_base", (3, 3), w),
        covered=bool(ob.get("covered", False)),
        under_towel=ob.get("under_towel"),
        in_view=bool(ob.get("in_view", True)),
        color=_colour(ob, w),
    )


def _towel(j: int, tw: Any) -> SceneTowel:
    w = f"towels[{j}]: "
    if not isinstance(tw, Mapping):
        raise SceneFormatError(f"towels[{j}]: not a JSON object")
    tid = integer(tw.get("id", j), w + "id")
    if tw.get("size") is None:
        raise missing(w, "size")
    size = numbers(tw["size"], (-1,), w + "size")
    if len(size) < 2 or not (size[:2] > 0).all():
        raise SceneFormatError(f"{w}size: expected two positive sides (metres)")
    yaw = _opt_numbers(tw, "yaw_base_deg", (), w)
    thick = _opt_numbers(tw, "thickness", (), w)
    wrinkles = tw.get("wrinkles") or []
    if not isinstance(wrinkles, (list, tuple)):
        raise SceneFormatError(f"{w}wrinkles: not a list")
    return SceneTowel(
        index=j,
        id=tid,
        size=size[:2].copy(),
        center=_opt_numbers(tw, "center", (3,), w),
        rotation=_opt_numbers(tw, "rotation", (3, 3), w),
        center_base=_opt_numbers(tw, "center_base", (3,), w),
        yaw_base_deg=None if yaw is None else float(yaw),
        covers=tuple(integer(k, w + "covers") for k in _list(tw, "covers", w)),
        thickness=None if thick is None else float(thick),
        wrinkles=tuple(wrinkles),
        color=_colour(tw, w),
    )


def read_scene(scene: Any) -> SceneRecord:
    """Read and check a ``mgbt.scene/v1`` dict.

    Raises:
        SceneFormatError: one line naming the key (``objects[2]: size: missing``).
    """
    if not isinstance(scene, Mapping):
        raise SceneFormatError("not a JSON object")
    cam = scene.get("camera")
    if cam is not None and not isinstance(cam, Mapping):
        raise SceneFormatError("camera: not a JSON object")
    T = None if cam is None else cam.get("T_base_camera")
    T = None if T is None else numbers(T, (4, 4), "camera: T_base_camera")
    table = scene.get("table")
    if table is not None and not isinstance(table, Mapping):
        raise SceneFormatError("table: not a JSON object")
    from mgbt.sim.world_json import read_distractors, read_table_extent

    normal, offset = None, 0.0
    if table is not None and "normal" in table:
        normal = numbers(table["normal"], (3,), "table: normal")
        offset = float(numbers(table.get("offset", 0.0), (), "table: offset"))
    return SceneRecord(
        frame=str(scene.get("frame", "camera")),
        kind=str(scene.get("kind", "")),
        camera=cam,
        T_base_camera=T,
        table_normal=normal,
        table_offset=offset,
        objects=tuple(_object(k, ob) for k, ob in enumerate(_list(scene, "objects"))),
        towels=tuple(_towel(j, tw) for j, tw in enumerate(_list(scene, "towels"))),
        table_extent=read_table_extent(scene),
        distractors=read_distractors(scene),
    )
