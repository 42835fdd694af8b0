"""Frame files (schema ``mgbt.frame/v1``): read, validate, write; depth to points.

A frame is one RGB-D view of the table. On disk it is a compressed ``.npz`` with the
keys of docs/formats.md#frame; in memory it is a :class:`Frame` whose arrays have one
canonical dtype each and are read-only.

Everything here is numpy only (no torch, no open3d), so importing it is cheap.

Validation is the same for files (:func:`load_frame`), for in-memory arrays
(:func:`validate_arrays`, used by the simulator) and before writing
(:func:`save_frame`). Every problem raises :class:`~mgbt.errors.FrameError` with a
one-line message ``"<file>: <key>: <problem>"`` (file-level problems such as a
missing file omit the key).

Pixel convention (OpenCV): pixel ``(col, row)`` has its centre at image coordinates
``(u, v) = (col, row)``; the camera frame has x right, y down, z forward, metres.
"""

from __future__ import annotations

import json
import logging
import math
import os
import struct
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mgbt.atomic import atomic_open
from mgbt.errors import FrameError

__all__ = [
    "FRAME_SCHEMA",
    "KNOWN_KEYS",
    "MAX_SIDE",
    "MIN_SIDE",
    "Frame",
    "Cloud",
    "load_frame",
    "load_frame_bytes",
    "validate_arrays",
    "save_frame",
    "backproject",
    "depth_to_cloud",
    "frame_to_cloud",
    "project",
]

log = logging.getLogger(__name__)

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
)
_IMAGE_KEYS = ("depth", "rgb", "instance_ids")

#: Smallest and largest accepted image side, in pixels.
MIN_SIDE = 8
MAX_SIDE = 4096
#: Largest number of elements accepted in any non-image array (gt boxes, ...).
_MAX_ELEMENTS = 10_000_000
#: Largest known member, bytes once read (a 4096 x 4096 float64 depth is 128 MiB).
_MAX_MEMBER_BYTES = 256 * 2**20
#: Most ground-truth boxes in a frame: planning costs ~0.5 ms a box (50,000 took 26 s), so
#: a frame of millions would stall the planner for hours.
MAX_BOXES = 10_000

#: Median valid depth above this (metres) is taken for millimetres stored as metres.
MAX_MEDIAN_DEPTH_M = 20.0
#: Median valid depth below this (metres) is taken for a wrong depth_scale.
MIN_MEDIAN_DEPTH_M = 0.01

_RIGID_TOL = 1e-3  # orthonormality and det(R) = +1 of T_base_camera
_ROW_TOL = 1e-6  # last rows of K and T_base_camera
_MAX_COND_K = 1e12

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: What reading a damaged zip raises: zipfile reports a flipped flag bit, version or
#: compression method as NotImplementedError, an "encrypted" member as RuntimeError.
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError, struct.error)
_NPY_MAGIC = b"\x93NUMPY"


# --------------------------------------------------------------------------- errors


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _fail(source: str, key: str | None, problem: str) -> FrameError:
    """A FrameError with message ``"<source>: <key>: <problem>"``, on one line."""
    if key is None:
        return FrameError(_one_line(f"{source}: {problem}"))
    return FrameError(_one_line(f"{source}: {key}: {problem}"))


def _shape_str(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join(str(int(s)) for s in shape) + ("," if len(shape) == 1 else "") + ")"


# --------------------------------------------------------------------------- records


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
        warnings: one line per thing that was ignored (unknown keys).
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
    warnings: tuple[str, ...] = ()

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


@dataclass(frozen=True, eq=False)
class Cloud:
    """Camera-frame points of the valid pixels of a depth image, with their pixels.

    Attributes:
        points: ``(M, 3) float32`` camera-frame points, metres.
        pixels: ``(M,) int64`` flat index ``row * W + col`` of each point's pixel in the
            full-resolution image (also when the cloud was built with a stride).
        shape: ``(H, W)`` of the full-resolution image.
    """

    points: np.ndarray
    pixels: np.ndarray
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def index_map(self) -> np.ndarray:
        """``(H, W) int32``: the point index of each pixel, -1 where there is no point."""
        out = np.full(self.shape[0] * self.shape[1], -1, dtype=np.int32)
        out[self.pixels] = np.arange(self.pixels.shape[0], dtype=np.int32)
        return out.reshape(self.shape)

    def select_mask(self, mask: np.ndarray) -> np.ndarray:
        """``(K,) int64`` indices (ascending) of the points whose pixel is True in ``mask``.

        ``mask`` is ``(H, W)`` bool over the full-resolution image, e.g. a rasterised
        rotated box; this is how a 2D box selects its 3D points.
        """
        mask = np.asarray(mask)
        if mask.shape != tuple(self.shape):
            raise ValueError(f"mask shape {mask.shape} != cloud image shape {tuple(self.shape)}")
        return np.flatnonzero(mask.astype(bool, copy=False).ravel()[self.pixels]).astype(np.int64)

    def uv(self) -> np.ndarray:
        """``(M, 2) int64`` pixel ``(col, row)`` of each point."""
        width = self.shape[1]
        return np.stack([self.pixels % width, self.pixels // width], axis=1).astype(np.int64)


# --------------------------------------------------------------------------- validation


def _as_array(source: str, key: str, value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        return value
    try:
        return np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise _fail(source, key, f"not an array ({type(exc).__name__})") from None


def _dtype_str(arr: np.ndarray) -> str:
    return str(arr.dtype)


def _is_real_number(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "iuf"


def _is_integer(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "iu"


def _reject_object(source: str, key: str, arr: np.ndarray) -> None:
    if arr.dtype.hasobject:
        raise _fail(source, key, "holds Python objects (dtype object); refusing it")


def _check_image_size(source: str, key: str, shape: tuple[int, ...]) -> None:
    """The first two sides of an image shape within [MIN_SIDE, MAX_SIDE]."""
    if len(shape) < 2:
        return
    h, w = int(shape[0]), int(shape[1])
    if h > MAX_SIDE or w > MAX_SIDE:
        raise _fail(source, key, f"frame of {h}x{w} px (HxW) is too large; the limit is {MAX_SIDE} px a side")
    if h < MIN_SIDE or w < MIN_SIDE:
        raise _fail(source, key, f"frame of {h}x{w} px (HxW) is too small; at least {MIN_SIDE} px a side")


def _scalar_float(source: str, key: str, arr: np.ndarray) -> float:
    _reject_object(source, key, arr)
    if arr.shape not in ((), (1,)):
        raise _fail(source, key, f"expected a scalar, got shape {_shape_str(arr.shape)}")
    if not _is_real_number(arr):
        raise _fail(source, key, f"expected a number, got dtype {_dtype_str(arr)}")
    return float(arr.reshape(()))


def _median_f64(values: np.ndarray) -> float:
    """``np.median(values.astype(np.float64))`` of float32 ``values``, without the float64
    copy: the middle values are the same, averaged in float64 (half the time of a frame's
    validation went here)."""
    n = int(values.size)
    k = n // 2
    if n % 2:
        return float(np.partition(values, k)[k])
    part = np.partition(values, [k - 1, k])
    return float(np.mean(np.array([part[k - 1], part[k]], dtype=np.float64)))


def _validate_depth(source: str, depth: np.ndarray, scale_arr: np.ndarray | None) -> np.ndarray:
    """Depth in metres, float32, NaN for no reading.

    uint16 depth needs ``depth_scale``; a float depth given with ``depth_scale`` is
    multiplied by it as well (metres per unit, whatever the dtype).
    """
    _reject_object(source, "depth", depth)
    if depth.ndim != 2:
        raise _fail(source, "depth", f"expected shape (H, W), got {_shape_str(depth.shape)}")
    _check_image_size(source, "depth", depth.shape)
    kind = depth.dtype.kind
    is_u16 = depth.dtype == np.uint16
    if not (kind == "f" or is_u16):
        raise _fail(
            source, "depth", f"dtype {_dtype_str(depth)} not supported; use float32 metres or uint16 with depth_scale"
        )
    scale = None
    if scale_arr is not None:
        scale = _scalar_float(source, "depth_scale", scale_arr)
        if not (math.isfinite(scale) and scale > 0.0):
            raise _fail(source, "depth_scale", f"must be a positive finite number of metres per unit, got {scale!r}")
    elif is_u16:
        raise _fail(
            source, "depth_scale", "missing; uint16 depth needs depth_scale (metres per unit, e.g. 0.001 for RealSense)"
        )
    with np.errstate(all="ignore"):
        if scale is None and depth.dtype.itemsize <= 8:  # float16/32/64 -> float32: as through float64
            out = depth.astype(np.float32)
        else:
            out = (depth.astype(np.float64) * scale).astype(np.float32)
        ok = np.isfinite(out) & (out > 0)
        out[~ok] = np.nan
    valid = out[ok]
    if valid.size == 0:
        raise _fail(source, "depth", "no valid readings (every pixel is 0, NaN, inf or negative)")
    median = _median_f64(valid)
    if median > MAX_MEDIAN_DEPTH_M:
        raise _fail(
            source,
            "depth",
            f"median valid depth {median:.4g} m is implausible (> {MAX_MEDIAN_DEPTH_M:g} m): looks like millimetres "
            "stored as float metres; convert or pass uint16 with depth_scale",
        )
    if median < MIN_MEDIAN_DEPTH_M:
        raise _fail(
            source,
            "depth",
            f"median valid depth {median:.4g} m is implausibly small (< {MIN_MEDIAN_DEPTH_M:g} m); "
            "check depth_scale and the units of depth",
        )
    return out


def _validate_K(source: str, K: np.ndarray) -> np.ndarray:
    _reject_object(source, "K", K)
    if K.shape != (3, 3):
        raise _fail(source, "K", f"expected shape (3, 3), got {_shape_str(K.shape)}")
    if not _is_real_number(K):
        raise _fail(source, "K", f"dtype {_dtype_str(K)} not supported; expected float (or int)")
    out = K.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise _fail(source, "K", "holds non-finite values (NaN or inf)")
    if not np.allclose(out[2], (0.0, 0.0, 1.0), rtol=0.0, atol=_ROW_TOL):
        raise _fail(source, "K", f"last row must be (0, 0, 1), got {tuple(float(v) + 0.0 for v in out[2])}")
    fx, fy = float(out[0, 0]), float(out[1, 1])
    if not (fx > 0.0 and fy > 0.0):
        raise _fail(source, "K", f"focal lengths must be > 0, got fx={fx:g}, fy={fy:g}")
    det = float(np.linalg.det(out))
    with np.errstate(all="ignore"):
        try:
            cond = float(np.linalg.cond(out))
        except np.linalg.LinAlgError:
            cond = math.inf
    if det == 0.0 or not math.isfinite(cond) or cond > _MAX_COND_K:
        raise _fail(source, "K", f"not invertible (det={det:.3g})")
    return out


#: Field of view (degrees, each image axis) a depth camera can have. Outside it K is in
#: other units or for another image size, and plans would land metres off the table.
FOV_RANGE_DEG = (0.01, 170.0)


def _check_field_of_view(source: str, K: np.ndarray, hw: tuple[int, int]) -> None:
    h, w = hw
    fx, fy = float(K[0, 0]), float(K[1, 1])
    fov_x = math.degrees(2.0 * math.atan2(0.5 * w, fx))
    fov_y = math.degrees(2.0 * math.atan2(0.5 * h, fy))
    lo, hi = FOV_RANGE_DEG
    if not (lo <= fov_x <= hi and lo <= fov_y <= hi):
        raise _fail(
            source,
            "K",
            f"field of view {fov_x:.3g} x {fov_y:.3g} deg for a {w}x{h} depth image (fx={fx:g}, fy={fy:g}); "
            f"expected {lo:g}-{hi:g} deg: is K in pixels, for this image size?",
        )


def _validate_rgb(source: str, rgb: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    _reject_object(source, "rgb", rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise _fail(source, "rgb", f"expected shape (H, W, 3), got {_shape_str(rgb.shape)}")
    if rgb.dtype != np.uint8:
        raise _fail(source, "rgb", f"dtype {_dtype_str(rgb)} not supported; expected uint8 (0-255)")
    if tuple(rgb.shape[:2]) != hw:
        hint = " (transposed?)" if tuple(rgb.shape[:2]) == hw[::-1] else ""
        raise _fail(
            source,
            "rgb",
            f"size {rgb.shape[0]}x{rgb.shape[1]} (HxW) differs from depth {hw[0]}x{hw[1]} (HxW){hint}",
        )
    return np.array(rgb, dtype=np.uint8, copy=True)


def _validate_T(source: str, T: np.ndarray) -> np.ndarray:
    key = "T_base_camera"
    _reject_object(source, key, T)
    if T.shape != (4, 4):
        raise _fail(source, key, f"expected shape (4, 4), got {_shape_str(T.shape)}")
    if not _is_real_number(T):
        raise _fail(source, key, f"dtype {_dtype_str(T)} not supported; expected float")
    out = T.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise _fail(source, key, "holds non-finite values (NaN or inf)")
    if not np.allclose(out[3], (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=_ROW_TOL):
        raise _fail(source, key, f"last row must be (0, 0, 0, 1), got {tuple(float(v) + 0.0 for v in out[3])}")
    R = out[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if not err <= _RIGID_TOL:
        raise _fail(source, key, f"not a rigid transform: rotation is not orthonormal (max |R^T R - I| = {err:.3g})")
    det = float(np.linalg.det(R))
    if not abs(det - 1.0) <= _RIGID_TOL:
        raise _fail(source, key, f"not a rigid transform: det(R) = {det:.4g}, expected +1")
    return out


def _validate_rboxes(source: str, boxes: np.ndarray) -> np.ndarray:
    key = "gt_rboxes"
    _reject_object(source, key, boxes)
    if boxes.ndim != 2 or boxes.shape[1] != 5:
        raise _fail(source, key, f"expected shape (N, 5), got {_shape_str(boxes.shape)}")
    if boxes.shape[0] > MAX_BOXES:
        raise _fail(source, key, f"too many boxes ({boxes.shape[0]} > {MAX_BOXES})")
    if not _is_real_number(boxes):
        raise _fail(source, key, f"dtype {_dtype_str(boxes)} not supported; expected float")
    with np.errstate(all="ignore"):
        out = boxes.astype(np.float32)
    if not np.all(np.isfinite(out)):
        raise _fail(source, key, "holds non-finite values (NaN or inf, or beyond float32)")
    if np.any(out[:, 2:4] < 0):
        row = int(np.flatnonzero(np.any(out[:, 2:4] < 0, axis=1))[0])
        raise _fail(source, key, f"box {row}: length and width must be >= 0, got {out[row, 2]:g} x {out[row, 3]:g}")
    return out


def _validate_classes(source: str, classes: np.ndarray, boxes: np.ndarray | None) -> np.ndarray:
    key = "gt_classes"
    _reject_object(source, key, classes)
    if classes.ndim != 1:
        raise _fail(source, key, f"expected shape (N,), got {_shape_str(classes.shape)}")
    if not _is_integer(classes):
        raise _fail(source, key, f"dtype {_dtype_str(classes)} not supported; expected an integer dtype")
    if boxes is None:
        raise _fail(source, key, "given without gt_rboxes")
    if classes.shape[0] != boxes.shape[0]:
        raise _fail(source, key, f"length {classes.shape[0]} differs from gt_rboxes' {boxes.shape[0]}")
    if classes.size:
        lo, hi = int(classes.min()), int(classes.max())
        if lo < 0:
            raise _fail(source, key, f"class indices must be >= 0, got {lo}")
        if hi > np.iinfo(np.int64).max:
            raise _fail(source, key, f"class index {hi} out of range")
    return classes.astype(np.int64)


def _validate_instances(source: str, ids: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    key = "instance_ids"
    _reject_object(source, key, ids)
    if ids.ndim != 2:
        raise _fail(source, key, f"expected shape (H, W), got {_shape_str(ids.shape)}")
    if not _is_integer(ids):
        raise _fail(source, key, f"dtype {_dtype_str(ids)} not supported; expected int32")
    if tuple(ids.shape) != hw:
        raise _fail(source, key, f"size {ids.shape[0]}x{ids.shape[1]} (HxW) differs from depth {hw[0]}x{hw[1]} (HxW)")
    lo, hi = int(ids.min()), int(ids.max())
    if lo < -1 or hi > np.iinfo(np.int32).max:
        raise _fail(source, key, f"values must lie in [-1, {np.iinfo(np.int32).max}], got [{lo}, {hi}]")
    return ids.astype(np.int32)


def _validate_scene(source: str, scene: Any) -> dict:
    key = "scene"
    if isinstance(scene, Mapping):
        text = _scene_to_json(source, scene)
    else:
        arr = _as_array(source, key, scene)
        _reject_object(source, key, arr)
        if arr.ndim != 0 or arr.dtype.kind not in "US":
            raise _fail(
                source, key, f"expected a 0-d string holding JSON, got dtype {_dtype_str(arr)} shape {_shape_str(arr.shape)}"
            )
        value = arr.item()
        if isinstance(value, bytes):
            try:
                value = value.decode("utf-8")
            except UnicodeDecodeError:
                raise _fail(source, key, "bytes are not UTF-8") from None
        text = str(value)
    try:
        parsed = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(source, key, f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except (RecursionError, ValueError) as exc:
        raise _fail(source, key, f"not valid JSON ({type(exc).__name__})") from None
    if not isinstance(parsed, dict):
        raise _fail(source, key, f"JSON must be an object, got {type(parsed).__name__}")
    return parsed


def _scene_to_json(source: str, scene: Mapping) -> str:
    try:
        return json.dumps(scene, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError, RecursionError) as exc:
        raise _fail(source, "scene", f"not JSON-serialisable ({_one_line(str(exc))})") from None


def _readonly(arr: np.ndarray | None) -> np.ndarray | None:
    if arr is not None:
        arr.flags.writeable = False
    return arr


def _validate(arrays: Mapping[str, Any], source: str, unknown: list[str]) -> Frame:
    get: dict[str, Any] = {k: v for k, v in arrays.items() if k in KNOWN_KEYS and v is not None}
    for key in ("depth", "K"):
        if key not in get:
            raise _fail(source, key, "missing (required)")
    a = {k: (v if k == "scene" else _as_array(source, k, v)) for k, v in get.items()}
    depth = _validate_depth(source, a["depth"], a.get("depth_scale"))
    hw = (int(depth.shape[0]), int(depth.shape[1]))
    K = _validate_K(source, a["K"])
    _check_field_of_view(source, K, hw)
    rgb = _validate_rgb(source, a["rgb"], hw) if "rgb" in a else None
    T = _validate_T(source, a["T_base_camera"]) if "T_base_camera" in a else None
    boxes = _validate_rboxes(source, a["gt_rboxes"]) if "gt_rboxes" in a else None
    classes = _validate_classes(source, a["gt_classes"], boxes) if "gt_classes" in a else None
    ids = _validate_instances(source, a["instance_ids"], hw) if "instance_ids" in a else None
    scene = _validate_scene(source, a["scene"]) if "scene" in a else None
    warnings: tuple[str, ...] = ()
    if unknown:
        unknown = sorted(unknown)
        warnings = tuple(f"{source}: {k}: unknown key, ignored" for k in unknown)
        log.warning("%s: ignoring unknown keys: %s", source, ", ".join(unknown))
    return Frame(
        path=Path(source),
        depth=_readonly(depth),
        K=_readonly(K),
        rgb=_readonly(rgb),
        T_base_camera=_readonly(T),
        gt_rboxes=_readonly(boxes),
        gt_classes=_readonly(classes),
        instance_ids=_readonly(ids),
        scene=scene,
        warnings=warnings,
    )


def validate_arrays(arrays: Mapping[str, Any], source: str) -> Frame:
    """Check arrays against the frame table and build a :class:`Frame`.

    Args:
        arrays: key -> array, keys as in docs/formats.md#frame (``depth``, ``K`` required). A value
            of None counts as absent. ``scene`` may be a 0-d string or a dict.
        source: the name to put in error messages and in ``Frame.path``.

    Returns:
        A Frame with canonical dtypes; the inputs are copied, never modified.

    Raises:
        FrameError: on anything that breaks the table (one line, naming ``source`` and the key).
    """
    source = str(source)
    if not isinstance(arrays, Mapping):
        raise _fail(source, None, f"expected a mapping of key -> array, got {type(arrays).__name__}")
    unknown = [str(k) for k in arrays if k not in KNOWN_KEYS]
    return _validate(arrays, source, unknown)


# --------------------------------------------------------------------------- loading


def _read_member_header(zf: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    with zf.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fh)
    return tuple(int(s) for s in shape), np.dtype(dtype)


def _check_header(source: str, key: str, shape: tuple[int, ...], dtype: np.dtype, known: bool) -> None:
    """Cheap checks from a member's header, before its data is read."""
    if dtype.hasobject:
        raise _fail(source, key, "contains a pickled object; refusing to load")
    if not known:
        return
    nbytes = float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if nbytes > _MAX_MEMBER_BYTES:  # a few KB of zeros can declare GBs (a zip bomb)
        raise _fail(source, key, f"array of shape {_shape_str(shape)} and dtype {dtype} ({nbytes / 2**20:.0f} MiB) is too large")
    if key == "depth":
        _check_image_size(source, key, shape)
    if key in _IMAGE_KEYS:
        if len(shape) >= 2 and max(shape[0], shape[1]) > MAX_SIDE:
            raise _fail(
                source, key, f"image of {shape[0]}x{shape[1]} px (HxW) is too large; the limit is {MAX_SIDE} px a side"
            )
        if int(np.prod(shape, dtype=np.float64)) > MAX_SIDE * MAX_SIDE * 4:
            raise _fail(source, key, f"array of shape {_shape_str(shape)} is too large")
    elif int(np.prod(shape, dtype=np.float64)) > _MAX_ELEMENTS:
        raise _fail(source, key, f"array of shape {_shape_str(shape)} is too large")


def load_frame(path: str | os.PathLike[str]) -> Frame:
    """Read and validate a frame file (compressed or plain ``.npz``, schema ``mgbt.frame/v1``).

    Never unpickles. Reads every known key eagerly and closes the file. Unknown keys
    are not read; they are listed in ``Frame.warnings`` and logged once.

    Raises:
        FrameError: one line ``"<path>: <key>: <problem>"`` for any malformed input.
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise _fail(source, None, "no such file")
    if p.is_dir():
        raise _fail(source, None, "is a directory, not a frame file")
    if not p.is_file():
        raise _fail(source, None, "is not a regular file")
    # One file object for the whole read, closed here whatever happens: np.load(path) leaves
    # its own file open when the zip turns out corrupt.
    try:
        with open(p, "rb") as fh:
            arrays, unknown = _read_npz(fh, source)
    except OSError as exc:  # opening or the first read (zip reads report their own errors)
        raise _fail(source, None, f"cannot read ({exc.strerror or type(exc).__name__})") from None
    return _validate(arrays, source, unknown)


def load_frame_bytes(data: bytes | bytearray | memoryview, source: str = "frame.npz") -> Frame:
    """Read and validate a frame from the bytes of an npz file, as :func:`load_frame` reads
    a file (``mgbt serve`` gets frames this way): the same checks, the same one-line
    messages, with ``source`` in place of the path (and as ``Frame.path``).

    Raises:
        FrameError: one line ``"<source>: <key>: <problem>"`` for any malformed input.
    """
    import io

    source = str(source)
    arrays, unknown = _read_npz(io.BytesIO(data), source)
    return _validate(arrays, source, unknown)


def _read_npz(fh: Any, source: str) -> tuple[dict[str, np.ndarray], list[str]]:
    """The known arrays and the unknown keys of an npz file open at its start."""
    head = fh.read(8)
    if not head:
        raise _fail(source, None, "empty file, not an npz archive")
    if head.startswith(_NPY_MAGIC):
        raise _fail(source, None, "is a .npy file (one array), not an npz archive of named arrays")
    if head[:4] not in _ZIP_MAGIC:
        raise _fail(source, None, "not an npz archive (no zip signature)")

    try:
        fh.seek(0)
        z = np.load(fh, allow_pickle=False)
    except (*_ZIP_ERRORS, ValueError, KeyError) as exc:
        raise _fail(source, None, f"not a valid npz archive: truncated or corrupt zip ({_one_line(str(exc))})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):  # pragma: no cover - magic checked above
        raise _fail(source, None, "not an npz archive")

    arrays: dict[str, np.ndarray] = {}
    unknown: list[str] = []
    with z:
        try:
            members = z.zip.namelist()
        except Exception as exc:  # pragma: no cover - defensive
            raise _fail(source, None, f"corrupt zip directory ({type(exc).__name__})") from None
        for member in members:
            key = member[:-4] if member.endswith(".npy") else member
            known = key in KNOWN_KEYS
            try:
                shape, dtype = _read_member_header(z.zip, member)
            except (*_ZIP_ERRORS, ValueError, TypeError, SyntaxError) as exc:
                raise _fail(source, key, f"corrupt or not a numpy array ({_one_line(str(exc)) or type(exc).__name__})") from None
            _check_header(source, key, shape, dtype, known)
            if not known:
                unknown.append(key)
                continue
            try:
                arrays[key] = z[key]
            except ValueError as exc:
                if "pickle" in str(exc).lower():
                    raise _fail(source, key, "contains a pickled object; refusing to load") from None
                raise _fail(source, key, f"corrupt data ({_one_line(str(exc))})") from None
            except (*_ZIP_ERRORS, KeyError) as exc:
                raise _fail(source, key, f"corrupt data ({_one_line(str(exc)) or type(exc).__name__})") from None
    return arrays, unknown


# --------------------------------------------------------------------------- saving


def save_frame(
    path: str | os.PathLike[str],
    *,
    depth: np.ndarray,
    K: np.ndarray,
    rgb: np.ndarray | None = None,
    T_base_camera: np.ndarray | None = None,
    gt_rboxes: np.ndarray | None = None,
    gt_classes: np.ndarray | None = None,
    instance_ids: np.ndarray | None = None,
    scene: Mapping | str | None = None,
    depth_scale: float | None = None,
    compress_level: int = 6,
) -> Path:
    """Validate, then write a compressed frame file atomically; returns the path.

    ``compress_level`` is zlib's 0-9: data-set writers use 1 (4x faster, files ~12%
    larger); the default 6 is what ``numpy.savez_compressed`` uses.

    The file is written to a temporary file in the same directory, fsynced and
    renamed over ``path``, so a crash never leaves a half-written frame.

    Arrays are stored in their canonical dtypes (depth float32 with NaN for no reading,
    K float64, ...). With ``depth_scale``, an integer ``depth`` is stored raw (uint16)
    with the scale; a float ``depth`` is stored converted to metres. ``scene`` (a dict,
    or a string holding a JSON object) is stored as a 0-d unicode string of compact,
    key-sorted JSON. ``load_frame(save_frame(p, **a))`` equals ``validate_arrays(a, p)``
    array for array.

    Raises:
        FrameError: when the arrays break the frame table or the file cannot be written.
    """
    p = Path(path)
    source = str(path)
    given: dict[str, Any] = {
        "depth": depth,
        "K": K,
        "rgb": rgb,
        "T_base_camera": T_base_camera,
        "gt_rboxes": gt_rboxes,
        "gt_classes": gt_classes,
        "instance_ids": instance_ids,
        "scene": scene,
        "depth_scale": depth_scale,
    }
    frame = _validate(given, source, [])
    out: dict[str, np.ndarray] = {}
    raw_depth = _as_array(source, "depth", depth)
    if depth_scale is not None and raw_depth.dtype == np.uint16:
        out["depth"] = np.array(raw_depth, dtype=np.uint16, copy=True)
        out["depth_scale"] = np.asarray(float(np.asarray(depth_scale).reshape(())), dtype=np.float64)
    else:
        out["depth"] = frame.depth
    out["K"] = frame.K
    for key in ("rgb", "T_base_camera", "gt_rboxes", "gt_classes", "instance_ids"):
        value = getattr(frame, key)
        if value is not None:
            out[key] = value
    if frame.scene is not None:
        out["scene"] = np.asarray(_scene_to_json(source, frame.scene), dtype=np.str_)
    _atomic_savez(p, source, out, compress_level)
    return p


def _write_npz(fh, arrays: Mapping[str, np.ndarray], compress_level: int) -> None:
    """``numpy.savez_compressed`` with a chosen zlib level (numpy offers none)."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compress_level) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def _atomic_savez(p: Path, source: str, arrays: Mapping[str, np.ndarray], compress_level: int = 6) -> None:
    try:
        with atomic_open(p) as fh:
            _write_npz(fh, arrays, compress_level)
    except OSError as exc:
        raise _fail(source, None, f"cannot write ({exc.strerror or type(exc).__name__})") from None


# --------------------------------------------------------------------------- geometry


def _check_K_arg(K: np.ndarray) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got {K.shape}")
    return K


def _rays(K: np.ndarray, cols: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-pixel ray coefficients: point = (ax, ay, 1) * z, for the grid rows x cols."""
    Ki = np.linalg.inv(K)
    u = cols.astype(np.float64)[None, :]
    v = rows.astype(np.float64)[:, None]
    w = Ki[2, 0] * u + Ki[2, 1] * v + Ki[2, 2]  # 1 for a proper K (last row 0, 0, 1)
    ax = (Ki[0, 0] * u + Ki[0, 1] * v + Ki[0, 2]) / w
    ay = (Ki[1, 0] * u + Ki[1, 1] * v + Ki[1, 2]) / w
    return ax, ay


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame point of every pixel.

    Args:
        depth: ``(H, W)`` metres; 0, negative, NaN or inf mean no reading.
        K: ``(3, 3)`` intrinsics.

    Returns:
        ``(H, W, 3) float32`` points ``(x, y, z)`` (OpenCV: x right, y down, z forward),
        with ``z == depth``; all three NaN where there is no reading.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    K = _check_K_arg(K)
    h, w = depth.shape
    z = depth.astype(np.float64)
    with np.errstate(invalid="ignore"):
        z[~(np.isfinite(z) & (z > 0))] = np.nan
    ax, ay = _rays(K, np.arange(w), np.arange(h))
    out = np.empty((h, w, 3), dtype=np.float32)
    out[..., 0] = ax * z
    out[..., 1] = ay * z
    out[..., 2] = z
    return out


def depth_to_cloud(depth: np.ndarray, K: np.ndarray, stride: int = 1) -> Cloud:
    """The :class:`Cloud` of the valid pixels of ``depth`` on a ``stride`` grid.

    Pixels ``(row, col)`` with ``row % stride == 0 and col % stride == 0`` are used;
    ``Cloud.pixels`` index the full-resolution image, so masks of full size still work.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    stride = int(stride)
    K = _check_K_arg(K)
    h, w = depth.shape
    rows = np.arange(0, h, stride)
    cols = np.arange(0, w, stride)
    z = depth[::stride, ::stride].astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z > 0)
    ax, ay = _rays(K, cols, rows)
    zv = z[valid]
    pts = np.empty((zv.shape[0], 3), dtype=np.float32)
    pts[:, 0] = np.broadcast_to(ax, z.shape)[valid] * zv
    pts[:, 1] = np.broadcast_to(ay, z.shape)[valid] * zv
    pts[:, 2] = zv
    pixels = (rows[:, None].astype(np.int64) * w + cols[None, :].astype(np.int64))[valid]
    pts.flags.writeable = False
    pixels.flags.writeable = False
    return Cloud(points=pts, pixels=pixels, shape=(int(h), int(w)))


def frame_to_cloud(frame: Frame, stride: int = 1) -> Cloud:
    """The :class:`Cloud` of a frame's valid pixels (see :func:`depth_to_cloud`)."""
    return depth_to_cloud(frame.depth, frame.K, stride=stride)


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates ``(u, v) = (col, row)`` of camera-frame points.

    Args:
        points: ``(..., 3)`` camera-frame points.
        K: ``(3, 3)`` intrinsics.

    Returns:
        ``(..., 2) float64``; NaN for points with ``z <= 0`` or non-finite coordinates.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[-1:] != (3,):
        raise ValueError(f"points must be (..., 3), got {pts.shape}")
    K = _check_K_arg(K)
    q = pts @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = q[..., :2] / q[..., 2:3]
        bad = ~(pts[..., 2] > 0) | ~np.all(np.isfinite(uv), axis=-1)
    uv[bad] = np.nan
    return uv
