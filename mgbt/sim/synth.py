"""One synthetic frame: render a scene, derive its ground truth, write it as an mgbt frame.

The scene JSON stored in every frame (``scene`` key; schema ``mgbt.scene/v1``). Camera
frame (OpenCV), metres, unless a key says ``_base``; the base frame is the table frame
(z up, table top at z = 0), ``T_base_camera`` maps camera to base::

    {
      "schema": "mgbt.scene/v1",
      "kind": "clear_rigid" | "crowded_rigid" | "covered" | "towel_only" | "empty" | <fixture kind>,
      "seed": [seed, index],             # what the frame was drawn from
      "hard_case": bool,                 # white objects, white table, white towel
      "noise": bool,                     # depth noise applied
      "sensor": "stereo" | "ideal",      # the depth-sensor model (mgbt.sim.render); absent: structured
      "camera": {"K": [[3x3]], "T_base_camera": [[4x4]], "width": W, "height": H},
      "table": {"normal": [3], "offset": d,   # plane n.x + d = 0, n toward the camera, d = camera height
                "color": [3], "pattern": "wood" | "speckle" | "plain"},
      "light": [3],                      # unit vector toward the light
      "class_names": [...],              # the class list the class ids index
      "objects": [{                      # index k = instance id k
        "id": k, "class": "toothpaste" | "box" | "can", "class_id": int,   # the object's own class
        "shape": "box" | "cylinder",
        "center": [3], "rotation": [[3x3]],   # columns: length, width, height axes
        "size": [length, width, height],      # full extents; cans: [axis length, diameter, diameter]
        "center_base": [3], "rotation_base": [[3x3]],
        "color": [3],
        "in_view": bool,                 # projected centre inside the image
        "visible_fraction": f,           # visible pixels / pixels if alone
        "pixels_visible": int, "pixels_alone": int,
        "under_towel": towel id | null,  # the lowest towel lying over it
        "covered": bool,                 # under a towel and visible_fraction <= sim.covered_visible_fraction
        "label_class": name | null, "label_class_id": int | null,  # what gt_classes says (null: not labelled)
        "gt_index": row in gt_rboxes | null, "rbox": [5] | null, "difficult": bool,   # rbox: pixels
        "bump_height": h | null          # under a towel: 95th-percentile height of the cloth over it
      }],
      "towels": [{                       # index j = instance id 1000 + j, in lying order
        "id": j, "instance_id": 1000 + j,
        "center": [3],                   # the flat towel's middle, on the table
        "rotation": [[3x3]],             # columns: length axis, width axis, table normal
        "size": [length, width], "thickness": t, "color": [3],
        "covers": [object ids],          # objects (partly) under this towel
        "folded": bool, "max_height": h, # highest point of the cloth above the table
        "wrinkles": [{"crest": [[x, y, z], ...], "height": h, "width": w}],  # ridge crest on the cloth
        "label_class": "towel" | null, "gt_index": row | null, "rbox": [5] | null  # only with label_towels
      }],
      "fixture": {"name", "expect_branch", "expect_action"},  # committed fixtures only
      "appearance": {"parts": [...], "table", "objects", "towels", "light"}  # only with --appearance:
                                         # the looks drawn (mgbt.sim.appearance); colours and light above are theirs
      "table_extent", "surroundings", "distractors"   # only with the world options: mgbt.sim.world_json
    }

``rbox`` is the object's ground-truth rotated box in pixels (docs/conventions.md#rotated-boxes), null where it is
not labelled; ``visible_fraction`` and ``covered`` follow :mod:`mgbt.sim.labels`. A towel's
``id`` is its index j; its pixels carry instance id ``1000 + j``. Towel sizes are those of the
flat cloth; ``max_height`` and the wrinkle crests describe the draped surface.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.geometry.plane import Plane
from mgbt.sim.appearance import Appearance, apply_looks, draw_looks, looks_json
from mgbt.sim.labels import ObjectTruth, annotate
from mgbt.sim.render import TOWEL_ID0, RenderResult, render_scene
from mgbt.sim.scene import Scene
from mgbt.sim.scene_fields import round_json as _r

SCENE_SCHEMA = "mgbt.scene/v1"
DEFAULT_CLASS_NAMES = ("toothpaste", "box", "can", "covered_rectangle", "covered_cylinder")
#: the class of a towel's visible part (``label_towels``; not in the default class list)
TOWEL_CLASS = "towel"


@dataclass
class SynthFrame:
    """A rendered scene with its ground truth, ready for :func:`mgbt.frame.save_frame`.

    Attributes:
        scene: the scene.
        render: depth (noisy, NaN holes), clean depth, rgb, instance ids, normals.
        truth: per-object :class:`~mgbt.sim.labels.ObjectTruth`.
        gt_rboxes: (N, 5) float32, labelled objects in object order.
        gt_classes: (N,) int64.
        gt_objects: (N,) instance id of each row: object k -> k, towel j -> 1000 + j
            (towel rows only with ``label_towels``).
        plane: the true table plane, camera frame.
        scene_json: the ``scene`` dict (see the module docstring).
    """

    scene: Scene
    render: RenderResult
    truth: list[ObjectTruth]
    gt_rboxes: np.ndarray
    gt_classes: np.ndarray
    gt_objects: np.ndarray
    plane: Plane
    scene_json: dict

    @property
    def K(self) -> np.ndarray:
        return self.scene.camera.K

    @property
    def T_base_camera(self) -> np.ndarray:
        return self.scene.camera.T_base_camera

    def frame_arrays(self) -> dict:
        """Keyword arguments of :func:`mgbt.frame.save_frame`."""
        return {
            "depth": self.render.depth,
            "K": self.K,
            "rgb": self.render.rgb,
            "T_base_camera": self.T_base_camera,
            "gt_rboxes": self.gt_rboxes,
            "gt_classes": self.gt_classes,
            "instance_ids": self.render.instance_ids,
            "scene": self.scene_json,
        }

    def gbd(self, depth_range_m: float = 0.15) -> np.ndarray:
        """(H, W, 3) uint8 Green-Blue-Depth composite, exactly as the detector sees it."""
        from mgbt.perception.inputs import compose_input

        return compose_input(self.render.rgb, self.render.depth, self.K, "gbd", depth_range_m, plane=self.plane)

    def save(self, path: str | Path, compress_level: int = 6) -> Path:
        from mgbt.frame import save_frame

        return save_frame(path, **self.frame_arrays(), compress_level=compress_level)


def table_plane(scene: Scene) -> Plane:
    """The table z = 0 as a camera-frame :class:`Plane` (normal toward the camera)."""
    R = scene.camera.R_bc
    return Plane(normal=R[2, :].astype(np.float64).copy(), offset=float(scene.camera.position[2]))


def synthesize(
    scene: Scene,
    rng: np.random.Generator,
    *,
    noise: bool = True,
    class_names: Sequence[str] = DEFAULT_CLASS_NAMES,
    covered_visible_fraction: float = 1.0,
    towel_cell_m: float = 0.0025,
    sensor: str = "structured",
    appearance: Appearance | None = None,
    label_towels: bool = False,
) -> SynthFrame:
    """Render ``scene`` and build its ground truth and scene JSON.

    ``sensor`` is the depth-sensor model (:data:`mgbt.sim.render.SENSORS`), recorded in the
    scene JSON unless it is the default, so that default frames stay byte for byte as they
    were. (The camera preset is the data set's, in data.yaml: a frame's camera is its K and
    pose, and ``--camera d415_640`` with the default's tilt and sensor is the default's frame.)

    ``appearance`` (:mod:`mgbt.sim.appearance`; None or all off: the plain scenes, byte for byte)
    draws the scene's looks from their own generators, puts their colours and light into the
    scene (the frame's :attr:`SynthFrame.scene` and JSON) and records them under ``appearance``.
    ``label_towels`` adds a ``towel`` row per towel showing enough of itself
    (:func:`mgbt.sim.labels.visible_rbox` of its pixels), after the objects' rows; the class
    list must then name ``towel``. Distractors are never labelled.
    """
    looks = None
    if appearance is not None and appearance.on:
        looks = draw_looks(scene, appearance)
        scene = apply_looks(scene, looks)
    render = render_scene(scene, rng, noise=noise, cell=towel_cell_m, sensor=sensor, looks=looks)
    covers = [s.covers for s in render.geometry.towels]
    truth = annotate(scene, render.instance_ids, covers, covered_visible_fraction)
    names = list(class_names)
    idx = {n: i for i, n in enumerate(names)}
    rows, cls, objs = [], [], []
    for k, t in enumerate(truth):
        if t.label_class is None or t.rbox is None:
            continue
        if t.label_class not in idx:
            raise ValueError(f"class {t.label_class!r} is not in the class list {names}")
        rows.append(t.rbox)
        cls.append(idx[t.label_class])
        objs.append(k)
    towel_rows: dict[int, int] = {}
    if label_towels:
        if TOWEL_CLASS not in idx:
            raise ValueError(f"label_towels: class {TOWEL_CLASS!r} is not in the class list {names}")
        from mgbt.sim.labels import visible_rbox

        for j in range(len(scene.towels)):
            box = visible_rbox(render.instance_ids, TOWEL_ID0 + j)
            if box is not None:
                towel_rows[j] = len(rows)
                rows.append(box)
                cls.append(idx[TOWEL_CLASS])
                objs.append(TOWEL_ID0 + j)
    gt_rboxes = np.array(rows, np.float32).reshape(-1, 5)
    gt_classes = np.array(cls, np.int64)
    gt_objects = np.array(objs, np.int64)
    plane = table_plane(scene)
    bumps = bump_heights(scene, render, truth, plane)
    js = scene_json(scene, render, truth, names, [k for k in objs if k < TOWEL_ID0], plane, noise, bumps)
    if label_towels:  # keys only a towel-labelled frame has, so that other frames stay as they were
        for j, tw in enumerate(js["towels"]):
            row = towel_rows.get(j)
            tw.update(label_class=TOWEL_CLASS if row is not None else None, gt_index=row,
                      rbox=_r(rows[row], 3) if row is not None else None)
    if scene.distractors or scene.world is not None:
        from mgbt.sim.world_json import world_json

        js.update(world_json(scene, render.instance_ids))
    if sensor != "structured":  # after "noise", where a reader looks for how the depth was made
        keys = list(js)
        at = keys.index("noise") + 1
        js = {**{k: js[k] for k in keys[:at]}, "sensor": sensor, **{k: js[k] for k in keys[at:]}}
    if looks is not None:
        js["appearance"] = looks_json(looks)
    return SynthFrame(scene, render, truth, gt_rboxes, gt_classes, gt_objects, plane, js)


def bump_heights(scene: Scene, render: RenderResult, truth: list[ObjectTruth], plane: Plane) -> list[float | None]:
    """Per object under a towel: the 95th-percentile height above the table of the (clean)
    surface inside its projected footprint, i.e. how high its bump stands; None otherwise."""
    from mgbt.geometry.rbox import rbox_pixel_mask
    from mgbt.geometry.plane import height_map
    from mgbt.sim.labels import object_rbox

    out: list[float | None] = []
    hmap = None
    for o, t in zip(scene.objects, truth):
        if t.under_towel is None:
            out.append(None)
            continue
        box = t.rbox if t.rbox is not None else object_rbox(o, scene.camera)
        if box is None:
            out.append(None)
            continue
        if hmap is None:
            hmap = height_map(render.depth_clean, scene.camera.K, plane)
        ids = render.instance_ids  # towels only (distractors and the world have ids from 2000 on)
        m = rbox_pixel_mask(box, hmap.shape) & (ids >= TOWEL_ID0) & (ids < TOWEL_ID0 + len(scene.towels))
        out.append(float(np.percentile(hmap[m], 95)) if m.sum() >= 5 else None)
    return out


def scene_json(
    scene: Scene,
    render: RenderResult,
    truth: list[ObjectTruth],
    class_names: Sequence[str],
    gt_objects: Sequence[int],
    plane: Plane,
    noise: bool,
    bumps: Sequence[float | None] | None = None,
) -> dict:
    """The ``scene`` dict of a frame (schema in the module docstring)."""
    cam = scene.camera
    R = cam.R_bc
    Rt = R.T
    names = list(class_names)
    gt_row = {int(k): i for i, k in enumerate(gt_objects)}
    objects = []
    for k, (o, t) in enumerate(zip(scene.objects, truth)):
        objects.append(
            {
                "id": k,
                "class": o.cls,
                "class_id": names.index(o.cls) if o.cls in names else None,
                "shape": o.shape,
                "center": _r(cam.to_camera(o.center)),
                "rotation": _r(Rt @ o.rotation),
                "size": _r(o.size),
                "center_base": _r(o.center),
                "rotation_base": _r(o.rotation),
                "color": _r(o.color, 4),
                "in_view": t.in_view,
                "visible_fraction": _r(t.visible_fraction, 4),
                "pixels_visible": int(t.pixels_visible),
                "pixels_alone": int(t.pixels_alone),
                "under_towel": t.under_towel,
                "covered": t.covered,
                "label_class": t.label_class,
                "label_class_id": names.index(t.label_class) if t.label_class in names else None,
                "gt_index": gt_row.get(k),
                "rbox": _r(t.rbox, 3) if t.rbox is not None else None,
                "difficult": bool(t.difficult),
                "bump_height": None if bumps is None or bumps[k] is None else _r(bumps[k], 5),
            }
        )
    towels = []
    for j, (tw, surf) in enumerate(zip(scene.towels, render.geometry.towels)):
        c, s = math.cos(tw.yaw), math.sin(tw.yaw)
        rot_b = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        centre_b = np.array([tw.center[0], tw.center[1], 0.0])
        kept = surf.top[surf.keep]
        towels.append(
            {
                "id": j,
                "instance_id": TOWEL_ID0 + j,
                "center": _r(cam.to_camera(centre_b)),
                "rotation": _r(Rt @ rot_b),
                "center_base": _r(centre_b),
                "yaw_base_deg": _r(math.degrees(tw.yaw), 3),
                "size": _r(tw.size),
                "thickness": _r(tw.thickness),
                "color": _r(tw.color, 4),
                "covers": [int(k) for k in surf.covers],
                "folded": tw.fold is not None,
                "max_height": _r(float(kept.max()) if kept.size else 0.0),
                "wrinkles": [
                    {
                        "crest": _r(cam.to_camera(w["crest"].astype(np.float64)), 5) if len(w["crest"]) else [],
                        "height": _r(w["height"], 5),
                        "width": _r(w["width"], 5),
                    }
                    for w in surf.wrinkles
                ],
            }
        )
    js = {
        "schema": SCENE_SCHEMA,
        "kind": scene.kind,
        "seed": [int(s) for s in scene.seed],
        "hard_case": bool(scene.hard_case),
        "noise": bool(noise),
        "camera": _r(cam.to_json(), 8),
        "table": {
            "normal": _r(plane.normal, 8),
            "offset": _r(plane.offset, 8),
            "color": _r(scene.table_color, 4),
            "pattern": scene.table_pattern,
        },
        "light": _r(Rt @ np.asarray(scene.light, float)),
        "class_names": names,
        "objects": objects,
        "towels": towels,
    }
    json.dumps(js, allow_nan=False)  # fail here, not in save_frame, if something is not JSON
    return js
