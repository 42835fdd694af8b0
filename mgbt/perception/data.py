"""The one data-set reader of the detector: ``mgbt train``, ``mgbt eval``, ``mgbt data check``
and the tests read every data set through it. A torch Dataset and augmentation follow.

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

**The model input** of a sample is composed from depth exactly as planning composes it
(:func:`mgbt.perception.inputs.frame_input`, which ``YoloDetector.compose`` is: RANSAC table
plane, height above it in the first channel, G and B of the colour), from, in this order:

* its frame in ``frames/`` (or the sample itself, in a folder of frames): depth, K, colour;
* its depth in ``depth/`` with ``K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` or ``intrinsics:
  {fx, fy, cx, cy}`` from data.yaml (top level or the ``mgbt:`` block) and the colour of
  ``images/`` (or ``rgb/``; neither: the colour channels are 0), checked as a frame file is
  (:func:`mgbt.frame.validate_arrays`).

A folder whose ``images/`` already hold Green-Blue-Depth says so: ``mgbt: {input: gbd}`` in
data.yaml (``mgbt synth`` writes it); those images are read as they are. Their first channel
must be the encoding of :func:`~mgbt.perception.inputs.compose_input` with the config's
``detector.depth_range_m``; when frames are present :func:`check_channel_order` catches a
writer that stored BGR. Without that line, ``images/`` hold colour, and a sample with no
depth, depth of another size, or (for depth/) no K is an error: a colour photo is never
taken for Green-Blue-Depth.

Input modes: ``gbd`` and ``rgbd`` need depth (or stored GBD); ``rgb`` reads the colour
(``rgb/`` of a GBD set, ``images/`` otherwise, a frame's own).

Every problem is one :class:`~mgbt.errors.MgbtError` line naming the file (``mgbt data
check`` lists them all: ``read_split(..., problems=[])``).

Augmentation (training only) keeps boxes exact: flips, quarter turns, a small zoom and
shift are one affine map applied to the image (``cv2.warpAffine``) and to the box corners;
noise, an offset and a tilt on the depth channel (a table plane fitted slightly off) and a
gain/offset on the colour channels change no box. Every
sample's randomness is seeded by ``(seed, epoch, index)``, so runs repeat exactly whatever
the number of workers or processes, and a resumed run continues the same sequence.
"""

from __future__ import annotations

import logging
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from mgbt.config import safe_load_unique, yaml_problem
from mgbt.errors import MgbtError
from mgbt.geometry.iou import intersection_area_pairs
from mgbt.geometry.rbox import corners, from_corners, normalize

log = logging.getLogger(__name__)

__all__ = [
    "Sample",
    "DataSet",
    "open_dataset",
    "read_split",
    "label_files",
    "parse_yolo_obb",
    "parse_dota",
    "read_image",
    "read_depth",
    "sample_frame",
    "load_input",
    "check_channel_order",
    "check_depth_range",
    "augment_affine",
    "ObbDataset",
    "collate",
]

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_EXTS = (".png", ".tif", ".tiff", ".npy")
#: What ``mgbt.input`` in data.yaml may say ``images/`` hold.
DATASET_INPUTS = ("gbd", "rgb")
#: Label formats: files in labels/ (YOLO-OBB), labelTxt/ (DOTA), or frames that carry gt_rboxes.
LABEL_FORMATS = ("yolo-obb", "dota", "frames")


@dataclass
class Sample:
    """One labelled image. Boxes are in the original image's pixels (canonical).

    Attributes:
        source: where the model input comes from: ``gbd`` (images/ as stored), ``frame``
            (composed from the frame), ``depth`` (composed from depth/ + K + colour),
            ``colour`` (input mode rgb), ``none`` (read for its labels only).
        depth: the depth/ file, when the data set has one for this sample.
        K, depth_scale: data.yaml's intrinsics and metres per depth unit (for ``depth``).
    """

    name: str
    image: Path | None
    rgb: Path | None
    frame: Path | None
    boxes: np.ndarray
    classes: np.ndarray
    hw: tuple[int, int]
    source: str = "gbd"
    depth: Path | None = None
    K: np.ndarray | None = None
    depth_scale: float | None = None
    label: Path | None = None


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


# --------------------------------------------------------------------------- discovery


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


def _find(folder: Path, stem: str, exts: Sequence[str] = IMAGE_EXTS) -> Path | None:
    for ext in exts:
        p = folder / f"{stem}{ext}"
        if p.is_file():
            return p
    return None


def _png_size(path: Path) -> tuple[int, int] | None:
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) == 24 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        return int(h), int(w)
    return None


def _image_hw(path: Path) -> tuple[int, int]:
    hw = _png_size(path)
    if hw is None:
        img = read_image(path)
        hw = img.shape[:2]
    return hw


def _depth_hw(path: Path) -> tuple[int, int]:
    hw = _png_size(path)
    if hw is None:
        hw = read_depth(path).shape[:2]
    return int(hw[0]), int(hw[1])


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


def _rel(ds: DataSet, p: Path) -> str:
    try:
        return str(p.relative_to(ds.root))
    except ValueError:
        return str(p)


def read_split(
    ds: DataSet,
    split: str,
    class_names: Sequence[str],
    mode: str | None = "gbd",
    problems: list[str] | None = None,
) -> list[Sample]:
    """All samples of a split (``"all"``: every split), sorted by split and name.

    Args:
        mode: the detector's input mode (``gbd``, ``rgb``, ``rgbd``): decides each sample's
            input source and what it needs; None: the labels only (no input needed).
        problems: when given, each sample's problem is appended to it (one line) and the
            sample left out, instead of raising the first.

    Raises:
        MgbtError: unknown split, names not the config's classes, a malformed label line
        (file and line named), no image, no depth, depth of another size, no K.
    """
    if split == "all":
        out: list[Sample] = []
        for s in ds.splits:
            if label_files(ds, s):  # an empty split (few frames) is no error here
                out += read_split(ds, s, class_names, mode, problems)
        if not out and problems is None:
            raise MgbtError(f"{ds.root}: no label files in any split")
        return out
    if split not in ds.splits:
        raise MgbtError(f"{ds.root}: no split {split!r} (found: {', '.join(repr(s) for s in ds.splits) or 'none'})")
    try:
        cmap = _class_map(ds, class_names)
        _check_source(ds, mode)
    except MgbtError as exc:
        if problems is None:
            raise
        problems.append(str(exc))
        return []
    files = label_files(ds, split)
    samples = []
    for lp in files:
        try:
            samples.append(_read_sample(ds, split, lp, class_names, cmap, mode))
        except MgbtError as exc:
            if problems is None:
                raise
            problems.append(str(exc))
    if not files and problems is None:
        raise MgbtError(f"{_label_dir(ds, split)}: no label files")
    return samples


def _needs_depth(ds: DataSet, mode: str | None) -> bool:
    return mode in ("gbd", "rgbd") and ds.input != "gbd" and ds.label_format != "frames"


def _check_source(ds: DataSet, mode: str | None) -> None:
    """Problems of the whole data set's input source (raised once, not once a sample)."""
    if mode is not None and mode not in ("gbd", "rgb", "rgbd"):
        raise MgbtError(f"unknown input mode {mode!r}")
    if not _needs_depth(ds, mode):
        return
    has_frames = (ds.root / "frames").is_dir()
    if ds.depth_folder is None and not has_frames:
        raise MgbtError(
            f"{ds.data_yaml}: images/ hold colour (data.yaml says no 'mgbt: {{input: gbd}}') and there is no depth/ "
            f"folder or frames/ to compose the {mode} input from: add depth/{{split}}/NAME.png (uint16, with depth_scale) "
            "and K (or intrinsics), or say 'mgbt: {input: gbd}' if images/ already hold Green-Blue-Depth"
        )
    if ds.depth_folder is not None and ds.K is None and not has_frames:
        raise MgbtError(
            f"{ds.data_yaml}: K: missing; composing the {mode} input from depth/ needs the intrinsics "
            "(K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] or intrinsics: {fx, fy, cx, cy}, pixels)"
        )


def _read_sample(ds: DataSet, split: str, lp: Path, class_names: Sequence[str], cmap, mode: str | None) -> Sample:
    stem = lp.stem
    name = f"{split}/{stem}" if split else stem
    if ds.label_format == "frames":
        return _frame_sample(ds, lp, name, class_names, cmap, mode)
    img_dir = ds.root / "images" / split
    image = _find(img_dir, stem)
    rgb_dirs = [ds.root / "rgb" / split, ds.root / "rgb"]
    rgb = next((p for p in (_find(d, stem) for d in rgb_dirs if d.is_dir()) if p is not None), None)
    frame = ds.root / "frames" / split / f"{stem}.npz"
    frame = frame if frame.is_file() else None
    depth_dir = ds.root / ds.depth_folder / split if ds.depth_folder else None
    depth = _find(depth_dir, stem, DEPTH_EXTS) if depth_dir is not None and depth_dir.is_dir() else None
    source = _source(ds, split, lp, img_dir, image, rgb, frame, depth, depth_dir, mode)
    colour = image or rgb
    if source == "colour" and ds.input == "gbd":
        image = None  # images/ hold Green-Blue-Depth: the colour input is rgb/, never them
    if colour is not None:
        hw = _image_hw(colour)
    elif depth is not None:
        hw = _depth_hw(depth)
    elif frame is not None:
        hw = _frame_hw(frame)
    else:
        raise MgbtError(f"{lp}: no image {stem}.png in {img_dir}")
    if source == "depth" and colour is not None:
        dhw = _depth_hw(depth)  # type: ignore[arg-type]
        if dhw != hw:
            raise MgbtError(f"{depth}: depth is {dhw[0]}x{dhw[1]} (HxW), the image {colour.name} is {hw[0]}x{hw[1]}")
    if ds.label_format == "yolo-obb":
        boxes, classes = parse_yolo_obb(lp, hw, len(class_names), cmap)
    else:
        boxes, classes, _ = parse_dota(lp, class_names, cmap_names=ds.names)
    return Sample(name, image, rgb, frame, boxes, classes, hw, source, depth, ds.K, ds.depth_scale, lp)


def _source(ds, split, lp, img_dir, image, rgb, frame, depth, depth_dir, mode) -> str:
    """Where a sample's model input comes from in ``mode`` (see the module docstring)."""
    stem = lp.stem
    if mode is None:
        return "none"
    if ds.input == "gbd":
        if mode == "rgb":
            if rgb is None:
                raise MgbtError(
                    f"{lp}: input mode rgb needs the colour image {stem}.png in {ds.root / 'rgb'} "
                    "(images/ hold Green-Blue-Depth: data.yaml says mgbt: {input: gbd})"
                )
            return "colour"
        if image is None:
            raise MgbtError(f"{lp}: no image {stem}.png in {img_dir}")
        if mode == "rgbd" and rgb is None:
            raise MgbtError(f"{lp}: input mode rgbd needs the colour image {stem}.png in {ds.root / 'rgb'} beside images/ (GBD)")
        return "gbd"
    if frame is not None:
        return "frame"
    if mode == "rgb":
        if image is None and rgb is None:
            raise MgbtError(f"{lp}: no image {stem}.png in {img_dir}")
        return "colour"
    if depth is None:
        if depth_dir is None:  # frames/ but not this one, and no depth/
            where, what = ds.root / "frames" / split / f"{stem}.npz", "frame"
        else:
            where, what = depth_dir / f"{stem}.png", "depth image"
        raise MgbtError(
            f"{where}: no such {what} (the depth of {_rel(ds, lp)}; images/ hold colour, and the {mode} input "
            "is composed from depth)"
        )
    if ds.K is None:
        raise MgbtError(
            f"{ds.data_yaml}: K: missing; composing the {mode} input from {_rel(ds, depth)} needs the intrinsics "
            "(K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] or intrinsics: {fx, fy, cx, cy}, pixels)"
        )
    return "depth"


def _frame_hw(path: Path) -> tuple[int, int]:
    """The depth size of a frame file, from its header (the whole frame when that fails)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf, zf.open("depth.npy") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape = np.lib.format.read_array_header_1_0(fh)[0]
            else:
                shape = np.lib.format.read_array_header_2_0(fh)[0]
        if len(shape) == 2:
            return int(shape[0]), int(shape[1])
    except Exception:  # noqa: BLE001 - any damage: the frame reader names it
        pass
    from mgbt.frame import load_frame

    fr = load_frame(path)
    return fr.height, fr.width


def _frame_sample(ds: DataSet, p: Path, name: str, class_names: Sequence[str], cmap, mode: str | None) -> Sample:
    """A sample of a folder of frames: the frame's own gt_rboxes / gt_classes are its labels."""
    from mgbt.frame import load_frame

    fr = load_frame(p)
    if fr.gt_rboxes is None:
        raise MgbtError(f"{p}: gt_rboxes: missing; a frame in a data set carries its labels (gt_rboxes, gt_classes)")
    if fr.gt_classes is None:
        raise MgbtError(f"{p}: gt_classes: missing; a frame in a data set carries its labels (gt_rboxes, gt_classes)")
    classes = []
    for c in fr.gt_classes.tolist():
        if cmap is not None:
            if c not in cmap:
                raise MgbtError(f"{p}: gt_classes: class {c} is not in data.yaml's names")
            c = cmap[c]
        if not 0 <= c < len(class_names):
            raise MgbtError(f"{p}: gt_classes: class {c} is not in the config's {len(class_names)} classes")
        classes.append(c)
    boxes = np.asarray(fr.gt_rboxes, np.float64).reshape(-1, 5)
    for i, b in enumerate(boxes):
        if not (b[2] > 1e-6 and b[3] > 1e-6):
            raise MgbtError(f"{p}: gt_rboxes: box {i} is degenerate (length {b[2]:g}, width {b[3]:g})")
    boxes, classes_a = _pack(list(boxes), classes)
    return Sample(name, None, None, p, boxes, classes_a, (fr.height, fr.width), "none" if mode is None else "frame", label=p)


# --------------------------------------------------------------------------- label files


def parse_yolo_obb(path: Path, hw: tuple[int, int], num_classes: int, cmap: dict[int, int] | None = None):
    """A YOLO-OBB label file: ``(boxes (N, 5) pixels, classes (N,) config indices)``.

    ``class x1 y1 x2 y2 x3 y3 x4 y4`` with corners divided by the image width and height
    (``hw``); ``cmap`` maps data.yaml's class indices to the config's.

    Raises:
        MgbtError: ``"<path>:<line>: <problem>"``.
    """
    h, w = hw
    boxes, classes = [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 9:
            raise MgbtError(f"{path}:{k}: expected 'class x1 y1 x2 y2 x3 y3 x4 y4', got {len(parts)} fields")
        try:
            cf = float(parts[0])
            xy = np.array([float(v) for v in parts[1:]], np.float64).reshape(4, 2)
        except (ValueError, OverflowError):
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not (math.isfinite(cf) and cf == int(cf)):
            raise MgbtError(f"{path}:{k}: class {parts[0]} is not a class index (0, 1, ...)")
        c = int(cf)
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        if xy.min() < -0.5 or xy.max() > 1.5:
            raise MgbtError(
                f"{path}:{k}: coordinates must be normalised to [0, 1] (divided by the image's width and height), "
                f"got {xy.min():g}..{xy.max():g}"
            )
        if cmap is not None:
            if c not in cmap:
                raise MgbtError(f"{path}:{k}: class {c} is not in data.yaml's names")
            c = cmap[c]
        if not 0 <= c < num_classes:
            raise MgbtError(f"{path}:{k}: class {c} is not in the config's {num_classes} classes")
        xy[:, 0] *= w
        xy[:, 1] *= h
        boxes.append(_box(path, k, xy))
        classes.append(c)
    return _pack(boxes, classes)


def parse_dota(path: Path, class_names: Sequence[str], cmap_names: Sequence[str] | None = None):
    """A DOTA label file: ``(boxes (N, 5) pixels, classes (N,) config indices, difficult (N,) bool)``.

    ``x1 y1 ... x4 y4 classname [difficult]``; ``imagesource:`` / ``gsd:`` header lines are
    skipped. Class names are the config's (``cmap_names``, data.yaml's names, only says which
    names the data set declares).

    Raises:
        MgbtError: ``"<path>:<line>: <problem>"``.
    """
    boxes, classes, difficult = [], [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts or parts[0].startswith(("imagesource", "gsd")):
            continue
        if len(parts) not in (9, 10):
            raise MgbtError(f"{path}:{k}: expected 'x1 y1 ... x4 y4 class [difficult]', got {len(parts)} fields")
        try:
            xy = np.array([float(v) for v in parts[:8]], np.float64).reshape(4, 2)
        except (ValueError, OverflowError):
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        name = parts[8]
        if name not in class_names:
            raise MgbtError(f"{path}:{k}: class {name!r} is not in the config's classes")
        if cmap_names is not None and name not in cmap_names:
            raise MgbtError(f"{path}:{k}: class {name!r} is not in data.yaml's names")
        boxes.append(_box(path, k, xy))
        classes.append(list(class_names).index(name))
        difficult.append(len(parts) == 10 and parts[9] not in ("0", "false", "False"))
    b, c = _pack(boxes, classes)
    return b, c, np.asarray(difficult, bool)


def _box(path: Path, k: int, xy: np.ndarray) -> np.ndarray:
    """The rotated box of one label's four corners; a point or a line is no box."""
    b = from_corners(xy)
    if not (np.isfinite(b).all() and b[3] > 1e-6):
        raise MgbtError(f"{path}:{k}: degenerate box (its four corners enclose no area)")
    return b


def _label_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise MgbtError(f"{path}: not a text file (UTF-8)") from None
    except OSError as exc:
        raise MgbtError(f"{path}: cannot read ({exc.strerror or type(exc).__name__})") from None


def _pack(boxes, classes):
    if not len(boxes):
        return np.zeros((0, 5)), np.zeros((0,), np.int64)
    return normalize(np.stack(boxes)), np.asarray(classes, np.int64)


# --------------------------------------------------------------------------- images and depth


def read_image(path: Path) -> np.ndarray:
    """(H, W, C) uint8, RGB(A) channel order (files hold RGB, cv2 reads BGR)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MgbtError(f"{path}: cannot read image")
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise MgbtError(f"{path}: unsupported image type {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    elif img.shape[2] == 3:
        img = img[..., ::-1]
    elif img.shape[2] == 4:
        img = img[..., [2, 1, 0, 3]]
    elif img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img)


def read_depth(path: Path) -> np.ndarray:
    """A depth file as stored: (H, W) uint16 (PNG / TIFF / .npy) or float (TIFF / .npy)."""
    if path.suffix.lower() == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise MgbtError(f"{path}: cannot read the depth array ({' '.join(str(exc).split())[:120]})") from None
        if not isinstance(d, np.ndarray):
            raise MgbtError(f"{path}: not a depth array")
    else:
        import cv2

        d = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if d is None:
            raise MgbtError(f"{path}: cannot read the depth image")
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2:
        raise MgbtError(f"{path}: depth must be one channel (H, W), got shape {tuple(d.shape)}")
    return d


def has_geometry(sample: Sample) -> bool:
    """Whether a sample has the depth and K a frame is made of (a frame file, or depth/ + K)."""
    return sample.frame is not None or (sample.depth is not None and sample.K is not None)


def sample_frame(sample: Sample):
    """The frame a sample's input is composed from (``mgbt.frame.Frame``, validated).

    ``frame`` samples: the frame file. ``depth`` samples: depth/ (integer depth times
    ``depth_scale``; float depth in metres), K and the colour image, checked by
    :func:`mgbt.frame.validate_arrays` as a frame file is (errors name the depth file).
    Stored GBD samples: their frame file, else their depth/ and K (:func:`has_geometry`).
    """
    from mgbt.frame import load_frame, validate_arrays

    if sample.source != "depth" and sample.frame is not None:
        return load_frame(sample.frame)
    if not has_geometry(sample):
        raise MgbtError(f"{sample.name}: no frame or depth to compose the input from")
    assert sample.depth is not None
    raw = read_depth(sample.depth)
    arrays: dict = {"depth": raw, "K": sample.K}
    if raw.dtype.kind in "ui":
        if sample.depth_scale is None:
            raise MgbtError(
                f"{sample.depth}: depth_scale: missing; integer depth needs depth_scale in data.yaml "
                "(metres per unit, e.g. 0.001 for millimetres)"
            )
        arrays["depth_scale"] = sample.depth_scale
    colour = sample.image or sample.rgb
    if colour is not None:
        arrays["rgb"] = read_image(colour)[..., :3]
    return validate_arrays(arrays, str(sample.depth))


@dataclass(frozen=True)
class ObjectsScale:
    """How a frame's objects are found to measure its table scale there
    (``detector.scale_at: objects``), as :meth:`YoloDetector.objects
    <mgbt.perception.detector.YoloDetector.objects>` finds them: the frame's composed
    input (``mode``, ``depth_range_m``, ``fill_holes_px``) and the crop's thresholds."""

    mode: str
    depth_range_m: float
    fill_holes_px: int
    crop: object  # mgbt.perception.inputs.ObjectCrop

    @classmethod
    def of(cls, detector) -> "ObjectsScale | None":
        """From a config's ``detector`` section; None for RGB input (no height channel: the
        detector measures at the axis then too)."""
        from .inputs import ObjectCrop

        if detector.input == "rgb":
            return None
        return cls(str(detector.input), float(detector.depth_range_m), int(detector.fill_holes_px), ObjectCrop.of(detector))

    def px_per_m(self, frame, fit) -> float | None:
        """:func:`~mgbt.perception.inputs.frame_px_per_m` at the centre of the frame's
        objects (:func:`~mgbt.perception.inputs.frame_object_rect`); the axis's when none stand out."""
        from .inputs import frame_input, frame_object_rect, frame_px_per_m

        try:
            image = frame_input(frame, self.mode, self.depth_range_m, fit, self.fill_holes_px)  # type: ignore[arg-type]
        except MgbtError:  # no table plane: no scale either
            return None
        rect = frame_object_rect(frame, image, self.mode, self.depth_range_m, fit, self.crop)  # type: ignore[arg-type]
        return frame_px_per_m(frame, fit, rect)


def network_long_sides(
    samples: Sequence[Sample],
    image_size: int,
    scale_range: tuple[float, float] | None,
    fit=None,
    max_size: int = 1280,
    progress=None,
    objects: ObjectsScale | None = None,
) -> list[int]:
    """The long side each sample is letterboxed to for the network:
    :func:`~mgbt.perception.inputs.network_long_side` of its frame (``train.scale_range_px_per_m``:
    the detector's own sizing; ``objects``: measured at the frame's objects, else at its
    optical axis), ``image_size`` for samples without depth and K (stored GBD images alone)
    or with ``scale_range`` None.

    Raises:
        MgbtError: a frame or depth image that cannot be read (names the file).
    """
    return [n for n, _ in network_scales(samples, image_size, scale_range, fit, max_size, progress, objects)]


def network_scales(
    samples: Sequence[Sample],
    image_size: int,
    scale_range: tuple[float, float] | None,
    fit=None,
    max_size: int = 1280,
    progress=None,
    objects: ObjectsScale | None = None,
) -> list[tuple[int, float | None]]:
    """Per sample ``(long side, network px/m)``: the long side of :func:`network_long_sides`
    and the pixels per metre of table the network sees at it (None without depth and K, a
    usable table plane, or ``scale_range``).

    Raises:
        MgbtError: a frame or depth image that cannot be read (names the file).
    """
    from mgbt.geometry.plane import TableFit

    from .encode import metric_size
    from .inputs import frame_px_per_m

    if scale_range is None:
        return [(int(image_size), None)] * len(samples)
    fit = fit if fit is not None else TableFit()
    cache = TableScaleCache.open(fit, objects)
    out: list[tuple[int, float | None]] = []
    for i, s in enumerate(samples):
        if not has_geometry(s):
            out.append((int(image_size), None))
        else:
            key = cache.key(s)
            known = cache.get(key)
            if known is None:
                frame = sample_frame(s)
                ppm = objects.px_per_m(frame, fit) if objects is not None else frame_px_per_m(frame, fit)
                known = (*frame.depth.shape, ppm)
                cache.put(key, known)
            h, w, ppm = known
            n = metric_size(h, w, image_size, ppm, scale_range, max_size)
            usable = ppm is not None and math.isfinite(ppm) and ppm > 0
            out.append((n, float(ppm) * n / max(h, w) if usable else None))
        if progress is not None:
            progress(i + 1, len(samples))
    cache.save()
    return out


class TableScaleCache:
    """What sizing a training frame for the network costs a table-plane fit for (its image
    size and :func:`~mgbt.perception.inputs.frame_px_per_m`), kept between runs: 50-80 ms a
    frame, minutes for a few thousand frames before every ``mgbt train``.

    One JSON file, ``$MGBT_CACHE_DIR/table-scale.json`` (default ``$XDG_CACHE_HOME/mgbt``, else
    ``~/.cache/mgbt``; ``MGBT_CACHE_DIR=off``: no cache). An entry is keyed by the file's path,
    size and modification time, the data set's K and depth scale (depth/ samples) and the
    table fit, so an edited file or another fit is measured again. A cache that cannot be read
    or written is left alone: sizing then measures every frame, as without one.
    """

    MAX_ENTRIES = 200_000  # about 20 MB; beyond it the oldest entries go

    def __init__(self, path: Path | None, fit, entries: dict, objects=None) -> None:
        self.path = path
        # what the scale depends on besides the file: the fit, and where it is measured
        self.fit = repr(fit) if objects is None else f"{fit!r}|{objects!r}"
        self.entries = entries
        self.dirty = False

    @classmethod
    def open(cls, fit, objects=None) -> "TableScaleCache":
        import json
        import os

        env = os.environ.get("MGBT_CACHE_DIR", "")
        if env.strip().lower() == "off":
            return cls(None, fit, {}, objects)
        base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mgbt"
        path = base / "table-scale.json"
        try:
            entries = json.loads(path.read_text())
            if not isinstance(entries, dict):
                entries = {}
        except (OSError, ValueError):
            entries = {}
        return cls(path, fit, entries, objects)

    def key(self, sample: "Sample") -> str | None:
        import hashlib

        f = sample.frame if sample.source != "depth" and sample.frame is not None else sample.depth
        try:
            st = Path(f).stat()  # type: ignore[arg-type]
        except (OSError, TypeError):
            return None
        k = np.asarray(sample.K, np.float64).tobytes() if sample.K is not None else b""
        ident = f"{Path(f).resolve()}|{st.st_size}|{st.st_mtime_ns}|{sample.depth_scale}|{self.fit}|".encode() + k
        return hashlib.sha1(ident).hexdigest()

    def get(self, key: str | None) -> tuple | None:
        v = self.entries.get(key) if key is not None else None
        if not (isinstance(v, list) and len(v) == 3):
            return None
        try:  # an entry edited or damaged by hand is measured again
            h, w, ppm = int(v[0]), int(v[1]), (None if v[2] is None else float(v[2]))
        except (TypeError, ValueError):
            return None
        return (h, w, ppm) if h > 0 and w > 0 and (ppm is None or math.isfinite(ppm)) else None

    def put(self, key: str | None, value: tuple) -> None:
        if key is None or self.path is None:
            return
        h, w, ppm = value
        self.entries.pop(key, None)  # re-inserted last: the newest
        self.entries[key] = [int(h), int(w), None if ppm is None else float(ppm)]
        self.dirty = True

    def save(self) -> None:
        import json

        from mgbt.atomic import atomic_write

        if not self.dirty or self.path is None:
            return
        items = list(self.entries.items())[-self.MAX_ENTRIES :]
        try:
            atomic_write(self.path, json.dumps(dict(items)), make_parents=True)
        except Exception as exc:  # a read-only home, a full disk: sizing just measures again next time
            log.debug("table-scale cache %s not written (%s)", self.path, exc)
        self.dirty = False


def load_input(
    sample: Sample, mode: str, swap_rb: bool = False, depth_range_m: float = 0.15, fill_holes_px: int | None = None
) -> np.ndarray:
    """The model input of a sample in ``mode`` (gbd | rgb | rgbd): (H, W, 3|4) uint8.

    ``frame`` and ``depth`` samples: :func:`mgbt.perception.inputs.frame_input` of
    :func:`sample_frame` (what ``YoloDetector.compose`` makes of the same frame);
    ``gbd`` samples: images/ as stored (``swap_rb``: the file holds BGR).
    """
    if sample.source in ("frame", "depth"):
        from .inputs import FILL_HOLES_PX, frame_input

        fill = FILL_HOLES_PX if fill_holes_px is None else fill_holes_px
        img = frame_input(sample_frame(sample), mode, depth_range_m, fill_holes_px=fill)  # type: ignore[arg-type]
        if img.shape[:2] != tuple(sample.hw):
            src = sample.frame if sample.source == "frame" else sample.depth
            raise MgbtError(
                f"{src}: depth is {img.shape[0]}x{img.shape[1]} (HxW), the image and its labels are {sample.hw[0]}x{sample.hw[1]}"
            )
        return img
    if mode == "rgb":
        p = sample.rgb if sample.source == "gbd" else (sample.image or sample.rgb)
        if p is None:
            raise MgbtError(f"{sample.name}: no colour image for input mode rgb")
        return read_image(p)[..., :3]
    if sample.source not in ("gbd",):
        raise MgbtError(f"{sample.name}: no depth to compose input mode {mode} from")
    if mode == "gbd":
        if sample.image is None:
            raise MgbtError(f"{sample.name}: no image in images/ for input mode gbd")
        img = read_image(sample.image)[..., :3]
        return np.ascontiguousarray(img[..., ::-1]) if swap_rb else img
    if mode == "rgbd":
        if sample.rgb is None or sample.image is None:
            raise MgbtError(f"{sample.name}: input mode rgbd needs rgb/ and images/ (GBD) images")
        g = read_image(sample.image)
        d = g[..., 2] if swap_rb else g[..., 0]
        c = read_image(sample.rgb)[..., :3]
        if c.shape[:2] != d.shape:
            raise MgbtError(f"{sample.rgb}: {c.shape[0]}x{c.shape[1]} (HxW), the GBD image {sample.image.name} is {d.shape[0]}x{d.shape[1]}")
        return np.concatenate([c, d[..., None]], axis=2)
    raise MgbtError(f"unknown input mode {mode!r}")


def check_depth_range(ds: DataSet, depth_range_m: float) -> None:
    """A data set of stored GBD encodes heights up to its ``mgbt.depth_range_m``: it must be
    the config's ``detector.depth_range_m`` (composed inputs use the config's).

    Raises:
        MgbtError: naming data.yaml and the ``--set`` that fixes it.
    """
    dr = ds.depth_range_m
    if ds.input == "gbd" and dr is not None and abs(dr - depth_range_m) > 1e-9:
        raise MgbtError(
            f"{ds.data_yaml}: the images encode heights up to {dr} m but detector.depth_range_m is "
            f"{depth_range_m}; pass --set detector.depth_range_m={dr}"
        )


def check_channel_order(sample: Sample, depth_range_m: float) -> bool | None:
    """Whether the GBD PNG of ``sample`` stores BGR (True), RGB (False), or unknown (None).

    Compares the PNG's first and last channels with the depth channel composed from the
    sample's frame by :func:`~mgbt.perception.inputs.compose_input`. Only for images/ that
    hold GBD (``source == "gbd"``).
    """
    if sample.frame is None or sample.image is None or sample.source != "gbd":
        return None
    from mgbt.frame import load_frame
    from mgbt.perception.inputs import compose_input

    fr = load_frame(sample.frame)
    ref = compose_input(fr.rgb, fr.depth, fr.K, "gbd", depth_range_m)[..., 0].astype(np.float32)
    img = read_image(sample.image)
    if img.shape[:2] != ref.shape:
        return None
    d_first = float(np.abs(img[..., 0].astype(np.float32) - ref).mean())
    d_last = float(np.abs(img[..., 2].astype(np.float32) - ref).mean())
    if d_first <= d_last:
        return False
    log.warning("%s: the depth encoding is in the blue channel (BGR file); reading it as such", sample.image)
    return True


# --------------------------------------------------------------------------- augmentation


_QUARTER = [np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([[0.0, -1.0], [1.0, 0.0]])]


def augment_affine(
    hw: tuple[int, int],
    canvas: int,
    rng: np.random.Generator | None,
    flip: float = 0.5,
    rot90: bool = True,
    scale: float = 0.15,
    shift: float = 0.08,
    zoom: float | None = None,
) -> np.ndarray:
    """The 2x3 affine map from image pixels into the model canvas.

    Centres the image in the ``canvas x canvas`` square; with ``rng``, random flips, a
    quarter turn, a zoom ``1 +- scale`` (or ``zoom``, drawn by the caller) and a shift up to
    ``shift * canvas`` (plus, along a side where the image is larger than the canvas, up to
    the overhang). Pixel centres map to pixel centres (``cv2.warpAffine``'s convention).
    """
    h, w = hw
    L = np.eye(2)
    s, dx, dy = 1.0, 0.0, 0.0
    if rng is not None:
        if rng.random() < flip:
            L = np.array([[-1.0, 0.0], [0.0, 1.0]]) @ L
        if rng.random() < flip:
            L = np.array([[1.0, 0.0], [0.0, -1.0]]) @ L
        if rot90:
            k = int(rng.integers(4))
            R = np.linalg.matrix_power(_QUARTER[1], k)
            L = R @ L
        s = 1.0 + float(rng.uniform(-scale, scale))
        if zoom is not None:
            s = float(zoom)
        # an image larger than the canvas (held to a metric scale) is cropped: the shift
        # reaches every part of it over the epochs (the zoom's overhang is not counted, so
        # images that fit keep the shift they always had)
        room = np.maximum(0.0, (np.abs(L) @ np.array([w, h], float) - canvas) / 2.0)
        dx = float(rng.uniform(-shift, shift)) * canvas if room[0] == 0 else float(rng.uniform(-1.0, 1.0)) * (shift * canvas + room[0])
        dy = float(rng.uniform(-shift, shift)) * canvas if room[1] == 0 else float(rng.uniform(-1.0, 1.0)) * (shift * canvas + room[1])
    L = s * L
    c_in = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    c_out = np.array([(canvas - 1) / 2.0 + dx, (canvas - 1) / 2.0 + dy])
    t = c_out - L @ c_in
    return np.concatenate([L, t[:, None]], axis=1)


def warp_boxes(boxes: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Apply a 2x3 affine (similarity) to rotated boxes: corners mapped, box refitted."""
    if len(boxes) == 0:
        return np.zeros((0, 5))
    c = corners(boxes)  # (N, 4, 2)
    c2 = c @ M[:, :2].T + M[:, 2]
    return from_corners(c2)


def _visible(boxes: np.ndarray, canvas: int, min_visible: float) -> np.ndarray:
    if len(boxes) == 0:
        return np.zeros((0,), bool)
    frame = np.tile([[(canvas - 1) / 2.0, (canvas - 1) / 2.0, canvas, canvas, 0.0]], (len(boxes), 1))
    inter = intersection_area_pairs(boxes, frame)
    area = np.maximum(boxes[:, 2] * boxes[:, 3], 1e-9)
    inside = (boxes[:, 0] >= 0) & (boxes[:, 0] < canvas) & (boxes[:, 1] >= 0) & (boxes[:, 1] < canvas)
    return inside & (inter / area >= min_visible)


# --------------------------------------------------------------------------- torch dataset


class ObbDataset:
    """A torch map-style dataset of letterboxed (and, for training, augmented) samples.

    ``__getitem__`` returns ``(image (C, S, S) uint8 tensor, pos (M, 11), ignore (K, 9),
    boxes (N, 5) model pixels, classes (N,))``; the targets come from
    :func:`mgbt.perception.encode.build_targets`.
    """

    def __init__(
        self,
        samples: list[Sample],
        mode: str,
        image_size: int,
        anchors,
        train_cfg=None,
        augment: bool = False,
        seed: int = 0,
        cache: bool = True,
        swap_rb: bool = False,
        progress=None,
        depth_range_m: float = 0.15,
        fill_holes_px: int | None = None,
        long_sides: Sequence[int] | None = None,
        px_per_m: Sequence[float | None] | None = None,
    ) -> None:
        self.samples = samples
        self.mode = mode
        self.size = int(image_size)
        self.anchors = anchors
        self.cfg = train_cfg
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0
        self.swap_rb = swap_rb
        self.depth_range_m = float(depth_range_m)  # composed inputs: the config's detector.depth_range_m
        self.fill_holes_px = fill_holes_px  # ... and its detector.fill_holes_px
        # each sample's long side before augmentation (network_long_sides); None: image_size
        self.long_sides = list(long_sides) if long_sides is not None else [self.size] * len(samples)
        # ... and the network px/m at it (network_scales; None: unknown), for train.metric_zoom
        self.px_per_m = list(px_per_m) if px_per_m is not None else [None] * len(samples)
        self._cache: list[tuple[np.ndarray, np.ndarray]] | None = None
        if cache:
            self._cache = []
            for i in range(len(samples)):
                self._cache.append(self._load_resized(i))
                if progress is not None:
                    progress(i + 1, len(samples))

    def __len__(self) -> int:
        return len(self.samples)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _load_resized(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Image resized to its long side (the model size, or ``long_sides``), and its boxes
        in those pixels."""
        from .encode import letterbox_params, resize_image

        import cv2

        s = self.samples[i]
        img = load_input(s, self.mode, self.swap_rb, self.depth_range_m, self.fill_holes_px)
        h, w = img.shape[:2]
        lb = letterbox_params(h, w, self.long_sides[i])
        if (lb.new_h, lb.new_w) != (h, w):
            img = resize_image(img, lb.new_w, lb.new_h, cv2.INTER_AREA if lb.r < 1 else cv2.INTER_LINEAR)
        b = np.array(s.boxes, np.float64).reshape(-1, 5)
        b[:, 0] = (b[:, 0] + 0.5) * lb.r - 0.5
        b[:, 1] = (b[:, 1] + 0.5) * lb.r - 0.5
        b[:, 2:4] *= lb.r
        return np.ascontiguousarray(img), b

    def item_numpy(self, i: int):
        """``(image (S, S, C) uint8, boxes (N, 5) model px, classes (N,))`` after augmentation."""
        import cv2

        img, boxes = self._cache[i] if self._cache is not None else self._load_resized(i)
        classes = self.samples[i].classes
        rng = np.random.default_rng([self.seed, self.epoch, i]) if self.augment else None
        c = self.cfg
        if rng is not None and c is not None:
            img = self._photometric(img, rng)
            img = self._magnify_blur(img, i)
            M = augment_affine(img.shape[:2], self.size, rng, c.flip, c.rot90, c.scale, c.shift, self._zoom(i))
        else:
            M = augment_affine(img.shape[:2], self.size, None)
        ch = img.shape[2]
        if ch <= 4:
            out = cv2.warpAffine(img, M, (self.size, self.size), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0, 0))
            out = out.reshape(self.size, self.size, ch)
        else:  # pragma: no cover - more than 4 channels
            out = np.stack(
                [cv2.warpAffine(img[..., k], M, (self.size, self.size), flags=cv2.INTER_LINEAR) for k in range(ch)],
                axis=2,
            )
        b = warp_boxes(boxes, M)
        keep = _visible(b, self.size, 0.4)
        return out, b[keep], classes[keep]

    def _zoom(self, i: int) -> float | None:
        """``train.metric_zoom``: the zoom that takes sample ``i`` to a network px/m drawn
        log-uniform over ``train.scale_range_px_per_m``; None (``1 +- scale``) when it is off or
        the sample's scale is unknown. Drawn from its own stream, so the other augmentations
        stay as they were."""
        c = self.cfg
        ppm = self.px_per_m[i]
        if not c.metric_zoom or c.scale_range_px_per_m is None or ppm is None:
            return None
        lo, hi = (math.log(float(v)) for v in c.scale_range_px_per_m)
        z = np.random.default_rng([self.seed, self.epoch, i, 1]).uniform(lo, hi)
        return float(math.exp(z) / ppm)

    def _magnify_blur(self, img: np.ndarray, i: int) -> np.ndarray:
        """``train.magnify_blur``: with that probability, the image area-downsampled by a factor
        log-uniform in ``[1, magnify_blur_max]`` and linearly upsampled back to its size -- what
        a window of a far table looks like once the detector magnifies it to the scale it was
        trained on (objects at their usual size, their detail that of fewer pixels). Drawn from
        its own stream, so the other augmentations stay as they were."""
        import cv2

        from .encode import resize_image

        c = self.cfg
        if c is None or c.magnify_blur <= 0:
            return img
        rng = np.random.default_rng([self.seed, self.epoch, i, 2])
        if rng.random() >= c.magnify_blur:
            return img
        z = float(math.exp(rng.uniform(0.0, math.log(c.magnify_blur_max))))
        h, w = img.shape[:2]
        sw, sh = max(1, int(round(w / z))), max(1, int(round(h / z)))
        if (sw, sh) == (w, h):
            return img
        small = resize_image(img, sw, sh, cv2.INTER_AREA)
        return np.ascontiguousarray(resize_image(small, w, h, cv2.INTER_LINEAR))

    def _photometric(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        c = self.cfg
        out = img.astype(np.float32)
        depth_idx = {"gbd": [0], "rgbd": [3]}.get(self.mode, [])
        colour_idx = [k for k in range(img.shape[2]) if k not in depth_idx]
        if c.colour_jitter > 0:
            gain = 1.0 + rng.uniform(-c.colour_jitter, c.colour_jitter)
            off = rng.uniform(-c.colour_jitter, c.colour_jitter) * 64.0
            out[..., colour_idx] = out[..., colour_idx] * gain + off
        if c.depth_noise > 0 and depth_idx:
            sigma = rng.uniform(0.0, c.depth_noise)
            noise = rng.standard_normal(img.shape[:2], dtype=np.float32) * sigma
            out[..., depth_idx[0]] += noise
        if c.depth_shift > 0 and depth_idx:
            # A table plane fitted a little off (RANSAC at inference vs the plane the data
            # set was made with): heights shift by an offset and a gentle tilt.
            h, w = img.shape[:2]
            off, tx, ty = rng.uniform(-c.depth_shift, c.depth_shift, 3)
            ramp = off + tx * np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
            ramp = ramp + ty * np.linspace(-1.0, 1.0, h, dtype=np.float32)[:, None]
            out[..., depth_idx[0]] += ramp
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)

    def __getitem__(self, i: int):
        import torch

        from .encode import build_targets

        img, boxes, classes = self.item_numpy(i)
        mt = self.cfg.match_threshold if self.cfg is not None else 0.5
        pos, ign = build_targets(boxes, classes, self.anchors, (self.size, self.size), mt)
        return (
            torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
            torch.from_numpy(pos),
            torch.from_numpy(ign),
            torch.from_numpy(boxes.astype(np.float64)),
            torch.from_numpy(np.asarray(classes, np.int64)),
        )


def collate(batch):
    """Stack images; prepend the batch index to target rows; keep ground truth as lists."""
    import torch

    imgs = torch.stack([b[0] for b in batch])
    pos = [torch.cat([torch.full((len(b[1]), 1), float(i)), b[1]], 1) for i, b in enumerate(batch)]
    ign = [torch.cat([torch.full((len(b[2]), 1), float(i)), b[2]], 1) for i, b in enumerate(batch)]
    return imgs, torch.cat(pos), torch.cat(ign), [b[3] for b in batch], [b[4] for b in batch]
