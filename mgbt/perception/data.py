"""Data sets for the detector: readers for YOLO-OBB and DOTA layouts, a torch Dataset, augmentation.

Layouts read (``mgbt synth`` writes the first two side by side)::

    DIR/data.yaml                         optional: names (class list), train/val paths
    DIR/images/{split}/NAME.png           the model input (GBD for mgbt synth)
    DIR/labels/{split}/NAME.txt           YOLO-OBB: "class x1 y1 x2 y2 x3 y3 x4 y4", normalised
    DIR/labelTxt/{split}/NAME.txt         DOTA: "x1 y1 ... x4 y4 classname difficult", pixels
    DIR/rgb/{split}/NAME.png              colour (for input modes rgb and rgbd)
    DIR/frames/{split}/NAME.npz           the mgbt.frame/v1 frame (evaluation of full detectors)

PNG files hold RGB (as every image viewer reads them): for GBD images the first channel
(red) is the depth encoding of :func:`mgbt.perception.inputs.compose_input`. When frames
are present, :func:`check_channel_order` compares one image with the input composed from
its frame, so a writer that stored BGR is caught (and corrected) rather than trained on.

Input modes: ``gbd`` reads ``images/``; ``rgb`` reads ``rgb/`` (or ``images/`` when there
is no ``rgb/``); ``rgbd`` stacks ``rgb/`` with the first channel of ``images/``.

Augmentation (training only) keeps boxes exact: flips, quarter turns, a small zoom and
shift are one affine map applied to the image (``cv2.warpAffine``) and to the box corners;
noise, an offset and a tilt on the depth channel (a table plane fitted slightly off) and a
gain/offset on the colour channels change no box. Every
sample's randomness is seeded by ``(seed, epoch, index)``, so runs repeat exactly whatever
the number of workers or processes, and a resumed run continues the same sequence.
"""

from __future__ import annotations

import logging
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from mgbt.errors import MgbtError
from mgbt.geometry.iou import intersection_area_pairs
from mgbt.geometry.rbox import corners, from_corners, normalize

log = logging.getLogger(__name__)

__all__ = [
    "Sample",
    "DataSet",
    "open_dataset",
    "read_image",
    "load_input",
    "check_channel_order",
    "augment_affine",
    "ObbDataset",
    "collate",
]

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass
class Sample:
    """One labelled image. Boxes are in the original image's pixels (canonical)."""

    name: str
    image: Path | None
    rgb: Path | None
    frame: Path | None
    boxes: np.ndarray
    classes: np.ndarray
    hw: tuple[int, int]


@dataclass
class DataSet:
    root: Path
    names: list[str] | None
    splits: list[str]
    label_format: str  # "yolo-obb" | "dota"
    meta: dict = field(default_factory=dict)  # data.yaml as read (JSON-able)


# --------------------------------------------------------------------------- discovery


def open_dataset(root: str | Path) -> DataSet:
    """Find the splits and label format of a data set folder.

    Raises:
        MgbtError: not a folder, or no labels found.
    """
    root = Path(root)
    if not root.is_dir():
        raise MgbtError(f"{root}: no such data set folder")
    meta: dict = {}
    names: list[str] | None = None
    for cand in ("data.yaml", "dataset.yaml"):
        p = root / cand
        if p.is_file():
            try:
                meta = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
            except (yaml.YAMLError, UnicodeDecodeError):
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
            break
    for fmt, folder in (("yolo-obb", "labels"), ("dota", "labelTxt")):
        d = root / folder
        if d.is_dir():
            splits = sorted(p.name for p in d.iterdir() if p.is_dir())
            if not splits and any(d.glob("*.txt")):
                splits = [""]
            if splits:
                return DataSet(root, names, splits, fmt, meta)
    raise MgbtError(f"{root}: no labels/ (YOLO-OBB) or labelTxt/ (DOTA) folder with label files")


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


def _find(folder: Path, stem: str) -> Path | None:
    for ext in IMAGE_EXTS:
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


def _class_map(ds: DataSet, class_names: Sequence[str]) -> dict[int, int] | None:
    """Data set class index -> config class index (None: identity)."""
    if ds.names is None:
        return None
    out = {}
    for i, n in enumerate(ds.names):
        if n not in class_names:
            raise MgbtError(f"{ds.root}/data.yaml: class {n!r} is not in the config's classes {list(class_names)}")
        out[i] = list(class_names).index(n)
    return out


def _label_dir(ds: DataSet, split: str) -> Path:
    return ds.root / ("labels" if ds.label_format == "yolo-obb" else "labelTxt") / split


def read_split(ds: DataSet, split: str, class_names: Sequence[str]) -> list[Sample]:
    """All samples of a split (``"all"``: every split), sorted by split and name.

    Raises:
        MgbtError: unknown split, a malformed label line (file and line named), no images.
    """
    if split == "all":
        out: list[Sample] = []
        for s in ds.splits:
            if any(_label_dir(ds, s).glob("*.txt")):  # an empty split (few frames) is no error here
                out += read_split(ds, s, class_names)
        if not out:
            raise MgbtError(f"{ds.root}: no label files in any split")
        return out
    if split not in ds.splits:
        raise MgbtError(f"{ds.root}: no split {split!r} (found: {', '.join(ds.splits) or 'none'})")
    cmap = _class_map(ds, class_names)
    label_dir = _label_dir(ds, split)
    img_dir = ds.root / "images" / split
    rgb_dirs = [ds.root / "rgb" / split, ds.root / "rgb"]
    frame_dir = ds.root / "frames" / split
    samples = []
    for lp in sorted(label_dir.glob("*.txt")):
        stem = lp.stem
        image = _find(img_dir, stem)
        rgb = next((p for p in (_find(d, stem) for d in rgb_dirs if d.is_dir()) if p is not None), None)
        frame = frame_dir / f"{stem}.npz"
        frame = frame if frame.is_file() else None
        ref = image or rgb
        if ref is None:
            raise MgbtError(f"{lp}: no image {stem}.png in {img_dir}")
        hw = _image_hw(ref)
        if ds.label_format == "yolo-obb":
            boxes, classes = _read_yolo_obb(lp, hw, cmap, len(class_names))
        else:
            boxes, classes = _read_dota(lp, class_names)
        samples.append(Sample(f"{split}/{stem}" if split else stem, image, rgb, frame, boxes, classes, hw))
    if not samples:
        raise MgbtError(f"{label_dir}: no label files")
    return samples


def _read_yolo_obb(path: Path, hw: tuple[int, int], cmap, num_classes: int):
    h, w = hw
    boxes, classes = [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 9:
            raise MgbtError(f"{path}:{k}: expected 'class x1 y1 x2 y2 x3 y3 x4 y4', got {len(parts)} fields")
        try:
            c = int(float(parts[0]))
            xy = np.array([float(v) for v in parts[1:]], np.float64).reshape(4, 2)
        except (ValueError, OverflowError):
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        if cmap is not None:
            if c not in cmap:
                raise MgbtError(f"{path}:{k}: class {c} is not in data.yaml's names")
            c = cmap[c]
        if not 0 <= c < num_classes:
            raise MgbtError(f"{path}:{k}: class {c} is not in the config's {num_classes} classes")
        xy[:, 0] *= w
        xy[:, 1] *= h
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates out of range")
        boxes.append(_box(path, k, xy))
        classes.append(c)
    return _pack(boxes, classes)


def _read_dota(path: Path, class_names: Sequence[str]):
    boxes, classes = [], []
    for k, line in enumerate(_label_lines(path), 1):
        parts = line.split()
        if not parts or parts[0].startswith(("imagesource", "gsd")):
            continue
        if len(parts) < 9:
            raise MgbtError(f"{path}:{k}: expected 'x1 y1 ... x4 y4 class [difficult]'")
        try:
            xy = np.array([float(v) for v in parts[:8]], np.float64).reshape(4, 2)
        except ValueError:
            raise MgbtError(f"{path}:{k}: not numbers") from None
        if not np.isfinite(xy).all():
            raise MgbtError(f"{path}:{k}: coordinates must be finite numbers")
        name = parts[8]
        if name not in class_names:
            raise MgbtError(f"{path}:{k}: class {name!r} is not in the config's classes")
        boxes.append(_box(path, k, xy))
        classes.append(list(class_names).index(name))
    return _pack(boxes, classes)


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
    if not boxes:
        return np.zeros((0, 5)), np.zeros((0,), np.int64)
    return normalize(np.stack(boxes)), np.asarray(classes, np.int64)


# --------------------------------------------------------------------------- images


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
    return np.ascontiguousarray(img)


def load_input(sample: Sample, mode: str, swap_rb: bool = False) -> np.ndarray:
    """The model input of a sample in ``mode`` (gbd | rgb | rgbd): (H, W, 3|4) uint8."""
    if mode == "gbd":
        if sample.image is None:
            raise MgbtError(f"{sample.name}: no image in images/ for input mode gbd")
        img = read_image(sample.image)[..., :3]
        return np.ascontiguousarray(img[..., ::-1]) if swap_rb else img
    if mode == "rgb":
        p = sample.rgb or sample.image
        return read_image(p)[..., :3]
    if mode == "rgbd":
        if sample.rgb is None or sample.image is None:
            raise MgbtError(f"{sample.name}: input mode rgbd needs rgb/ and images/ (GBD) images")
        g = read_image(sample.image)
        d = g[..., 2] if swap_rb else g[..., 0]
        return np.concatenate([read_image(sample.rgb)[..., :3], d[..., None]], axis=2)
    raise MgbtError(f"unknown input mode {mode!r}")


def check_channel_order(sample: Sample, depth_range_m: float) -> bool | None:
    """Whether the GBD PNG of ``sample`` stores BGR (True), RGB (False), or unknown (None).

    Compares the PNG's first and last channels with the depth channel composed from the
    sample's frame by :func:`~mgbt.perception.inputs.compose_input`.
    """
    if sample.frame is None or sample.image is None:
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
) -> np.ndarray:
    """The 2x3 affine map from image pixels into the model canvas.

    Centres the image in the ``canvas x canvas`` square; with ``rng``, random flips, a
    quarter turn, a zoom ``1 +- scale`` and a shift up to ``shift * canvas``. Pixel
    centres map to pixel centres (``cv2.warpAffine``'s convention).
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
        dx = float(rng.uniform(-shift, shift)) * canvas
        dy = float(rng.uniform(-shift, shift)) * canvas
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
        """Image resized so its long side is the model size, and its boxes in those pixels."""
        from .encode import letterbox_params, _resize

        import cv2

        s = self.samples[i]
        img = load_input(s, self.mode, self.swap_rb)
        h, w = img.shape[:2]
        lb = letterbox_params(h, w, self.size)
        if (lb.new_h, lb.new_w) != (h, w):
            img = _resize(img, lb.new_w, lb.new_h, cv2.INTER_AREA if lb.r < 1 else cv2.INTER_LINEAR)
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
            M = augment_affine(img.shape[:2], self.size, rng, c.flip, c.rot90, c.scale, c.shift)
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
