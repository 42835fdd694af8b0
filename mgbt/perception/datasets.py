"""Data-set folders: where a data set's splits, labels and input lie, and what its data.yaml
says. The first step of the one data-set reader (:mod:`mgbt.perception.data`); the samples of
a split are :func:`mgbt.perception.samples.read_split`'s.

Layouts read (``mgbt synth`` writes the first one)::

    DIR/data.yaml                         names (class list), and where the input comes from (below)
    DIR/images/{split}/NAME.png|jpg       plain colour (the default), or Green-Blue-Depth when
                                          data.yaml says ``mgbt: {input: gbd}``; may be absent
    DIR/labels/{split}/NAME.txt           YOLO-OBB: "class x1 y1 x2 y2 x3 y3 x4 y4", normalised
    DIR/labelTxt/{split}/NAME.txt         DOTA: "x1 y1 ... x4 y4 classname difficult", pixels
    DIR/depth/{split}/NAME.png|tif|npy    depth: uint16 with ``depth_scale`` (metres per unit) in
                                          data.yaml, or float metres
    DIR/rgb/{split}/NAME.png              colour (input mode rgb of a GBD set; colour when images/ is absent)
    DIR/frames/{split}/NAME.npz           mgbt.frame/v1 frames (depth, K, rgb)

or a folder of ``mgbt.frame/v1`` frames that carry their labels (``gt_rboxes``,
``gt_classes``): ``DIR/*.npz``, ``DIR/{split}/*.npz`` or ``DIR/frames/{split}/*.npz``, an
optional data.yaml for ``names``.

data.yaml may give ``K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` or ``intrinsics: {fx, fy, cx,
cy}`` and ``depth_scale`` (top level or the ``mgbt:`` block), ``mgbt: {input: gbd}`` (images/
hold Green-Blue-Depth) and ``mgbt: {depth_range_m: ...}`` (the heights they encode).

Every problem is one :class:`~mgbt.errors.MgbtError` line naming the file and key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from mgbt.config import safe_load_unique, yaml_problem
from mgbt.errors import MgbtError

__all__ = ["DataSet", "open_dataset", "label_files", "DATASET_INPUTS", "LABEL_FORMATS", "MAX_YAML_NODES"]


#: What ``mgbt.input`` in data.yaml may say ``images/`` hold.
DATASET_INPUTS = ("gbd", "rgb")
#: Label formats: files in labels/ (YOLO-OBB), labelTxt/ (DOTA), or frames that carry gt_rboxes.
LABEL_FORMATS = ("yolo-obb", "dota", "frames")


@dataclass
class DataSet:
    root: Path
    names: list[str] | None
    splits: list[str]
    label_format: str  # "yolo-obb" | "dota" | "frames"
    meta: dict = field(default_factory=dict)  # data.yaml as read (JSON-able)
    input: str = "rgb"  # what images/ hold: "gbd" (declared in data.yaml) | "rgb"; "frames": a folder of frames
    K: np.ndarray | None = None
    depth_scale: float | None = None
    depth_folder: str | None = None  # "depth" when there is one
    depth_range_m: float | None = None  # data.yaml's mgbt.depth_range_m (the stored GBD's encoding)
    yaml_path: Path | None = None
    frames_base: Path | None = None  # a folder of labelled frames: where they lie

    @property
    def data_yaml(self) -> Path:
        """The data.yaml file (named in messages even when it is absent)."""
        return self.yaml_path or self.root / "data.yaml"


def open_dataset(root: str | Path) -> DataSet:
    """Find the splits, label format and input source of a data set folder.

    Raises:
        MgbtError: not a folder, a malformed data.yaml (file and key named), no labels.
    """
    root = Path(root)
    if not root.is_dir():
        raise MgbtError(f"{root}: no such data set folder")
    meta: dict = {}
    names: list[str] | None = None
    yml = None
    for cand in ("data.yaml", "dataset.yaml"):
        p = root / cand
        if p.is_file():
            try:
                meta = safe_load_unique(p.read_text(encoding="utf-8")) or {}
            except yaml.YAMLError as exc:
                raise MgbtError(f"{p}: {yaml_problem(exc)}") from None
            except UnicodeDecodeError:
                raise MgbtError(f"{p}: not valid YAML") from None
            except OSError as exc:
                raise MgbtError(f"{p}: cannot read ({exc.strerror or type(exc).__name__})") from None
            except RecursionError:
                raise MgbtError(f"{p}: nested too deeply") from None
            if not isinstance(meta, dict):
                raise MgbtError(f"{p}: expected a mapping")
            checked = _jsonable(meta, path=p)  # first: YAML aliases may expand it a billion-fold
            names = _names(p, meta.get("names"))
            meta = checked
            yml = p
            break
    ypath = yml or root / "data.yaml"
    block = meta.get("mgbt", {})
    if block is None:
        block = {}
    if not isinstance(block, dict):
        raise MgbtError(f"{ypath}: mgbt: expected a mapping (input, depth_range_m, ...)")
    merged = {**meta, **block}
    ds = DataSet(root, names, [], "", meta, yaml_path=yml)
    ds.input = _input_kind(ypath, merged.get("input"))
    ds.depth_range_m = _positive(ypath, "mgbt: depth_range_m", block.get("depth_range_m"))
    ds.depth_scale = _positive(ypath, "depth_scale", merged.get("depth_scale"))
    ds.K = _intrinsics(ypath, merged)
    ds.depth_folder = _depth_folder(root, ypath, merged.get("depth"))
    for fmt, folder in (("yolo-obb", "labels"), ("dota", "labelTxt")):
        d = root / folder
        if d.is_dir():
            splits = sorted(p.name for p in d.iterdir() if p.is_dir())
            if not splits and any(d.glob("*.txt")):
                splits = [""]
            if splits:
                ds.splits, ds.label_format = splits, fmt
                return ds
    for base in (root / "frames", root):  # a folder of frames that carry their labels
        if not base.is_dir():
            continue
        splits = sorted(p.name for p in base.iterdir() if p.is_dir() and p.name != "frames" and _npz_files(p))
        if not splits and _npz_files(base):
            splits = [""]
        if splits:
            ds.splits, ds.label_format, ds.frames_base, ds.input = splits, "frames", base, "frames"
            return ds
    raise MgbtError(
        f"{root}: no labels/ (YOLO-OBB) or labelTxt/ (DOTA) folder with label files, and no .npz frames "
        "(mgbt.frame/v1 with gt_rboxes, gt_classes)"
    )


def _npz_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.npz") if not p.name.startswith(".") and p.is_file())


def _input_kind(path: Path, raw) -> str:
    if raw is None:
        return "rgb"
    if raw not in DATASET_INPUTS:
        raise MgbtError(
            f"{path}: mgbt: input: {_short(raw)} is not one of {', '.join(DATASET_INPUTS)} "
            "(what images/ hold: gbd = Green-Blue-Depth as composed by mgbt, rgb = plain colour)"
        )
    return str(raw)


def _positive(path: Path, key: str, raw) -> float | None:
    if raw is None:
        return None
    if isinstance(raw, bool):
        raise MgbtError(f"{path}: {key}: expected a number, got {_short(raw)}")
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise MgbtError(f"{path}: {key}: expected a number, got {_short(raw)}") from None
    if not (math.isfinite(v) and v > 0):
        raise MgbtError(f"{path}: {key}: expected a positive number of metres, got {_short(raw)}")
    return v


def _intrinsics(path: Path, block: dict) -> np.ndarray | None:
    """``K`` (3x3, or 9 numbers) or ``intrinsics: {fx, fy, cx, cy}``; None when neither."""
    if block.get("K") is not None:
        raw = block["K"]
        try:
            K = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise MgbtError(f"{path}: K: expected a 3x3 list of numbers") from None
        if K.shape == (9,):
            K = K.reshape(3, 3)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise MgbtError(f"{path}: K: expected a 3x3 intrinsics matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], fx, fy > 0")
        return K
    intr = block.get("intrinsics")
    if intr is None:
        return None
    if not isinstance(intr, dict) or not all(k in intr for k in ("fx", "fy", "cx", "cy")):
        raise MgbtError(f"{path}: intrinsics: expected {{fx, fy, cx, cy}} in pixels")
    try:
        fx, fy, cx, cy = (float(intr[k]) for k in ("fx", "fy", "cx", "cy"))
    except (TypeError, ValueError):
        raise MgbtError(f"{path}: intrinsics: fx, fy, cx, cy must be numbers") from None
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise MgbtError(f"{path}: intrinsics: fx and fy must be positive, all four finite")
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _depth_folder(root: Path, path: Path, raw) -> str | None:
    if raw is None:
        return "depth" if (root / "depth").is_dir() else None
    if not isinstance(raw, str) or not raw or "/" in raw or "\\" in raw or raw in (".", ".."):
        raise MgbtError(f"{path}: depth: expected the name of the depth folder beside images/, got {_short(raw)}")
    if not (root / raw).is_dir():
        raise MgbtError(f"{path}: depth: folder {root / raw} not found")
    return raw


def _names(path: Path, raw) -> list[str] | None:
    """data.yaml's ``names``: a list, or a mapping class index -> name (indices 0..N-1)."""
    if raw is None:
        return None
    if isinstance(raw, dict):
        keys = {}
        for k in raw:
            try:
                i = int(k)
                if isinstance(k, float) or isinstance(k, bool) or str(i) != str(k).strip():
                    raise ValueError
            except (TypeError, ValueError):
                raise MgbtError(f"{path}: names: key {_short(k)} is not a class index (0, 1, ...)") from None
            if i in keys:
                raise MgbtError(f"{path}: names: class index {i} given twice")
            keys[i] = k
        if sorted(keys) != list(range(len(keys))):
            raise MgbtError(f"{path}: names: class indices must be 0..{len(keys) - 1} without gaps")
        return [str(raw[keys[i]]) for i in range(len(keys))]
    if isinstance(raw, list):
        return [str(n) for n in raw]
    raise MgbtError(f"{path}: names: expected a list or a mapping class index -> name")


def _short(x, limit: int = 40) -> str:
    t = " ".join(repr(x).split())
    return t if len(t) <= limit else t[: limit - 3] + "..."


#: data.yaml is a few dozen values; YAML aliases can make a small file a huge tree.
MAX_YAML_NODES = 100_000


def _jsonable(x, path: Path | None = None, budget: list[int] | None = None, depth: int = 0):
    """A JSON-able copy of data.yaml (keys as strings, other scalars as text).

    Raises:
        MgbtError: more than :data:`MAX_YAML_NODES` values once aliases are expanded, or
        nested over 100 deep.
    """
    if budget is None:
        budget = [MAX_YAML_NODES]
    budget[0] -= 1
    if budget[0] < 0 or depth > 100:
        raise MgbtError(f"{path}: too large (over {MAX_YAML_NODES} values or 100 levels once YAML aliases are expanded)")
    if isinstance(x, dict):
        return {str(k): _jsonable(v, path, budget, depth + 1) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v, path, budget, depth + 1) for v in x]
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)[:200]


def _class_map(ds: DataSet, class_names: Sequence[str]) -> dict[int, int] | None:
    """Data set class index -> config class index (None: identity)."""
    if ds.names is None:
        return None
    out = {}
    for i, n in enumerate(ds.names):
        if n not in class_names:
            raise MgbtError(f"{ds.data_yaml}: names: class {n!r} is not in the config's classes {list(class_names)}")
        out[i] = list(class_names).index(n)
    return out


def _label_dir(ds: DataSet, split: str) -> Path:
    if ds.label_format == "frames":
        return (ds.frames_base or ds.root) / split
    return ds.root / ("labels" if ds.label_format == "yolo-obb" else "labelTxt") / split


def label_files(ds: DataSet, split: str) -> list[Path]:
    """The label files of a split (``.txt``, or the ``.npz`` frames of a folder of frames)."""
    d = _label_dir(ds, split)
    if ds.label_format == "frames":
        return _npz_files(d) if d.is_dir() else []
    return sorted(p for p in d.glob("*.txt") if not p.name.startswith(".")) if d.is_dir() else []
