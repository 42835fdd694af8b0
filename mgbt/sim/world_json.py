"""Issue 35's world in the scene JSON (``mgbt.scene/v1``, docs/formats.md#scene): written by
:func:`world_json` only for scenes that have it, read back by :func:`read_table_extent` and
:func:`read_distractors` (which :func:`mgbt.sim.scene_format.read_scene` calls).

Keys (base frame, metres; all absent from a scene without them)::

    "table_extent": {                   # absent: the table is unbounded (every scene before issue 35)
      "center_base": [x, y], "yaw_base_deg": a,   # the rectangle's middle and length axis, in z = 0
      "half_size": [hx, hy],                      # half its length and width, along its own axes
      "corners_base": [[x, y] x 4],               # the same rectangle, counter-clockwise
      "thickness": t},
    "surroundings": {"floor_z_base": z, "floor_color": [3], "floor_instance_id": 3000,
      "walls": [{"instance_id", "point_base": [2], "normal_base": [2], "color": [3]}],
      "blocks": [{"instance_id", "kind": "robot_base" | "box", "shape": "cylinder" | "box",
                  "center_base": [2], "yaw_base_deg", "size": [3], "top_z_base", "color": [3]}]},
    "distractors": [{                   # objects of none of the classes; never labelled
      "id": d, "instance_id": 2000 + d, "kind", "variant", "params": {...},
      "center_base": [3],               # the middle of its bounding box's bottom face, on the table
      "yaw_base_deg", "size": [3],      # the bounding box's extents (local x, y, z)
      "center": [3],                    # camera frame: the bounding box's middle
      "color": [3], "pixels_visible": int}]
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from mgbt.sim.scene_fields import SceneFormatError, missing, numbers
from mgbt.sim.scene_fields import round_json as _r
from mgbt.sim.scene_records import Scene
from mgbt.sim.world_records import DISTRACTOR_ID0, Distractor, TableExtent, surround_ids

__all__ = ["world_json", "read_table_extent", "read_distractors"]


def world_json(scene: Scene, instance_ids: np.ndarray) -> dict:
    """The scene JSON keys of ``scene``'s world (module docstring); {} when it has none.
    ``instance_ids`` (H, W) int32 is the rendered instance map (for ``pixels_visible``)."""
    out: dict = {}
    cam = scene.camera
    w = scene.world
    if w is not None:
        ext = w.extent
        out["table_extent"] = {
            "center_base": _r(list(ext.center)),
            "yaw_base_deg": _r(math.degrees(ext.yaw), 4),
            "half_size": _r(list(ext.half_size)),
            "corners_base": _r(ext.corners()),
            "thickness": _r(w.thickness),
        }
        floor_id, wall_ids, block_ids = surround_ids(w)
        out["surroundings"] = {
            "floor_z_base": _r(w.floor_z),
            "floor_color": _r(w.floor_color, 4),
            "floor_instance_id": floor_id,
            "walls": [
                {"instance_id": i, "point_base": _r(list(wl.point)), "normal_base": _r(list(wl.normal)), "color": _r(wl.color, 4)}
                for i, wl in zip(wall_ids, w.walls)
            ],
            "blocks": [
                {
                    "instance_id": i, "kind": b.kind, "shape": b.shape, "center_base": _r(list(b.center)),
                    "yaw_base_deg": _r(math.degrees(b.yaw), 4), "size": _r(list(b.size)), "top_z_base": _r(b.top_z),
                    "color": _r(b.color, 4),
                }
                for i, b in zip(block_ids, w.blocks)
            ],
        }
    if scene.distractors:
        n = len(scene.distractors)
        mine = (instance_ids >= DISTRACTOR_ID0) & (instance_ids < DISTRACTOR_ID0 + n)
        counts = np.bincount((instance_ids[mine] - DISTRACTOR_ID0).ravel(), minlength=n)
        out["distractors"] = [
            {
                "id": d,
                "instance_id": DISTRACTOR_ID0 + d,
                "kind": dis.kind,
                "variant": dis.variant,
                "params": {k: _r(v) for k, v in dis.params.items()},
                "center_base": _r(dis.center),
                "yaw_base_deg": _r(math.degrees(dis.yaw), 4),
                "size": _r(dis.size),
                "center": _r(cam.to_camera(np.asarray(dis.center, float) + np.array([0.0, 0.0, 0.5 * dis.size[2]]))),
                "color": _r(dis.color, 4),
                "pixels_visible": int(counts[d]),
            }
            for d, dis in enumerate(scene.distractors)
        ]
    return out


def _nums(v: Any, n: int, where: str) -> np.ndarray:

    return numbers(v, (n,), where)


def read_table_extent(scene: Mapping[str, Any]) -> TableExtent | None:
    """The table's extent of a scene JSON, or None (unbounded: the documented default of a
    scene without ``table_extent``).

    Raises:
        SceneFormatError: a ``table_extent`` that is not as written (one line).
    """

    te = scene.get("table_extent")
    if te is None:
        return None
    if not isinstance(te, Mapping):
        raise SceneFormatError("table_extent: not a JSON object")
    for key in ("center_base", "yaw_base_deg", "half_size"):
        if key not in te:
            raise missing("table_extent: ", key)
    c = _nums(te["center_base"], 2, "table_extent: center_base")
    h = _nums(te["half_size"], 2, "table_extent: half_size")
    if np.any(h <= 0):
        raise SceneFormatError("table_extent: half_size: expected positive numbers")

    yaw = math.radians(float(numbers(te["yaw_base_deg"], (), "table_extent: yaw_base_deg")))
    return TableExtent((float(c[0]), float(c[1])), yaw, (float(h[0]), float(h[1])))


def read_distractors(scene: Mapping[str, Any]) -> tuple[Distractor, ...]:
    """The distractors of a scene JSON (none when absent), as unknown objects: kind, pose,
    bounding box and colour (``params`` kept as stored).

    Raises:
        SceneFormatError: a distractor that is not as written (one line).
    """

    items = scene.get("distractors", [])
    if not isinstance(items, list):
        raise SceneFormatError("distractors: expected a list")
    out = []
    for d, it in enumerate(items):
        w = f"distractors[{d}]: "
        if not isinstance(it, Mapping):
            raise SceneFormatError(f"distractors[{d}]: not a JSON object")
        for key in ("kind", "center_base", "yaw_base_deg", "size"):
            if key not in it:
                raise missing(w, key)
        col = it.get("color", (0.5, 0.5, 0.5))
        out.append(
            Distractor(
                kind=str(it["kind"]),
                variant=str(it.get("variant", it["kind"])),
                center=numbers(it["center_base"], (3,), w + "center_base"),
                yaw=math.radians(float(numbers(it["yaw_base_deg"], (), w + "yaw_base_deg"))),
                size=numbers(it["size"], (3,), w + "size"),
                color=tuple(float(x) for x in numbers(col, (3,), w + "color")),  # type: ignore[arg-type]
                params=dict(it.get("params", {})),
            )
        )
    return tuple(out)
