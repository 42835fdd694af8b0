"""The samples of a data-set split: each label file with its boxes and classes, its image, colour,
depth and frame files, and where its model input comes from (:func:`read_split`).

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
``detector.depth_range_m``; when frames are present
:func:`~mgbt.perception.sample_input.check_channel_order` catches a writer that stored BGR.
Without that line, ``images/`` hold colour, and a sample with no depth, depth of another
size, or (for depth/) no K is an error: a colour photo is never taken for Green-Blue-Depth.

Input modes: ``gbd`` and ``rgbd`` need depth (or stored GBD); ``rgb`` reads the colour
(``rgb/`` of a GBD set, ``images/`` otherwise, a frame's own).

Every problem is one :class:`~mgbt.errors.MgbtError` line naming the file (``mgbt data
check`` lists them all: ``read_split(..., problems=[])``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError

from .datasets import DataSet, _class_map, _label_dir, label_files
from .image_files import DEPTH_EXTS, _depth_hw, _find, _frame_hw, _image_hw
from .label_formats import _pack, parse_dota, parse_yolo_obb

__all__ = ["Sample", "read_split"]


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
