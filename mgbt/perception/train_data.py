"""A training run's data (steps 2 and 4 of :func:`mgbt.perception.train.run_training`): the
training and held-out splits of one data set or several, each frame's size in the network
(held to ``train.scale_range_px_per_m``), the network scale the frames were trained at, and the
augmented training set with its sampler. Data sets are read by :mod:`mgbt.perception.data`
(its names looked up there when called: a test replaces ``open_dataset`` there)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist

from .train_records import _Data, _Loaders

# the run's messages keep the logger they always had (one name for all of mgbt train)
log = logging.getLogger("mgbt.perception.train")

__all__ = ["training_scale_range"]


def _read_data(roots: Path | list[Path], cfg, dist_: Dist) -> _Data:
    """Step 2: the training split (``train``, or a folder without splits), the held-out
    split (``val``, at most ``train.val_max_frames``), and checks of the stored images, of
    one data set or of several together (say, your camera's frames and synthetic ones: the
    held-out frames taken from each in turn).

    Raises:
        MgbtError: no training split, or no boxes in it; data sets whose stored GBD images
            differ in channel order.
    """
    from mgbt.geometry.plane import TableFit

    from .data import network_long_sides, network_scales

    tc, dc = cfg.train, cfg.detector
    parts = [_read_one(Path(r), cfg, dist_) for r in ([roots] if isinstance(roots, (str, Path)) else roots)]
    ds, _, _, swap_rb = parts[0]
    for other in parts[1:]:
        if other[3] != swap_rb:
            raise MgbtError(
                f"{other[0].root}: its GBD images are {'BGR' if other[3] else 'RGB'}, those of {ds.root} are "
                f"{'BGR' if swap_rb else 'RGB'}: train them apart, or write them in one order"
            )
    train_samples = [s for p in parts for s in p[1]]
    val_lists = [p[2] for p in parts]
    val_samples = [v[i] for i in range(max(map(len, val_lists), default=0)) for v in val_lists if i < len(v)]
    if tc.val_max_frames and len(val_samples) > tc.val_max_frames:
        val_samples = val_samples[: tc.val_max_frames]
    n_boxes = sum(len(s.boxes) for s in train_samples)
    if n_boxes == 0:
        raise MgbtError(f"{', '.join(str(p[0].root) for p in parts)}: the training split has no boxes")
    sized = (dc.image_size, tc.scale_range_px_per_m, TableFit.of(cfg.table), dc.max_image_size)
    objects = _objects_finder(cfg)
    scales = network_scales(train_samples, *sized, progress=_cache_progress("train", dist_, "sizing"), objects=objects)
    val_long_sides = network_long_sides(val_samples, *sized, objects=objects)
    return _Data(
        [p[0] for p in parts], train_samples, val_samples, swap_rb, n_boxes,
        [n for n, _ in scales], val_long_sides, [ppm for _, ppm in scales],
    )


def _objects_finder(cfg):
    """What :func:`~mgbt.perception.data.network_scales` needs to measure a frame's table
    scale at its objects (``detector.scale_at: objects``), as the detector does; None: at the axis."""
    from .data import ObjectsScale

    dc = cfg.detector
    return ObjectsScale.of(dc) if dc.scale_at == "objects" else None


def _read_one(root: Path, cfg, dist_: Dist):
    """One data set of step 2: ``(DataSet, train samples, val samples, swap_rb)``."""
    from .data import check_channel_order, check_depth_range, label_files, open_dataset, read_split

    dc = cfg.detector
    ds = open_dataset(root)
    if "train" in ds.splits:
        train_split = "train"
    elif ds.splits == [""]:
        train_split = ""
    else:
        raise MgbtError(f"{ds.root}: no 'train' split (found: {', '.join(ds.splits)})")
    train_samples = read_split(ds, train_split, cfg.class_names, dc.input)
    has_val = "val" in ds.splits and bool(label_files(ds, "val"))
    val_samples = read_split(ds, "val", cfg.class_names, dc.input) if has_val else []
    if not val_samples and dist_.main:
        log.warning("%s: no 'val' split: no held-out evaluation; best.pt is the last epoch", ds.root)
    swap_rb = False
    if dc.input in ("gbd", "rgbd"):
        check_depth_range(ds, dc.depth_range_m)  # stored GBD: encoded as the config's
        swap_rb = bool(check_channel_order(train_samples[0], dc.depth_range_m))  # stored GBD only
    return ds, train_samples, val_samples, swap_rb


def _cache_progress(what: str, dist_: Dist, doing: str = "caching"):
    """A callback logging image caching (or another pass over the images) every 10 s (rank 0), or None."""
    if not dist_.main:
        return None
    last = [0.0]

    def cb(i, n):
        now = time.time()
        if i == n or now - last[0] > 10:
            last[0] = now
            log.info("%s %s images: %d/%d", doing, what, i, n)

    return cb


def _make_loaders(cfg, data: _Data, anchors, dist_: Dist) -> _Loaders:
    """Step 4: the augmented training set (augmentation seeded per seed, epoch, sample),
    its sampler (this rank's shard, shuffled by the seed), and the held-out set (rank 0).

    Raises:
        MgbtError: fewer training frames than one batch per process.
    """
    from torch.utils.data import DistributedSampler

    from .data import ObbDataset

    tc, dc = cfg.train, cfg.detector
    train_ds = ObbDataset(
        data.train_samples,
        dc.input,
        dc.image_size,
        anchors,
        tc,
        augment=True,
        seed=tc.seed,
        cache=tc.cache,
        swap_rb=data.swap_rb,
        progress=_cache_progress("train", dist_),
        depth_range_m=dc.depth_range_m,
        fill_holes_px=dc.fill_holes_px,
        long_sides=data.long_sides,
        px_per_m=data.px_per_m,
    )
    val_ds = None
    if data.val_samples and dist_.main:
        val_ds = ObbDataset(
            data.val_samples, dc.input, dc.image_size, anchors, tc, augment=False, cache=tc.cache, swap_rb=data.swap_rb,
            depth_range_m=dc.depth_range_m, fill_holes_px=dc.fill_holes_px, long_sides=data.val_long_sides,
        )
    sampler = DistributedSampler(
        train_ds, num_replicas=dist_.world, rank=dist_.rank, shuffle=True, seed=tc.seed, drop_last=True
    )
    steps_per_epoch = len(sampler) // tc.batch_size
    if steps_per_epoch == 0:
        raise MgbtError(
            f"{data.sets[0].root}: {len(data.train_samples)} training frames are fewer than batch_size {tc.batch_size}"
            f" x {dist_.world} process(es)"
        )
    return _Loaders(train_ds, val_ds, sampler, steps_per_epoch, tc.epochs * steps_per_epoch)


def training_scale_range(samples, cfg, max_samples: int = 200, seed: int = 0) -> list[float] | None:
    """Network pixels per metre of table where the optical axis meets it, or at the frame's
    objects with ``detector.scale_at: objects`` (the figure
    :meth:`~mgbt.perception.detector.YoloDetector.network_size` holds frames to), 2nd to 98th
    percentile over up to ``max_samples`` training frames (seeded choice); None when no sample
    has depth and K (stored GBD images only) or no table plane is found.

    Each frame counts as :func:`~mgbt.perception.encode.letterbox_params` scales it for the
    network (its long side to ``detector.image_size``); the augmentation's zoom is not counted.
    With ``train.scale_range_px_per_m`` set, the frames were held to that range: it is the
    answer, and no frame is read.
    """
    if cfg.train.scale_range_px_per_m is not None:
        return [float(v) for v in cfg.train.scale_range_px_per_m]
    from mgbt.frame.derived import frame_table_plane
    from mgbt.geometry.plane import TableFit

    from .data import has_geometry, sample_frame
    from .encode import table_px_per_m

    usable = [s for s in samples if has_geometry(s)]
    if not usable:
        return None
    rng = np.random.default_rng(seed)
    pick = sorted(rng.choice(len(usable), size=min(max_samples, len(usable)), replace=False))
    fit = TableFit.of(cfg.table)
    objects = _objects_finder(cfg)
    values = []
    for i in pick:
        try:
            frame = sample_frame(usable[int(i)])
            plane = frame_table_plane(frame, fit)
        except (MgbtError, ValueError):
            continue
        # measured where the detector will measure it (detector.scale_at)
        ppm = objects.px_per_m(frame, fit) if objects is not None else table_px_per_m(frame.K, plane.normal, plane.offset)
        if ppm is not None:
            values.append(ppm * cfg.detector.image_size / max(frame.depth.shape))
    if not values:
        return None
    lo, hi = np.percentile(values, [2.0, 98.0])
    return [round(float(lo), 1), round(float(hi), 1)]
