"""A corpus of malformed frame files, built programmatically, plus a small good frame.

Used by ``tests/test_frame.py`` and by the CLI tests (``mgbt plan`` must turn each of
these into one line on stderr and exit code 2)::

    from tests.badframes import build_bad_frames, build_good_frame
    for bad in build_bad_frames(tmp_path):
        ...  # bad.path fails to load; the message contains bad.path.name and bad.expected

Every file is written with plain ``np.savez`` / ``zipfile`` so that the corpus does not
depend on the code under test. Building the whole corpus takes well under a second.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

GOOD_H, GOOD_W = 48, 64  # a 64x48 (WxH) frame
TABLE_DEPTH_M = 0.7
BOX_TOP_M = 0.65


@dataclass(frozen=True)
class BadFrame:
    """One malformed frame file.

    Attributes:
        name: short identifier of the case (also the file stem).
        path: where it was written (for ``missing_file``, a path that does not exist).
        expected: a substring the one-line error message must contain (usually
            ``"<key>: <start of the problem>"``).
    """

    name: str
    path: Path
    expected: str


def good_intrinsics(h: int = GOOD_H, w: int = GOOD_W) -> np.ndarray:
    f = 1.1 * w
    return np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]], dtype=np.float64)


def good_arrays(h: int = GOOD_H, w: int = GOOD_W) -> dict[str, Any]:
    """The arrays of a small valid frame: a table at 0.7 m with a box on it.

    The box covers rows 16..31, cols 20..43 (top at 0.65 m); there are a few pixels
    with no reading (0) in the top-left corner. All optional keys are present.
    """
    depth = np.full((h, w), TABLE_DEPTH_M, dtype=np.float32)
    rows = slice(h // 3, 2 * h // 3)
    cols = slice(w * 5 // 16, w * 11 // 16)
    depth[rows, cols] = BOX_TOP_M
    depth[:2, :3] = 0.0  # no reading
    # a slight slope so not every table pixel is equal
    depth += (np.arange(w, dtype=np.float32)[None, :] * 1e-4).astype(np.float32)
    depth[:2, :3] = 0.0
    rgb = np.zeros((h, w, 3), dtype=np.uint8)
    rgb[...] = (120, 110, 100)
    rgb[rows, cols] = (200, 30, 30)
    ids = np.full((h, w), -1, dtype=np.int32)
    ids[rows, cols] = 0
    cy = (rows.start + rows.stop - 1) / 2
    cx = (cols.start + cols.stop - 1) / 2
    boxes = np.array([[cx, cy, cols.stop - cols.start, rows.stop - rows.start, 0.0]], dtype=np.float32)
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]  # looking straight down
    T[:3, 3] = [0.5, 0.0, 0.9]
    scene = {
        "objects": [{"kind": "box", "class": 1, "covered": False, "visible_fraction": 1.0, "size": [0.1, 0.06, 0.05]}],
        "towels": [],
    }
    return {
        "depth": depth,
        "K": good_intrinsics(h, w),
        "rgb": rgb,
        "T_base_camera": T,
        "gt_rboxes": boxes,
        "gt_classes": np.array([1], dtype=np.int64),
        "instance_ids": ids,
        "scene": np.asarray(json.dumps(scene, sort_keys=True, separators=(",", ":"))),
    }


def write_npz(path: Path, arrays: dict[str, Any], *, compressed: bool = True) -> Path:
    """Write arrays as-is (no validation); object arrays are pickled as numpy does."""
    path = Path(path)
    with open(path, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)
    return path


def build_good_frame(path: Path, **overrides: Any) -> Path:
    """Write a small valid frame (see :func:`good_arrays`) to ``path``; returns it.

    ``overrides`` replace keys (or add unknown ones); a value of None removes the key.
    """
    arrays = good_arrays()
    for key, value in overrides.items():
        if value is None:
            arrays.pop(key, None)
        else:
            arrays[key] = value
    return write_npz(Path(path), arrays)


def _write_huge_depth(path: Path, h: int, w: int) -> None:
    """A valid npz with a (h, w) uint16 zero depth, streamed so memory stays small."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<u2", "fortran_order": False, "shape": (h, w)})
    chunk = bytes(2 * w * 256)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        with zf.open("depth.npy", "w", force_zip64=True) as fh:
            fh.write(header.getvalue())  # magic + header
            left = 2 * h * w
            while left > 0:
                n = min(left, len(chunk))
                fh.write(chunk[:n])
                left -= n
        for key, value in (("K", good_intrinsics(h, w)), ("depth_scale", np.asarray(0.001))):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(value), allow_pickle=False)
            zf.writestr(f"{key}.npy", buf.getvalue())


def build_bad_frames(directory: Path) -> list[BadFrame]:
    """Write every malformed case into ``directory`` (created if needed); return them all."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out: list[BadFrame] = []
    H, W = GOOD_H, GOOD_W

    def add(name: str, expected: str, make: Callable[[Path], Any] | None = None, *, suffix: str = ".npz") -> None:
        path = d / f"{name}{suffix}"
        if make is not None:
            make(path)
        out.append(BadFrame(name, path, expected))

    def case(name: str, expected: str, **overrides: Any) -> None:
        add(name, expected, lambda p: build_good_frame(p, **overrides))

    def with_depth(value: Any) -> dict[str, Any]:
        # a depth of another dtype/shape; rgb/instance_ids dropped so only depth is wrong
        return {"depth": value, "rgb": None, "instance_ids": None}

    good = good_arrays()

    # ---- the file itself
    add("missing_file", "no such file")
    add("a_directory", "is a directory", lambda p: p.mkdir(exist_ok=True))
    add("empty_file", "empty file", lambda p: p.write_bytes(b""))
    add("text_file", "not an npz archive", lambda p: p.write_text("depth,K\n0.7,500\n"))
    add("random_bytes", "not an npz archive", lambda p: p.write_bytes(np.random.default_rng(0).bytes(4096)))
    add("random_bytes_zip_magic", "not a valid npz archive",
        lambda p: p.write_bytes(b"PK\x03\x04" + np.random.default_rng(1).bytes(4096)))

    def npy_renamed(p: Path) -> None:
        with open(p, "wb") as fh:
            np.save(fh, good["depth"])

    add("npy_renamed", ".npy file", npy_renamed)

    def truncated(p: Path) -> None:
        build_good_frame(p)
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2])

    add("truncated", "truncated or corrupt", truncated)

    def corrupt_member(p: Path) -> None:
        build_good_frame(p)
        data = bytearray(p.read_bytes())
        with zipfile.ZipFile(p) as zf:
            info = zf.getinfo("depth.npy")
        name_len = len(info.filename.encode())
        local_extra = int.from_bytes(data[info.header_offset + 28 : info.header_offset + 30], "little")
        start = info.header_offset + 30 + name_len + local_extra
        for i in range(start + 4, start + info.compress_size - 4):
            data[i] ^= 0x5A
        p.write_bytes(bytes(data))

    add("corrupt_member", "depth: corrupt", corrupt_member)

    def not_npy_member(p: Path) -> None:
        build_good_frame(p)
        with zipfile.ZipFile(p, "a") as zf:
            zf.writestr("K2.npy", b"this is not an array")

    add("member_not_npy", "K2: corrupt or not a numpy array", not_npy_member)

    def patched_central_directory(offset: int, value: bytes) -> Callable[[Path], None]:
        """A good frame whose first central-directory entry has ``value`` at ``offset``."""

        def make(p: Path) -> None:
            build_good_frame(p)
            data = bytearray(p.read_bytes())
            at = data.rfind(b"PK\x01\x02", 0, data.rfind(b"PK\x05\x06"))
            while data.rfind(b"PK\x01\x02", 0, at) >= 0:
                at = data.rfind(b"PK\x01\x02", 0, at)
            data[at + offset : at + offset + len(value)] = value
            p.write_bytes(bytes(data))

        return make

    # zipfile raises NotImplementedError / RuntimeError for these, not BadZipFile
    add("zip_unknown_compression", "depth: corrupt or not a numpy array", patched_central_directory(10, (99).to_bytes(2, "little")))
    add("zip_encrypted_flag", "depth: corrupt or not a numpy array", patched_central_directory(8, (1).to_bytes(2, "little")))
    add("zip_needs_version_99", "not a valid npz archive", patched_central_directory(6, (990).to_bytes(2, "little")))

    # ---- pickles
    obj = np.empty(1, dtype=object)
    obj[0] = {"evil": True}
    case("pickled_depth", "depth: contains a pickled object", depth=obj)
    case("pickled_scene", "scene: contains a pickled object", scene=np.array({"a": 1}, dtype=object))
    case("pickled_unknown_key", "extra: contains a pickled object", extra=obj)

    # ---- required keys
    case("missing_depth", "depth: missing", depth=None)
    case("missing_K", "K: missing", K=None)
    add("empty_npz", "depth: missing", lambda p: write_npz(p, {}))

    # ---- depth: shape, dtype, scale
    case("depth_3d", "depth: expected shape (H, W)", **with_depth(good["depth"][..., None]))
    case("depth_1d", "depth: expected shape (H, W)", **with_depth(good["depth"].ravel()))
    case("depth_0d", "depth: expected shape (H, W)", **with_depth(np.float32(0.7)))
    case("depth_empty", "depth: frame of 0x0 px", **with_depth(np.zeros((0, 0), np.float32)))
    case("depth_int32", "depth: dtype int32", **with_depth((good["depth"] * 1000).astype(np.int32)))
    case("depth_bool", "depth: dtype bool", **with_depth(good["depth"] > 0))
    case("depth_complex", "depth: dtype complex", **with_depth(good["depth"].astype(np.complex64)))
    case("depth_string", "depth: dtype <U", **with_depth(np.full((H, W), "0.7")))
    mm16 = np.round(good["depth"] * 1000).astype(np.uint16)
    case("uint16_no_scale", "depth_scale: missing", depth=mm16)
    case("depth_scale_zero", "depth_scale: must be a positive", depth=mm16, depth_scale=np.asarray(0.0))
    case("depth_scale_negative", "depth_scale: must be a positive", depth=mm16, depth_scale=np.asarray(-0.001))
    case("depth_scale_nan", "depth_scale: must be a positive", depth=mm16, depth_scale=np.asarray(np.nan))
    case("depth_scale_inf", "depth_scale: must be a positive", depth=mm16, depth_scale=np.asarray(np.inf))
    case("depth_scale_array", "depth_scale: expected a scalar", depth=mm16, depth_scale=np.full(3, 0.001))
    case("depth_scale_string", "depth_scale: expected a number", depth=mm16, depth_scale=np.asarray("0.001"))
    case("depth_scale_empty", "depth_scale: expected a scalar", depth=mm16, depth_scale=np.zeros(0))

    # ---- depth: values
    case("depth_all_nan", "depth: no valid readings", depth=np.full((H, W), np.nan, np.float32))
    case("depth_all_inf", "depth: no valid readings", depth=np.full((H, W), np.inf, np.float32))
    case("depth_all_negative", "depth: no valid readings", depth=np.full((H, W), -0.7, np.float32))
    case("depth_all_zero", "depth: no valid readings", depth=np.zeros((H, W), np.float32))
    case("uint16_all_zero", "depth: no valid readings", depth=np.zeros((H, W), np.uint16), depth_scale=np.asarray(0.001))
    case("depth_mm_as_metres", "looks like millimetres", depth=good["depth"] * 1000)
    case("depth_scale_twice", "depth: median valid depth", depth=good["depth"], depth_scale=np.asarray(0.001))

    # ---- frame size
    case("frame_1x1", "depth: frame of 1x1 px (HxW) is too small",
         depth=np.full((1, 1), 0.7, np.float32), K=good_intrinsics(1, 1), rgb=None, instance_ids=None)
    case("frame_4x100", "is too small",
         depth=np.full((4, 100), 0.7, np.float32), K=good_intrinsics(4, 100), rgb=None, instance_ids=None)
    add("frame_8000x8000", "limit is 4096", lambda p: _write_huge_depth(p, 8000, 8000))

    def declared_only(key: str, descr: str, shape: tuple[int, ...]) -> Callable[[Path], None]:
        """A good frame whose ``key`` member declares a huge array but holds 1 KB (a zip bomb's header)."""

        def make(p: Path) -> None:
            build_good_frame(p, **{key: None})
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
            with zipfile.ZipFile(p, "a", compression=zipfile.ZIP_DEFLATED) as zf:
                zf.writestr(f"{key}.npy", buf.getvalue() + bytes(1024))

        return make

    add("scene_declares_800MB", "scene: array of shape () and dtype <U200000000 (763 MiB) is too large",
        declared_only("scene", "<U200000000", ()))
    add("K_declares_huge_strings", "K: array of shape (3, 3)", declared_only("K", "<U10000000", (3, 3)))

    # ---- K
    K = good["K"]
    case("K_2x3", "K: expected shape (3, 3)", K=K[:2])
    case("K_4x4", "K: expected shape (3, 3)", K=np.eye(4))
    case("K_flat", "K: expected shape (3, 3)", K=K.ravel())
    case("K_empty", "K: expected shape (3, 3)", K=np.zeros(0))
    case("K_nan", "K: holds non-finite", K=np.where(np.eye(3, dtype=bool), np.nan, K))
    case("K_inf", "K: holds non-finite", K=K * np.array([[np.inf, 1, 1], [1, 1, 1], [1, 1, 1]]))
    case("K_singular", "K: not invertible", K=np.array([[70.0, 70.0, 32.0], [70.0, 70.0, 24.0], [0.0, 0.0, 1.0]]))
    case("K_negative_focal", "K: focal lengths must be > 0", K=K * np.array([[-1, 1, 1], [1, 1, 1], [1, 1, 1]]))
    case("K_zero_focal", "K: focal lengths must be > 0", K=K * np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]]))
    case("K_zeros", "K: last row must be (0, 0, 1)", K=np.zeros((3, 3)))
    case("K_bad_last_row", "K: last row must be (0, 0, 1)", K=np.vstack([K[:2], [0.0, 0.0, 2.0]]))
    case("K_string", "K: dtype <U", K=K.astype(str))
    case("K_complex", "K: dtype complex", K=K.astype(np.complex128))
    case("K_bool", "K: dtype bool", K=np.eye(3, dtype=bool))

    # ---- rgb
    rgb = good["rgb"]
    case("rgb_float", "rgb: dtype float32", rgb=rgb.astype(np.float32) / 255)
    case("rgb_uint16", "rgb: dtype uint16", rgb=rgb.astype(np.uint16) * 257)
    case("rgb_grey", "rgb: expected shape (H, W, 3)", rgb=rgb[..., 0])
    case("rgb_rgba", "rgb: expected shape (H, W, 3)", rgb=np.concatenate([rgb, rgb[..., :1]], axis=2))
    case("rgb_other_size", f"rgb: size 24x32 (HxW) differs from depth {H}x{W}", rgb=rgb[::2, ::2].copy())
    case("rgb_transposed", f"rgb: size {W}x{H} (HxW) differs from depth {H}x{W}", rgb=rgb.transpose(1, 0, 2).copy())
    case("rgb_empty", "rgb: size 0x0 (HxW) differs", rgb=np.zeros((0, 0, 3), np.uint8))

    # ---- T_base_camera
    T = good["T_base_camera"]
    case("T_3x3", "T_base_camera: expected shape (4, 4)", T_base_camera=T[:3, :3])
    case("T_nan", "T_base_camera: holds non-finite", T_base_camera=np.where(np.eye(4, dtype=bool), np.nan, T))
    case("T_scaled", "T_base_camera: not a rigid transform", T_base_camera=np.diag([2.0, 2.0, 2.0, 1.0]))
    case("T_reflection", "T_base_camera: not a rigid transform: det(R)", T_base_camera=np.diag([1.0, 1.0, -1.0, 1.0]))
    shear = np.eye(4)
    shear[0, 1] = 0.2
    case("T_shear", "T_base_camera: not a rigid transform", T_base_camera=shear)
    case("T_bad_last_row", "T_base_camera: last row must be (0, 0, 0, 1)", T_base_camera=np.vstack([T[:3], [0, 0, 1, 1]]))
    case("T_string", "T_base_camera: dtype <U", T_base_camera=T.astype(str))

    # ---- ground truth
    boxes = good["gt_rboxes"]
    case("rboxes_4_cols", "gt_rboxes: expected shape (N, 5)", gt_rboxes=boxes[:, :4])
    case("rboxes_1d", "gt_rboxes: expected shape (N, 5)", gt_rboxes=boxes.ravel())
    case("rboxes_empty_1d", "gt_rboxes: expected shape (N, 5)", gt_rboxes=np.zeros(0, np.float32),
         gt_classes=np.zeros(0, np.int64))
    case("rboxes_nan", "gt_rboxes: holds non-finite", gt_rboxes=np.full((1, 5), np.nan, np.float32))
    case("rboxes_overflow", "gt_rboxes: holds non-finite", gt_rboxes=np.full((1, 5), 1e300))
    case("rboxes_string", "gt_rboxes: dtype <U", gt_rboxes=boxes.astype(str))
    case("classes_float", "gt_classes: dtype float64", gt_classes=np.array([1.0]))
    case("classes_2d", "gt_classes: expected shape (N,)", gt_classes=np.array([[1]]))
    case("classes_length", "gt_classes: length 2 differs from gt_rboxes' 1", gt_classes=np.array([1, 2]))
    case("classes_negative", "gt_classes: class indices must be >= 0", gt_classes=np.array([-1]))
    case("classes_without_rboxes", "gt_classes: given without gt_rboxes", gt_rboxes=None)
    case("instances_float", "instance_ids: dtype float32", instance_ids=good["instance_ids"].astype(np.float32))
    case("instances_other_size", "instance_ids: size 24x32 (HxW) differs", instance_ids=good["instance_ids"][::2, ::2].copy())
    case("instances_3d", "instance_ids: expected shape (H, W)", instance_ids=good["instance_ids"][..., None])
    case("instances_out_of_range", "instance_ids: values must lie in",
         instance_ids=np.full((H, W), 2**40, np.int64))
    case("instances_below_minus_one", "instance_ids: values must lie in",
         instance_ids=np.full((H, W), -5, np.int32))

    # ---- scene
    case("scene_not_json", "scene: not valid JSON", scene=np.asarray("{objects: [}"))
    case("scene_empty_string", "scene: not valid JSON", scene=np.asarray(""))
    case("scene_json_list", "scene: JSON must be an object, got list", scene=np.asarray("[1, 2]"))
    case("scene_json_number", "scene: JSON must be an object, got int", scene=np.asarray("3"))
    case("scene_1d", "scene: expected a 0-d string", scene=np.asarray(["{}"]))
    case("scene_int", "scene: expected a 0-d string", scene=np.asarray(3))
    case("scene_bad_utf8", "scene: bytes are not UTF-8", scene=np.asarray(b"\xff\xfe{}"))
    case("scene_deeply_nested", "scene: not valid JSON", scene=np.asarray("[" * 200_000 + "]" * 200_000))

    # ---- added by the hardening issue (cases the list above lacked)
    case("instances_transposed", f"instance_ids: size {W}x{H} (HxW) differs from depth {H}x{W}",
         instance_ids=good["instance_ids"].T.copy())
    case("K_negative_fy", "K: focal lengths must be > 0", K=K * np.array([[1, 1, 1], [1, -1, 1], [1, 1, 1]]))
    case("K_nearly_singular", "K: not invertible", K=np.array([[1e-13, 0.0, 32.0], [0.0, 70.0, 24.0], [0.0, 0.0, 1.0]]))
    # invertible, but a field of view near 180 deg: plans kilometres off the table
    case("K_focal_0.001", "K: field of view", K=np.array([[1e-3, 0.0, 32.0], [0.0, 1e-3, 24.0], [0.0, 0.0, 1.0]]))
    case("K_focal_in_metres", "K: field of view", K=np.array([[0.0019, 0.0, 32.0], [0.0, 0.0019, 24.0], [0.0, 0.0, 1.0]]))
    case("uint16_mm_scale_one", "looks like millimetres", depth=mm16, depth_scale=np.asarray(1.0))
    case("rboxes_negative_size", "gt_rboxes: box 0: length and width must be >= 0",
         gt_rboxes=np.array([[32.0, 24.0, 10.0, -4.0, 0.0]], np.float32))
    case("rboxes_too_many", "gt_rboxes: too many boxes (10001 > 10000)",
         gt_rboxes=np.tile(boxes, (10_001, 1)), gt_classes=np.ones(10_001, np.int64))
    case("depth_float16_all_inf", "depth: no valid readings", **with_depth(np.full((H, W), np.inf, np.float16)))
    return out


#: Extra valid variations (name -> overrides of build_good_frame) that must load.
GOOD_VARIANTS: dict[str, dict[str, Any]] = {
    "minimal": {"rgb": None, "T_base_camera": None, "gt_rboxes": None, "gt_classes": None,
                "instance_ids": None, "scene": None},
    "uint16_depth": {"depth": np.round(good_arrays()["depth"] * 1000).astype(np.uint16),
                     "depth_scale": np.asarray(0.001)},
    "depth_float64": {"depth": good_arrays()["depth"].astype(np.float64)},
    "K_int": {"K": np.array([[70, 0, 32], [0, 70, 24], [0, 0, 1]], dtype=np.int64)},
    "K_float32": {"K": good_intrinsics().astype(np.float32)},
    "no_boxes": {"gt_rboxes": np.zeros((0, 5), np.float32), "gt_classes": np.zeros(0, np.int64)},
    "boxes_without_classes": {"gt_classes": None},
    "classes_int32": {"gt_classes": np.array([1], np.int32)},
    "instances_int64": {"instance_ids": good_arrays()["instance_ids"].astype(np.int64)},
    "scene_bytes": {"scene": np.asarray(b'{"objects":[]}')},
    "depth_partly_invalid": {"depth": np.where(np.arange(GOOD_W)[None, :] < 20, np.nan,
                                               good_arrays()["depth"]).astype(np.float32)},
    # added by the hardening issue: odd but legal frames (they load, and plan or say why not)
    "depth_mixed_invalid": {"depth": np.where((np.arange(GOOD_H * GOOD_W) % 7).reshape(GOOD_H, GOOD_W) == 0,
                                              np.array([np.inf, -0.7, np.nan, 0.0] * (GOOD_H * GOOD_W // 4),
                                                       np.float32).reshape(GOOD_H, GOOD_W),
                                              good_arrays()["depth"]).astype(np.float32)},
    "depth_float16": {"depth": good_arrays()["depth"].astype(np.float16)},
    "rboxes_outside_image": {"gt_rboxes": np.array([[-500.0, -400.0, 30.0, 10.0, 45.0]], np.float32)},
    "rboxes_zero_size": {"gt_rboxes": np.array([[32.0, 24.0, 0.0, 0.0, 0.0]], np.float32)},
    "rboxes_width_over_length": {"gt_rboxes": np.array([[32.0, 24.0, 8.0, 20.0, 200.0]], np.float32)},
    "rboxes_huge": {"gt_rboxes": np.array([[32.0, 24.0, 1e30, 1e30, 0.0]], np.float32)},
}
