"""Frame validation: every array of a frame checked against the frame table (docs/formats.md#frame).

The same checks for files (:func:`mgbt.frame.npz.load_frame`), for in-memory arrays
(:func:`validate_arrays`, used by the simulator) and before writing
(:func:`mgbt.frame.npz.save_frame`). Every problem raises :class:`~mgbt.errors.FrameError`
with a one-line message ``"<file>: <key>: <problem>"`` (file-level problems such as a
missing file omit the key).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mgbt.errors import FrameError, one_line
from mgbt.frame.record import KNOWN_KEYS, Frame

__all__ = ["FOV_RANGE_DEG", "MAX_BOXES", "MAX_SIDE", "MIN_SIDE", "validate_arrays"]

# The warnings keep the logger name of the frame module, which users filter on.
log = logging.getLogger("mgbt.frame")

#: Smallest and largest accepted image side, in pixels.
MIN_SIDE = 8
MAX_SIDE = 4096
#: Largest number of elements accepted in any non-image array (gt boxes, ...).
MAX_ELEMENTS = 10_000_000
#: Largest known member, bytes once read (a 4096 x 4096 float64 depth is 128 MiB).
MAX_MEMBER_BYTES = 256 * 2**20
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


# --------------------------------------------------------------------------- errors


def fail(source: str, key: str | None, problem: str) -> FrameError:
    """A FrameError with message ``"<source>: <key>: <problem>"``, on one line."""
    if key is None:
        return FrameError(one_line(f"{source}: {problem}"))
    return FrameError(one_line(f"{source}: {key}: {problem}"))


def shape_str(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join(str(int(s)) for s in shape) + ("," if len(shape) == 1 else "") + ")"


# --------------------------------------------------------------------------- checks


def as_array(source: str, key: str, value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        return value
    try:
        return np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise fail(source, key, f"not an array ({type(exc).__name__})") from None


def _dtype_str(arr: np.ndarray) -> str:
    return str(arr.dtype)


def _is_real_number(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "iuf"


def _is_integer(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "iu"


def _reject_object(source: str, key: str, arr: np.ndarray) -> None:
    if arr.dtype.hasobject:
        raise fail(source, key, "holds Python objects (dtype object); refusing it")


def check_image_size(source: str, key: str, shape: tuple[int, ...]) -> None:
    """The first two sides of an image shape within [MIN_SIDE, MAX_SIDE]."""
    if len(shape) < 2:
        return
    h, w = int(shape[0]), int(shape[1])
    if h > MAX_SIDE or w > MAX_SIDE:
        raise fail(source, key, f"frame of {h}x{w} px (HxW) is too large; the limit is {MAX_SIDE} px a side")
    if h < MIN_SIDE or w < MIN_SIDE:
        raise fail(source, key, f"frame of {h}x{w} px (HxW) is too small; at least {MIN_SIDE} px a side")


def _scalar_float(source: str, key: str, arr: np.ndarray) -> float:
    _reject_object(source, key, arr)
    if arr.shape not in ((), (1,)):
        raise fail(source, key, f"expected a scalar, got shape {shape_str(arr.shape)}")
    if not _is_real_number(arr):
        raise fail(source, key, f"expected a number, got dtype {_dtype_str(arr)}")
    return float(arr.reshape(()))


def median_f64(values: np.ndarray) -> float:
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
        raise fail(source, "depth", f"expected shape (H, W), got {shape_str(depth.shape)}")
    check_image_size(source, "depth", depth.shape)
    kind = depth.dtype.kind
    is_u16 = depth.dtype == np.uint16
    if not (kind == "f" or is_u16):
        raise fail(
            source, "depth", f"dtype {_dtype_str(depth)} not supported; use float32 metres or uint16 with depth_scale"
        )
    scale = None
    if scale_arr is not None:
        scale = _scalar_float(source, "depth_scale", scale_arr)
        if not (math.isfinite(scale) and scale > 0.0):
            raise fail(source, "depth_scale", f"must be a positive finite number of metres per unit, got {scale!r}")
    elif is_u16:
        raise fail(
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
        raise fail(source, "depth", "no valid readings (every pixel is 0, NaN, inf or negative)")
    median = median_f64(valid)
    if median > MAX_MEDIAN_DEPTH_M:
        raise fail(
            source,
            "depth",
            f"median valid depth {median:.4g} m is implausible (> {MAX_MEDIAN_DEPTH_M:g} m): looks like millimetres "
            "stored as float metres; convert or pass uint16 with depth_scale",
        )
    if median < MIN_MEDIAN_DEPTH_M:
        raise fail(
            source,
            "depth",
            f"median valid depth {median:.4g} m is implausibly small (< {MIN_MEDIAN_DEPTH_M:g} m); "
            "check depth_scale and the units of depth",
        )
    return out


def _validate_K(source: str, K: np.ndarray) -> np.ndarray:
    _reject_object(source, "K", K)
    if K.shape != (3, 3):
        raise fail(source, "K", f"expected shape (3, 3), got {shape_str(K.shape)}")
    if not _is_real_number(K):
        raise fail(source, "K", f"dtype {_dtype_str(K)} not supported; expected float (or int)")
    out = K.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise fail(source, "K", "holds non-finite values (NaN or inf)")
    if not np.allclose(out[2], (0.0, 0.0, 1.0), rtol=0.0, atol=_ROW_TOL):
        raise fail(source, "K", f"last row must be (0, 0, 1), got {tuple(float(v) + 0.0 for v in out[2])}")
    fx, fy = float(out[0, 0]), float(out[1, 1])
    if not (fx > 0.0 and fy > 0.0):
        raise fail(source, "K", f"focal lengths must be > 0, got fx={fx:g}, fy={fy:g}")
    det = float(np.linalg.det(out))
    with np.errstate(all="ignore"):
        try:
            cond = float(np.linalg.cond(out))
        except np.linalg.LinAlgError:
            cond = math.inf
    if det == 0.0 or not math.isfinite(cond) or cond > _MAX_COND_K:
        raise fail(source, "K", f"not invertible (det={det:.3g})")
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
        raise fail(
            source,
            "K",
            f"field of view {fov_x:.3g} x {fov_y:.3g} deg for a {w}x{h} depth image (fx={fx:g}, fy={fy:g}); "
            f"expected {lo:g}-{hi:g} deg: is K in pixels, for this image size?",
        )


def _check_principal_point(source: str, K: np.ndarray, hw: tuple[int, int]) -> tuple[str, ...]:
    """The optical axis (cx, cy) meets a whole camera image near its middle. Near its edge or
    beyond, the frame is a crop (planned as it is: the geometry holds) or K is for another image
    size (a 640x480 K on 320x240 depth puts it at the corner; plans land off): a warning, never
    an error."""
    h, w = hw
    cx, cy = float(K[0, 2]), float(K[1, 2])
    where = f"principal point ({cx:g}, {cy:g}) for a {w}x{h} depth image"
    if not (0.15 * w <= cx <= 0.85 * w and 0.15 * h <= cy <= 0.85 * h):
        line = f"{source}: K: {where} lies at its edge or outside: a crop, or K for another image size?"
        log.warning("%s", line)
        return (line,)
    return ()


def _validate_rgb(source: str, rgb: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    _reject_object(source, "rgb", rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise fail(source, "rgb", f"expected shape (H, W, 3), got {shape_str(rgb.shape)}")
    if rgb.dtype != np.uint8:
        raise fail(source, "rgb", f"dtype {_dtype_str(rgb)} not supported; expected uint8 (0-255)")
    if tuple(rgb.shape[:2]) != hw:
        hint = " (transposed?)" if tuple(rgb.shape[:2]) == hw[::-1] else ""
        raise fail(
            source,
            "rgb",
            f"size {rgb.shape[0]}x{rgb.shape[1]} (HxW) differs from depth {hw[0]}x{hw[1]} (HxW){hint}",
        )
    return np.array(rgb, dtype=np.uint8, copy=True)


def _validate_T(source: str, T: np.ndarray) -> np.ndarray:
    key = "T_base_camera"
    _reject_object(source, key, T)
    if T.shape != (4, 4):
        raise fail(source, key, f"expected shape (4, 4), got {shape_str(T.shape)}")
    if not _is_real_number(T):
        raise fail(source, key, f"dtype {_dtype_str(T)} not supported; expected float")
    out = T.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise fail(source, key, "holds non-finite values (NaN or inf)")
    if not np.allclose(out[3], (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=_ROW_TOL):
        raise fail(source, key, f"last row must be (0, 0, 0, 1), got {tuple(float(v) + 0.0 for v in out[3])}")
    R = out[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if not err <= _RIGID_TOL:
        raise fail(source, key, f"not a rigid transform: rotation is not orthonormal (max |R^T R - I| = {err:.3g})")
    det = float(np.linalg.det(R))
    if not abs(det - 1.0) <= _RIGID_TOL:
        raise fail(source, key, f"not a rigid transform: det(R) = {det:.4g}, expected +1")
    return out


def _validate_rboxes(source: str, boxes: np.ndarray) -> np.ndarray:
    key = "gt_rboxes"
    _reject_object(source, key, boxes)
    if boxes.ndim != 2 or boxes.shape[1] != 5:
        raise fail(source, key, f"expected shape (N, 5), got {shape_str(boxes.shape)}")
    if boxes.shape[0] > MAX_BOXES:
        raise fail(source, key, f"too many boxes ({boxes.shape[0]} > {MAX_BOXES})")
    if not _is_real_number(boxes):
        raise fail(source, key, f"dtype {_dtype_str(boxes)} not supported; expected float")
    with np.errstate(all="ignore"):
        out = boxes.astype(np.float32)
    if not np.all(np.isfinite(out)):
        raise fail(source, key, "holds non-finite values (NaN or inf, or beyond float32)")
    if np.any(out[:, 2:4] < 0):
        row = int(np.flatnonzero(np.any(out[:, 2:4] < 0, axis=1))[0])
        raise fail(source, key, f"box {row}: length and width must be >= 0, got {out[row, 2]:g} x {out[row, 3]:g}")
    return out


def _validate_classes(source: str, classes: np.ndarray, boxes: np.ndarray | None) -> np.ndarray:
    key = "gt_classes"
    _reject_object(source, key, classes)
    if classes.ndim != 1:
        raise fail(source, key, f"expected shape (N,), got {shape_str(classes.shape)}")
    if not _is_integer(classes):
        raise fail(source, key, f"dtype {_dtype_str(classes)} not supported; expected an integer dtype")
    if boxes is None:
        raise fail(source, key, "given without gt_rboxes")
    if classes.shape[0] != boxes.shape[0]:
        raise fail(source, key, f"length {classes.shape[0]} differs from gt_rboxes' {boxes.shape[0]}")
    if classes.size:
        lo, hi = int(classes.min()), int(classes.max())
        if lo < 0:
            raise fail(source, key, f"class indices must be >= 0, got {lo}")
        if hi > np.iinfo(np.int64).max:
            raise fail(source, key, f"class index {hi} out of range")
    return classes.astype(np.int64)


def _validate_instances(source: str, ids: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    key = "instance_ids"
    _reject_object(source, key, ids)
    if ids.ndim != 2:
        raise fail(source, key, f"expected shape (H, W), got {shape_str(ids.shape)}")
    if not _is_integer(ids):
        raise fail(source, key, f"dtype {_dtype_str(ids)} not supported; expected int32")
    if tuple(ids.shape) != hw:
        raise fail(source, key, f"size {ids.shape[0]}x{ids.shape[1]} (HxW) differs from depth {hw[0]}x{hw[1]} (HxW)")
    lo, hi = int(ids.min()), int(ids.max())
    if lo < -1 or hi > np.iinfo(np.int32).max:
        raise fail(source, key, f"values must lie in [-1, {np.iinfo(np.int32).max}], got [{lo}, {hi}]")
    return ids.astype(np.int32)


def _validate_mask(source: str, mask: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    key = "mask"
    _reject_object(source, key, mask)
    if mask.ndim != 2:
        raise fail(source, key, f"expected shape (H, W), got {shape_str(mask.shape)}")
    if mask.dtype != bool and not _is_integer(mask):
        raise fail(source, key, f"dtype {_dtype_str(mask)} not supported; expected bool or uint8 (nonzero: workspace)")
    if tuple(mask.shape) != hw:
        raise fail(source, key, f"size {mask.shape[0]}x{mask.shape[1]} (HxW) differs from depth {hw[0]}x{hw[1]} (HxW)")
    out = mask.astype(bool)
    if not out.any():
        raise fail(source, key, "holds no pixel: the workspace is empty")
    return out


def _validate_scene(source: str, scene: Any) -> dict:
    key = "scene"
    if isinstance(scene, Mapping):
        text = scene_to_json(source, scene)
    else:
        arr = as_array(source, key, scene)
        _reject_object(source, key, arr)
        if arr.ndim != 0 or arr.dtype.kind not in "US":
            raise fail(
                source, key, f"expected a 0-d string holding JSON, got dtype {_dtype_str(arr)} shape {shape_str(arr.shape)}"
            )
        value = arr.item()
        if isinstance(value, bytes):
            try:
                value = value.decode("utf-8")
            except UnicodeDecodeError:
                raise fail(source, key, "bytes are not UTF-8") from None
        text = str(value)
    try:
        parsed = json.loads(text)
    except json.JSONDecodeError as exc:
        raise fail(source, key, f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except (RecursionError, ValueError) as exc:
        raise fail(source, key, f"not valid JSON ({type(exc).__name__})") from None
    if not isinstance(parsed, dict):
        raise fail(source, key, f"JSON must be an object, got {type(parsed).__name__}")
    return parsed


def scene_to_json(source: str, scene: Mapping) -> str:
    try:
        return json.dumps(scene, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError, RecursionError) as exc:
        raise fail(source, "scene", f"not JSON-serialisable ({one_line(str(exc))})") from None


def _readonly(arr: np.ndarray | None) -> np.ndarray | None:
    if arr is not None:
        arr.flags.writeable = False
    return arr


def validate(arrays: Mapping[str, Any], source: str, unknown: list[str]) -> Frame:
    get: dict[str, Any] = {k: v for k, v in arrays.items() if k in KNOWN_KEYS and v is not None}
    for key in ("depth", "K"):
        if key not in get:
            raise fail(source, key, "missing (required)")
    a = {k: (v if k == "scene" else as_array(source, k, v)) for k, v in get.items()}
    depth = _validate_depth(source, a["depth"], a.get("depth_scale"))
    hw = (int(depth.shape[0]), int(depth.shape[1]))
    K = _validate_K(source, a["K"])
    _check_field_of_view(source, K, hw)
    warnings: tuple[str, ...] = _check_principal_point(source, K, hw)
    rgb = _validate_rgb(source, a["rgb"], hw) if "rgb" in a else None
    T = _validate_T(source, a["T_base_camera"]) if "T_base_camera" in a else None
    boxes = _validate_rboxes(source, a["gt_rboxes"]) if "gt_rboxes" in a else None
    classes = _validate_classes(source, a["gt_classes"], boxes) if "gt_classes" in a else None
    ids = _validate_instances(source, a["instance_ids"], hw) if "instance_ids" in a else None
    scene = _validate_scene(source, a["scene"]) if "scene" in a else None
    mask = _validate_mask(source, a["mask"], hw) if "mask" in a else None
    if unknown:
        unknown = sorted(unknown)
        warnings += tuple(f"{source}: {k}: unknown key, ignored" for k in unknown)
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
        mask=_readonly(mask),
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
        raise fail(source, None, f"expected a mapping of key -> array, got {type(arrays).__name__}")
    unknown = [str(k) for k in arrays if k not in KNOWN_KEYS]
    return validate(arrays, source, unknown)

