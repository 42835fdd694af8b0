"""Data sets: ``mgbt synth`` writes them; :func:`read_dataset` reads ours and users' own.

Layout written under ``OUT`` (Ultralytics-style, so any OBB detector can train on it)::

    data.yaml                     path, train, val, names, and an ``mgbt:`` block (see below)
    images/{train,val}/NAME.png   the Green-Blue-Depth composite the detector sees
                                  (mgbt.perception.inputs.compose_input, mode gbd; PNG channel
                                  R = height above the table, G, B = colour)
    rgb/{split}/NAME.png          plain colour
    depth/{split}/NAME.png        uint16 millimetres, 0 = no reading
    labels/{split}/NAME.txt       YOLO-OBB: class x1 y1 x2 y2 x3 y3 x4 y4, normalised
    labelTxt/{split}/NAME.txt     DOTA: x1 y1 ... x4 y4 classname difficult, pixels
    frames/{split}/NAME.npz       the full mgbt.frame/v1 frame (scene JSON, instance ids, ...)

Frame ``i`` of seed ``s`` is drawn from its own generator ``default_rng([s, i])``, so frames
are independent of each other and of ``--n``; its split is drawn from ``default_rng([s, i,
1])``. Every file is written to a temporary name and renamed; the frame ``.npz`` is written
last, so a frame whose ``.npz`` exists is complete and a re-run skips it (an interrupted
run resumes). Temporary files (``.NAME.*.tmp``) are never read.

``data.yaml``'s ``mgbt:`` block::

    mgbt:
      schema: mgbt.dataset/v1
      input: gbd                 # what images/ holds
      depth_range_m: 0.15        # height above the table mapped to 255 in the depth channel
      depth: depth               # folder of uint16 depth PNGs mirroring images/
      depth_scale: 0.001         # metres per depth unit
      rgb: rgb
      frames: frames
      K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]   # nominal; each frame's exact K is in frames/
      width: 640
      height: 480

A user's data set needs a ``data.yaml`` with ``train`` / ``val`` image folders and
``names``; labels in YOLO-OBB (``labels/`` beside ``images/``) or DOTA (``labelTxt/``);
optionally a ``depth`` folder, ``depth_scale`` and intrinsics (``K`` as 3x3 or
``intrinsics: {fx, fy, cx, cy}``), at the top level or in an ``mgbt:`` block.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np
import yaml

from mgbt.atomic import atomic_write
from mgbt.errors import MgbtError
from mgbt.sim.labels import format_dota, format_yolo_obb, parse_dota, parse_yolo_obb
from mgbt.sim.scene import KINDS, SceneParams, sample_scene

DATASET_SCHEMA = "mgbt.dataset/v1"
SPLITS = ("train", "val")
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


# ----------------------------------------------------------------------------- atomic files


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`mgbt.atomic.atomic_write`)."""
    atomic_write(path, data)

def _png_bytes(img: np.ndarray, rgb_order: bool = True) -> bytes:
    import cv2

    if img.ndim == 3 and rgb_order:
        img = np.ascontiguousarray(img[..., ::-1])
    # Huffman-only: the sensor noise leaves LZ77 nothing to find; faster and smaller here
    ok, buf = cv2.imencode(
        ".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
    )
    if not ok:  # pragma: no cover - cv2 failure
        raise MgbtError("cannot encode PNG")
    return buf.tobytes()


# ----------------------------------------------------------------------------- generation


@dataclass(frozen=True)
class SynthOptions:
    """Everything a worker needs to make frame ``index`` (picklable)."""

    out: str
    seed: int
    params: SceneParams
    kinds: tuple[str, ...]
    val_fraction: float
    noise: bool
    class_names: tuple[str, ...]
    covered_visible_fraction: float
    depth_range_m: float
    towel_cell_m: float = 0.0025
    write_frames: bool = True


def frame_name(index: int) -> str:
    return f"{index:06d}"


def frame_split(seed: int, index: int, val_fraction: float) -> str:
    """The split of frame ``index``: drawn from its own generator, independent of ``n``."""
    u = np.random.default_rng([int(seed), int(index), 1]).random()
    return "val" if u < val_fraction else "train"


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """The generator frame ``index`` of ``seed`` is drawn from."""
    return np.random.default_rng([int(seed), int(index)])


def restricted_params(params: SceneParams, kinds: Sequence[str]) -> SceneParams:
    """``params`` with the kind weights limited to ``kinds`` (their relative weights kept)."""
    from dataclasses import replace

    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise MgbtError(f"--kinds: unknown scene kind {bad[0]!r}; expected some of {', '.join(KINDS)}")
    w = dict(params.kind_weights)
    weights = tuple((k, float(w.get(k, 0.0)) or 1.0) for k in kinds)
    return replace(params, kind_weights=weights)


def make_frame(index: int, opts: SynthOptions):
    """Draw and render frame ``index`` (no files). Returns a :class:`~mgbt.sim.synth.SynthFrame`."""
    from mgbt.sim.synth import synthesize

    rng = frame_rng(opts.seed, index)
    scene = sample_scene(rng, opts.params, seed=(opts.seed, index))
    return synthesize(
        scene,
        rng,
        noise=opts.noise,
        class_names=opts.class_names,
        covered_visible_fraction=opts.covered_visible_fraction,
        towel_cell_m=opts.towel_cell_m,
    )


def _paths(out: Path, split: str, name: str) -> dict[str, Path]:
    return {
        "image": out / "images" / split / f"{name}.png",
        "rgb": out / "rgb" / split / f"{name}.png",
        "depth": out / "depth" / split / f"{name}.png",
        "yolo": out / "labels" / split / f"{name}.txt",
        "dota": out / "labelTxt" / split / f"{name}.txt",
        "frame": out / "frames" / split / f"{name}.npz",
    }


def frame_complete(out: Path, split: str, name: str, write_frames: bool = True) -> bool:
    p = _paths(out, split, name)
    return p["frame"].exists() if write_frames else (p["image"].exists() and p["dota"].exists())


def write_frame_files(out: Path, split: str, name: str, sf: Any, opts: SynthOptions) -> None:
    """Write every file of one frame; the frame ``.npz`` (the completion mark) last."""
    p = _paths(out, split, name)
    cam = sf.scene.camera
    gbd = sf.gbd(opts.depth_range_m)
    depth_mm = np.nan_to_num(sf.render.depth, nan=0.0) * 1000.0
    depth_mm = np.clip(np.rint(depth_mm), 0, 65535).astype(np.uint16)
    difficult = [sf.truth[int(k)].difficult for k in sf.gt_objects]
    atomic_write_bytes(p["image"], _png_bytes(gbd))
    atomic_write_bytes(p["rgb"], _png_bytes(sf.render.rgb))
    atomic_write_bytes(p["depth"], _png_bytes(depth_mm, rgb_order=False))
    atomic_write_bytes(p["yolo"], format_yolo_obb(sf.gt_rboxes, sf.gt_classes, cam.width, cam.height).encode())
    atomic_write_bytes(p["dota"], format_dota(sf.gt_rboxes, sf.gt_classes, opts.class_names, difficult).encode())
    if opts.write_frames:
        sf.save(p["frame"], compress_level=1)  # 4x faster to write, ~12% larger


def frame_stats(sf: Any) -> dict:
    """Numbers for the end-of-run summary: kind, covered objects and their bump heights."""
    objs = sf.scene_json["objects"]
    covered = [o for o in objs if o["covered"] and o["label_class"] is not None]
    return {
        "kind": sf.scene.kind,
        "hard_case": sf.scene.hard_case,
        "n_labels": int(len(sf.gt_classes)),
        "n_covered": len(covered),
        "bumps": [o["bump_height"] for o in covered if o.get("bump_height") is not None],
    }


def _work(args: tuple[int, SynthOptions]) -> dict:
    index, opts = args
    out = Path(opts.out)
    split = frame_split(opts.seed, index, opts.val_fraction)
    name = frame_name(index)
    if frame_complete(out, split, name, opts.write_frames):
        return {"index": index, "skipped": True}
    sf = make_frame(index, opts)
    write_frame_files(out, split, name, sf, opts)
    st = frame_stats(sf)
    st.update(index=index, skipped=False, split=split)
    return st


def _pool_init() -> None:  # pragma: no cover - runs in workers
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def data_yaml(out: Path, opts: SynthOptions, extra: dict | None = None) -> dict:
    p = opts.params
    K = [[p.focal_px, 0.0, (p.width - 1) / 2.0], [0.0, p.focal_px, (p.height - 1) / 2.0], [0.0, 0.0, 1.0]]
    doc = {
        "path": str(out.resolve()),
        "train": "images/train",
        "val": "images/val",
        "names": {i: n for i, n in enumerate(opts.class_names)},
        "mgbt": {
            "schema": DATASET_SCHEMA,
            "input": "gbd",
            "depth_range_m": float(opts.depth_range_m),
            "depth": "depth",
            "depth_scale": 0.001,
            "rgb": "rgb",
            "frames": "frames" if opts.write_frames else None,
            "K": K,
            "width": int(p.width),
            "height": int(p.height),
            "seed": int(opts.seed),
            "kinds": list(opts.kinds),
            "noise": bool(opts.noise),
            "val_fraction": float(opts.val_fraction),
        },
    }
    if extra:
        doc["mgbt"].update(extra)
    return doc


def write_data_yaml(out: Path, opts: SynthOptions, extra: dict | None = None) -> Path:
    path = out / "data.yaml"
    text = yaml.safe_dump(data_yaml(out, opts, extra), sort_keys=False, default_flow_style=None)
    atomic_write_bytes(path, text.encode())
    return path


@dataclass
class SynthSummary:
    """What :func:`generate_dataset` did."""

    written: int = 0
    skipped: int = 0
    seconds: float = 0.0
    kinds: dict[str, int] = field(default_factory=dict)
    frames_with_covered: int = 0
    covered_objects: int = 0
    bump_heights: list[float] = field(default_factory=list)
    hard_cases: int = 0
    labels: int = 0

    @property
    def rate(self) -> float:
        return self.written / self.seconds if self.seconds > 0 else 0.0

    @property
    def covered_share(self) -> float:
        return self.frames_with_covered / self.written if self.written else 0.0

    @property
    def median_bump(self) -> float | None:
        return float(np.median(self.bump_heights)) if self.bump_heights else None


def generate_dataset(
    opts: SynthOptions,
    n: int,
    workers: int = 1,
    on_frame: Callable[[dict], None] | None = None,
    start: int = 0,
) -> SynthSummary:
    """Write frames ``start .. start + n - 1`` under ``opts.out`` (see the module docstring).

    Complete frames already there are skipped; temporary files left by an interrupted run
    are removed first (so do not point two runs at one folder at the same time). With
    ``workers > 1`` frames are made in ``spawn``-ed processes: call this from the command
    line or from a script guarded by ``if __name__ == "__main__"``.

    Args:
        opts: what to make.
        n: number of frames.
        workers: processes (1: in this process).
        on_frame: called after every frame with its stats dict (progress bars).
        start: first frame index.
    """
    out = Path(opts.out)
    for sub in ("images", "rgb", "depth", "labels", "labelTxt") + (("frames",) if opts.write_frames else ()):
        for split in SPLITS:
            (out / sub / split).mkdir(parents=True, exist_ok=True)
    for stale in out.rglob(".*.tmp"):
        try:
            stale.unlink()
        except OSError:
            pass
    write_data_yaml(out, opts)
    summary = SynthSummary()
    t0 = time.perf_counter()
    jobs = [(i, opts) for i in range(start, start + n)]

    def take(st: dict) -> None:
        if st.get("skipped"):
            summary.skipped += 1
        else:
            summary.written += 1
            summary.kinds[st["kind"]] = summary.kinds.get(st["kind"], 0) + 1
            summary.labels += st["n_labels"]
            summary.hard_cases += int(st["hard_case"])
            if st["n_covered"]:
                summary.frames_with_covered += 1
                summary.covered_objects += st["n_covered"]
                summary.bump_heights.extend(st["bumps"])
        if on_frame is not None:
            on_frame(st)

    if workers <= 1 or n <= 1:
        for job in jobs:
            take(_work(job))
    elif os.environ.get("MGBT_SYNTH_THREADS"):
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers) as ex:
            for st in ex.map(_work, jobs):
                take(st)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        with ctx.Pool(processes=workers, initializer=_pool_init) as pool:
            for st in pool.imap(_work, jobs, chunksize=1):
                take(st)
    summary.seconds = time.perf_counter() - t0
    write_data_yaml(
        out,
        opts,
        {
            "frames_written_last_run": summary.written,
            "covered_share": round(summary.covered_share, 4),
            "median_bump_height_m": None if summary.median_bump is None else round(summary.median_bump, 4),
        },
    )
    return summary


# ----------------------------------------------------------------------------- reading


@dataclass
class Sample:
    """One labelled image of a data set.

    Attributes:
        name: file stem.
        image_path: the image file (ours: the GBD composite in ``images/``).
        rgb: (H, W, 3) uint8 RGB, or None when the data set has no plain colour
            (ours: ``rgb/``; a user's: the image itself).
        depth: (H, W) float32 metres, NaN where there is no reading, or None (no depth folder).
        K: (3, 3) float64 intrinsics, or None.
        rboxes: (N, 5) float64 rotated boxes in pixels (DESIGN §2 convention).
        classes: (N,) int64 class indices into the data set's names.
        image_gbd: (H, W, 3) uint8 Green-Blue-Depth composite (ours: read; a user's:
            composed from rgb + depth + K with a RANSAC table plane), or None without depth / K.
        difficult: (N,) bool (DOTA's flag; False for YOLO-OBB).
        frame_path: the mgbt frame ``.npz`` when the data set has one.
    """

    name: str
    image_path: Path
    rgb: np.ndarray | None
    depth: np.ndarray | None
    K: np.ndarray | None
    rboxes: np.ndarray
    classes: np.ndarray
    image_gbd: np.ndarray | None = None
    difficult: np.ndarray | None = None
    frame_path: Path | None = None

    @property
    def height(self) -> int:
        img = self.image_gbd if self.image_gbd is not None else self.rgb
        return int(img.shape[0]) if img is not None else int(self.depth.shape[0])  # type: ignore[union-attr]

    @property
    def width(self) -> int:
        img = self.image_gbd if self.image_gbd is not None else self.rgb
        return int(img.shape[1]) if img is not None else int(self.depth.shape[1])  # type: ignore[union-attr]


def _load_yaml(path: Path) -> dict:
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MgbtError(f"{path}: cannot read ({exc.strerror or type(exc).__name__})") from None
    except yaml.YAMLError as exc:
        raise MgbtError(f"{path}: not valid YAML ({' '.join(str(exc).split())[:200]})") from None
    if not isinstance(doc, dict):
        raise MgbtError(f"{path}: expected a mapping at the top level")
    return doc


def _names(path: Path, doc: dict) -> list[str]:
    names = doc.get("names")
    if isinstance(names, dict):
        try:
            keys = sorted(int(k) for k in names)
        except (TypeError, ValueError):
            raise MgbtError(f"{path}: names: keys must be class indices") from None
        if keys != list(range(len(keys))):
            raise MgbtError(f"{path}: names: indices must be 0..{len(keys) - 1} without gaps")
        return [str(names[k] if k in names else names[str(k)]) for k in keys]
    if isinstance(names, list) and names:
        return [str(n) for n in names]
    raise MgbtError(f"{path}: names: missing (a list or a mapping index -> name)")


def _intrinsics(path: Path, block: dict) -> np.ndarray | None:
    if "K" in block and block["K"] is not None:
        try:
            K = np.array(block["K"], dtype=np.float64)
        except (TypeError, ValueError):
            raise MgbtError(f"{path}: K: expected a 3x3 list of numbers") from None
        if K.shape == (9,):
            K = K.reshape(3, 3)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise MgbtError(f"{path}: K: expected a 3x3 intrinsics matrix with positive fx, fy")
        return K
    intr = block.get("intrinsics")
    if intr is not None:
        if not isinstance(intr, dict) or not all(k in intr for k in ("fx", "fy", "cx", "cy")):
            raise MgbtError(f"{path}: intrinsics: expected {{fx, fy, cx, cy}}")
        try:
            fx, fy, cx, cy = (float(intr[k]) for k in ("fx", "fy", "cx", "cy"))
        except (TypeError, ValueError):
            raise MgbtError(f"{path}: intrinsics: values must be numbers") from None
        if fx <= 0 or fy <= 0:
            raise MgbtError(f"{path}: intrinsics: fx and fy must be positive")
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return None


def _swap_component(folder: Path, old: str, new: str) -> Path:
    """Ultralytics' rule: the last ``images`` component of the path becomes ``labels``."""
    parts = list(folder.parts)
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] == old:
            parts[i] = new
            return Path(*parts)
    return folder.parent / new / folder.name


def _read_image(path: Path, flags: int | None = None) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED if flags is None else flags)
    if img is None:
        raise MgbtError(f"{path}: cannot read the image (missing or not an image file)")
    return img


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    img = _read_image(path, cv2.IMREAD_COLOR)
    return np.ascontiguousarray(img[..., ::-1])


class DatasetSplit(SequenceABC):
    """A lazily loaded split: ``len()``, indexing and iteration yield :class:`Sample`.

    Attributes:
        root: the data set folder; ``names``: class names; ``ours``: written by mgbt synth;
        ``label_format``: ``yolo-obb`` or ``dota``; ``entries``: the image files.
    """

    def __init__(
        self,
        root: Path,
        split: str,
        names: list[str],
        images: list[Path],
        label_dir: Path,
        label_format: str,
        depth_dir: Path | None,
        depth_scale: float,
        K: np.ndarray | None,
        ours: bool,
        rgb_dir: Path | None,
        frames_dir: Path | None,
        depth_range_m: float,
        image_dir: Path,
    ) -> None:
        self.root, self.split, self.names = root, split, names
        self.entries = images
        self.label_dir, self.label_format = label_dir, label_format
        self.depth_dir, self.depth_scale, self.K = depth_dir, depth_scale, K
        self.ours, self.rgb_dir, self.frames_dir = ours, rgb_dir, frames_dir
        self.depth_range_m = depth_range_m
        self.image_dir = image_dir

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._load(self.entries[i])

    def __iter__(self) -> Iterator[Sample]:
        for p in self.entries:
            yield self._load(p)

    def _rel(self, image: Path) -> Path:
        return image.relative_to(self.image_dir)

    def _load(self, image: Path) -> Sample:
        rel = self._rel(image)
        name = image.stem
        img = _read_rgb(image)
        H, W = img.shape[:2]
        K = self.K
        frame_path = None
        if self.frames_dir is not None:
            fp = (self.frames_dir / rel).with_suffix(".npz")
            if fp.exists():
                frame_path = fp
                try:
                    with np.load(fp, allow_pickle=False) as z:
                        K = np.array(z["K"], dtype=np.float64)
                except Exception as exc:  # noqa: BLE001 - any corrupt npz
                    raise MgbtError(f"{fp}: K: cannot read ({' '.join(str(exc).split())[:120]})") from None
        depth = None
        if self.depth_dir is not None:
            dp = (self.depth_dir / rel).with_suffix(".png")
            if not dp.exists():
                cands = [q for q in dp.parent.glob(dp.stem + ".*") if not q.name.startswith(".")]
                if not cands:
                    raise MgbtError(f"{dp}: depth image missing for {image.name}")
                dp = cands[0]
            if dp.suffix == ".npy":
                raw = np.load(dp, allow_pickle=False)
            else:
                raw = _read_image(dp)
            if raw.ndim != 2:
                raise MgbtError(f"{dp}: depth must be a single-channel image, got shape {raw.shape}")
            if raw.shape != (H, W):
                raise MgbtError(f"{dp}: depth is {raw.shape[0]}x{raw.shape[1]}, image is {H}x{W}")
            depth = raw.astype(np.float32)
            if raw.dtype.kind in "ui":
                depth *= np.float32(self.depth_scale)
            depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
        if self.label_format == "yolo-obb":
            lp = (self.label_dir / rel).with_suffix(".txt")
            if lp.exists():
                rboxes, classes = parse_yolo_obb(lp, W, H, len(self.names))
            else:
                rboxes, classes = np.zeros((0, 5)), np.zeros(0, np.int64)
            difficult = np.zeros(len(classes), bool)
        else:
            lp = (self.label_dir / rel).with_suffix(".txt")
            if lp.exists():
                rboxes, classes, difficult = parse_dota(lp, self.names)
            else:
                rboxes, classes, difficult = np.zeros((0, 5)), np.zeros(0, np.int64), np.zeros(0, bool)
        if self.ours:
            gbd = img
            rgb = _read_rgb((self.rgb_dir / rel).with_suffix(".png")) if self.rgb_dir is not None else None
        else:
            rgb = img
            gbd = None
            if depth is not None and K is not None and np.isfinite(depth).sum() >= 3:
                from mgbt.perception.inputs import compose_input

                try:
                    gbd = compose_input(rgb, depth, K, "gbd", self.depth_range_m)
                except ValueError:
                    gbd = None
        return Sample(
            name=name,
            image_path=image,
            rgb=rgb,
            depth=depth,
            K=K,
            rboxes=rboxes,
            classes=classes,
            image_gbd=gbd,
            difficult=difficult,
            frame_path=frame_path,
        )


def _list_images(folder: Path) -> list[Path]:
    return sorted(
        p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_EXTS and not p.name.startswith(".") and p.is_file()
    )


def read_dataset(root: str | Path, split: str = "train") -> DatasetSplit:
    """Open one split of a data set: ours (``mgbt synth``), or a user's YOLO-OBB / DOTA set.

    Args:
        root: the folder holding ``data.yaml`` (or the ``data.yaml`` itself).
        split: a key of data.yaml (``train``, ``val``, ``test``).

    Returns:
        A :class:`DatasetSplit`: a lazy sequence of :class:`Sample`.

    Raises:
        MgbtError: naming the file, for a missing or malformed data.yaml, a missing folder,
            unreadable images or depth, or bad label lines (raised when the sample loads).
    """
    root = Path(root)
    yml = root if root.is_file() else root / "data.yaml"
    if not yml.exists():
        raise MgbtError(f"{yml}: no such file (a data set needs a data.yaml)")
    doc = _load_yaml(yml)
    base = yml.parent
    if doc.get("path"):
        p = Path(str(doc["path"]))
        base = p if p.is_absolute() else (yml.parent / p)
        if not base.exists():
            base = yml.parent  # a moved data set: trust data.yaml's folder
    names = _names(yml, doc)
    block = doc.get("mgbt") if isinstance(doc.get("mgbt"), dict) else {}
    ours = bool(block.get("schema") == DATASET_SCHEMA)
    merged = {**doc, **block}
    if split not in doc or doc[split] in (None, ""):
        raise MgbtError(f"{yml}: {split}: no such split in data.yaml")
    if not isinstance(doc[split], str):
        raise MgbtError(f"{yml}: {split}: expected one image folder (a string)")
    image_dir = base / doc[split]
    if not image_dir.is_dir():
        raise MgbtError(f"{image_dir}: image folder of split {split!r} not found")
    images = _list_images(image_dir)
    yolo_dir = _swap_component(image_dir, "images", "labels")
    dota_dir = _swap_component(image_dir, "images", "labelTxt")
    fmt = str(merged.get("label_format", "")).lower()
    if fmt in ("yolo", "yolo-obb", "yolo_obb"):
        label_dir, label_format = yolo_dir, "yolo-obb"
    elif fmt == "dota":
        label_dir, label_format = dota_dir, "dota"
    elif yolo_dir.is_dir():
        label_dir, label_format = yolo_dir, "yolo-obb"
    elif dota_dir.is_dir():
        label_dir, label_format = dota_dir, "dota"
    else:
        raise MgbtError(f"{yml}: no labels for split {split!r}: expected {yolo_dir} (YOLO-OBB) or {dota_dir} (DOTA)")
    depth_dir = None
    if merged.get("depth"):
        depth_dir = _swap_component(image_dir, "images", str(merged["depth"]))
        if not depth_dir.is_dir():
            raise MgbtError(f"{yml}: depth: folder {depth_dir} not found")
    try:
        depth_scale = float(merged.get("depth_scale", 0.001))
    except (TypeError, ValueError):
        raise MgbtError(f"{yml}: depth_scale: expected a number (metres per unit)") from None
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise MgbtError(f"{yml}: depth_scale: must be a positive number of metres per unit")
    K = _intrinsics(yml, merged)
    rgb_dir = frames_dir = None
    if ours:
        if block.get("rgb"):
            rgb_dir = _swap_component(image_dir, "images", str(block["rgb"]))
        if block.get("frames"):
            frames_dir = _swap_component(image_dir, "images", str(block["frames"]))
    try:
        depth_range = float(merged.get("depth_range_m", 0.15))
    except (TypeError, ValueError):
        raise MgbtError(f"{yml}: depth_range_m: expected a number") from None
    return DatasetSplit(
        root=base,
        split=split,
        names=names,
        images=images,
        label_dir=label_dir,
        label_format=label_format,
        depth_dir=depth_dir,
        depth_scale=depth_scale,
        K=K,
        ours=ours,
        rgb_dir=rgb_dir,
        frames_dir=frames_dir,
        depth_range_m=depth_range,
        image_dir=image_dir,
    )


def iter_frames(root: str | Path, split: str = "train") -> Iterable[Path]:
    """The mgbt frame files of one split of a data set written by ``mgbt synth``."""
    d = Path(root) / "frames" / split
    return sorted(p for p in d.glob("*.npz") if not p.name.startswith("."))
