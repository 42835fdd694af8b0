"""``mgbt train``: train the rotated-box detector on a YOLO-OBB / DOTA data set.

One process, or many under ``torchrun`` (DistributedDataParallel: gloo on CPU, nccl on
GPUs; detected from the ``RANK`` / ``WORLD_SIZE`` environment variables). Each rank reads
its shard of every epoch (``DistributedSampler``); rank 0 alone evaluates, logs and writes.

The run folder ``--out`` holds::

    last.pt           checkpoint after every epoch (and on a budget stop or Ctrl-C), atomic;
                      --resume continues from it, mid-epoch included
    best.pt           weights file (EMA) with the best held-out mAP50 (ArIOU); loadable
                      by the detector: --set detector.weights=runs/NAME/best.pt
    metrics.jsonl     one line per epoch (losses, val metrics, minutes)
    model_card.json   what was trained, on what, how long, how well

Determinism: seeds for torch, numpy and random; augmentation seeded per (seed, epoch,
sample); epoch order from the sampler's seed. Two runs of the same command give the same
weights (one process; the learning-rate schedule follows the --minutes budget only when
the budget, not the epoch count, ends the run).

The learning rate warms up linearly, then follows a cosine over the run's progress, which
is the larger of the share of steps done and the share of the --minutes budget spent, so
a run cut by its budget still ends annealed.

Precision (``train.precision``): the forward pass runs under bfloat16 autocast where the
device has fast bf16 arithmetic (``auto``; on this project's Xeon, AMX: 1.7x the steps a
minute of float32, 2.0x with ``train.compile``), with weights, optimiser, loss and EMA in
float32; activations are channels-last. The weights' card records which it was
(``training.precision``, ``training.compiled``).

:func:`run_training` reads as its steps, each a function below it in order: config (or
the checkpoint), data, network, loaders, the loop (epoch, end of epoch, checkpoint), card
and export. The processes of a torchrun are :mod:`mgbt.perception.distributed`; the
progress bar, model card and export are :mod:`mgbt.perception.train_report`. (About 800
lines: the steps of one run stay in one file, to be read top to bottom.)
"""

from __future__ import annotations

import copy
import json
import logging
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist
from mgbt.perception.precision import forward_at, resolve_precision
from mgbt.perception.train_report import Progress, command_line, export_weights, model_card

log = logging.getLogger(__name__)

__all__ = ["TrainOptions", "TrainResult", "run_training", "validate", "resolve_precision", "forward_at"]

CKPT_FORMAT = "mgbt.train-checkpoint/v1"


@dataclass
class TrainOptions:
    data: Path | list[Path]  # one data set folder, or several trained on together
    out: Path
    config: Path | None = None
    overrides: list[str] = field(default_factory=list)
    epochs: int | None = None
    minutes: float | None = None
    resume: bool = False
    export: Path | None = None
    progress: bool = True
    init: Path | None = None  # start from these weights (fine-tune) instead of a random network


@dataclass
class TrainResult:
    """What a training run leaves (every rank gets one; files only on rank 0)."""

    model: object  # the trained network (nn.Module, not the DDP wrapper)
    ema: object  # the EMA network
    rank: int
    world_size: int
    summary: dict
    seen_indices: list[int]


# --------------------------------------------------------------------------- helpers


def _seed_all(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def _param_groups(model, weight_decay: float):
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (decay if p.ndim > 1 else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


class _Ema:
    """Exponential moving average of a model's weights, ramped in (YOLOv5's ModelEMA)."""

    def __init__(self, model, decay: float, tau: float = 1000.0) -> None:
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.tau = tau
        self.updates = 0

    def update(self, model) -> None:
        import torch

        self.updates += 1
        d = self.decay * (1.0 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.module.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1.0 - d)
                else:
                    v.copy_(msd[k])


def _lr_at(step: int, progress: float, tc) -> float:
    if tc.warmup_steps and step < tc.warmup_steps:
        return tc.lr * (step + 1) / tc.warmup_steps
    p = min(max(progress, 0.0), 1.0)
    lo = tc.lr * tc.final_lr_fraction
    return lo + 0.5 * (tc.lr - lo) * (1.0 + math.cos(math.pi * p))


def _model_px_sizes(samples, long_sides) -> np.ndarray:
    """(N, 2) box sizes in network pixels (each sample at its long side), for the anchors."""
    out = []
    for s, n in zip(samples, long_sides):
        r = n / max(s.hw)
        if len(s.boxes):
            out.append(s.boxes[:, 2:4] * r)
    return np.concatenate(out) if out else np.zeros((0, 2))


def _config_from_json(d: dict):
    from mgbt.config import Config

    return Config.model_validate(d)


def _with_train(cfg, **upd):
    return cfg.model_copy(update={"train": cfg.train.model_copy(update=upd)})


# --------------------------------------------------------------------------- validation


def validate(model, dataset, anchors, cfg, batch_size: int = 16, device=None) -> dict:
    """mAP50 (ArIOU and IoU) and errors of ``model`` on an un-augmented dataset, model pixels."""
    import torch

    from .encode import decode_candidates, postprocess
    from .evaluate import evaluate_detections
    from .detections import Detections

    from .model import fuse_conv_bn

    model = fuse_conv_bn(copy.deepcopy(model).eval())  # BatchNorm folded: faster, same outputs
    dets, gts = [], []
    angle_output = bool(model.spec.angle_output)
    with torch.no_grad():
        for s in range(0, len(dataset), batch_size):
            items = [dataset.item_numpy(i) for i in range(s, min(s + batch_size, len(dataset)))]
            x = torch.from_numpy(np.stack([it[0] for it in items])).permute(0, 3, 1, 2).float().div_(255.0).contiguous()
            if device is not None:
                x = x.to(device)
            raw = [r.float().cpu() for r in model(x)]
            res = postprocess(
                decode_candidates(raw, anchors, angle_output, cfg.train.eval_score_threshold),
                None,
                None,
                cfg.train.eval_score_threshold,
                cfg.detector.nms_threshold,
                cfg.detector.nms_metric,
                cfg.detector.max_detections,
                multi_label=cfg.train.eval_multi_label,
            )
            for (b, c, sc), it in zip(res, items):
                dets.append(Detections(b, c, sc))
                gts.append((it[1], it[2]))
    return evaluate_detections(
        dets, gts, cfg.class_names, [c.covered for c in cfg.classes], cfg.detector.score_threshold
    )


# --------------------------------------------------------------------------- the run
#
# run_training reads as its steps. Each step is a function; what a step hands to the next is
# a small record. The order of the steps is the order of every draw from the seeded
# generators (the network's initial weights after the data, the sampler's order after the
# network), so it must not change: the same seed gives the same weights.


@dataclass
class _Init:
    """``--init``: the weights a new run starts from."""

    path: Path
    state_dict: dict
    meta: dict  # their metadata (network spec, anchors, ...)
    record: dict  # what the card's training.init_from says of them


@dataclass
class _Run:
    """The run's config and, when resuming, its checkpoint (step 1)."""

    cfg: object
    ckpt: dict | None  # the checkpoint of --resume, or None
    meta: dict  # the checkpoint's metadata ({} on a new run)
    minutes: float | None  # the --minutes budget (the checkpoint's, when resuming without one)
    budget_s: float | None
    threads: int
    init: _Init | None = None  # --init on a new run


@dataclass
class _Data:
    """The data set read (step 2)."""

    sets: list  # the DataSets, in --data order
    train_samples: list
    val_samples: list
    swap_rb: bool  # stored GBD images in BGR order
    n_boxes: int
    long_sides: list  # each training frame's long side in the network (train.scale_range_px_per_m)
    val_long_sides: list
    px_per_m: list  # ... and the network px/m of its table at that long side (None: unknown)


@dataclass
class _Net:
    """The network, its EMA and optimiser, and their anchors (step 3)."""

    anchors: object
    spec: object
    model: object  # the network (nn.Module)
    ema: _Ema
    opt: object
    train_model: object  # the network, or its DDP wrapper
    n_params: int
    precision: str = "fp32"  # train.precision made concrete for this device: bf16 | fp32
    eager_model: object = None  # train_model before torch.compile (train.compile), to fall back to


@dataclass
class _State:
    """Where the run is: what the checkpoint stores and the loop moves on."""

    epoch: int = 0
    step: int = 0  # the next step of ``epoch``
    g: int = 0  # steps done in all
    best: float = -1.0  # the best epoch's score (held-out mAP50 ArIOU, or the step count without val)
    best_epoch: int = -1
    history: list = field(default_factory=list)  # one metrics record per epoch
    done: bool = False  # a finished run resumed: nothing left but the export
    elapsed_prev: float = 0.0  # seconds trained in earlier sessions
    session0: float = field(default_factory=time.time)

    def elapsed(self) -> float:
        """Seconds trained, this session and the earlier ones."""
        return self.elapsed_prev + (time.time() - self.session0)


@dataclass
class _Loaders:
    """The augmented training set with its sampler, and the held-out set (step 4)."""

    train_ds: object
    val_ds: object | None
    sampler: object
    steps_per_epoch: int
    total_steps: int


def run_training(opts: TrainOptions) -> TrainResult:
    """Train (or resume, or only export a finished run). See the module docstring.

    The steps: 1. config (or the checkpoint of ``--resume``), 2. data, 3. anchors, network,
    EMA, optimiser (and the checkpoint's state), 4. the data loaders, 5. the loop, epoch by
    epoch, with a checkpoint after each, 6. the model card and the export.
    """
    import torch

    from mgbt.atomic import check_out_dir, check_out_file

    wall0 = time.time()
    if opts.export is not None:  # before any work (and before --out is made)
        check_out_file(opts.export, "--export")
    out = check_out_dir(opts.out)  # a run folder that cannot be written fails now, not after the run
    dist_ = Dist()
    ckpt_path = out / "last.pt"
    try:
        run = _load_run(opts, out, ckpt_path)
        exported = _export_finished_run(opts, out, run, dist_)
        if exported is not None:
            return exported
        cfg = run.cfg
        torch.set_num_threads(run.threads)
        _seed_all(cfg.train.seed)
        data = _read_data(opts.data, cfg, dist_)
        net = _build_network(cfg, data, run.ckpt, run.meta, dist_, run.init)
        state = _resume_state(run, net, opts)
        loaders = _make_loaders(cfg, data, net.anchors, dist_)
        run_meta = _run_meta(cfg, run, data, net)
        if dist_.main:
            out.mkdir(parents=True, exist_ok=True)
            _log_start(cfg, run, data, net, loaders, dist_)
        state.session0 = time.time()  # this session's clock starts with the loop (data caching is not training)
        ckpt = _Checkpoint(ckpt_path, run_meta, net, state, dist_)
        seen = _train_loop(opts, out, cfg, run, net, loaders, state, ckpt, dist_)
        summary = _finish(opts, out, run, data, net, loaders, state, run_meta, dist_, wall0)
        dist_.barrier()
        return TrainResult(net.model, net.ema.module, dist_.rank, dist_.world, summary, seen)
    finally:
        dist_.close()


def _load_run(opts: TrainOptions, out: Path, ckpt_path: Path) -> _Run:
    """Step 1: the config of a new run, or the checkpoint and config of ``--resume``.

    Raises:
        MgbtError: ``out`` holds a run and ``--resume`` was not given; a checkpoint that
            cannot be read or is not ours.
    """
    import torch

    from mgbt.config import load_config

    ckpt = None
    if ckpt_path.exists():
        if not opts.resume:
            raise MgbtError(f"{out}: already holds a run (last.pt); pass --resume to continue it, or another --out")
        try:
            ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise MgbtError(f"{ckpt_path}: cannot read the checkpoint ({type(exc).__name__})") from None
        if not isinstance(ckpt, dict) or ckpt.get("format") != CKPT_FORMAT:
            raise MgbtError(f"{ckpt_path}: not an mgbt training checkpoint")
        try:
            meta = json.loads(ckpt["meta"])
            cfg = _config_from_json(meta["config"])
        except MgbtError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise MgbtError(f"{ckpt_path}: damaged checkpoint metadata ({type(exc).__name__}: {exc!s:.120})") from None
        if opts.overrides:
            log.warning("--resume: the run's own config is used; --set is ignored")
    else:
        cfg = load_config(opts.config, opts.overrides)
        meta = {}
    if opts.epochs is not None:
        cfg = _with_train(cfg, epochs=int(opts.epochs))
    init = None
    if opts.init is not None:
        if ckpt is not None:
            log.warning("--resume: the run continues from its checkpoint; --init is ignored")
        else:
            cfg, init = _read_init(Path(opts.init), cfg)
    if cfg.detector.scale_at == "auto":
        # where the frames' table scale is measured: as the --init weights were trained
        # (what the detector will do with the result), else at the optical axis
        from .detector import weights_scale_at

        at = weights_scale_at(init.meta) if init is not None else "axis"
        cfg = cfg.model_copy(update={"detector": cfg.detector.model_copy(update={"scale_at": at})})
    minutes = opts.minutes if opts.minutes is not None else meta.get("minutes")
    budget_s = float(minutes) * 60.0 if minutes else None
    threads = cfg.train.num_threads or cfg.detector.num_threads
    return _Run(cfg, ckpt, meta, minutes, budget_s, threads, init)


def _read_init(path: Path, cfg) -> tuple[object, _Init]:
    """``--init``: the weights a new run starts from (fine-tuning, say the shipped detector on
    your own camera's frames), checked against the config, and the config they train with:
    their network and anchors replace ``detector.*``'s architecture and the k-means of the
    boxes; with ``train.scale_range_px_per_m`` unset, frames are held to the network scale the
    weights were trained at (what the detector will hold them to).

    Returns:
        ``(cfg, the weights)``.

    Raises:
        WeightsError: not readable weights. MgbtError: input mode, angle mode or classes
            differ from the config's.
    """
    from .weights import file_sha256, load_weights

    sd, meta = load_weights(path)
    dc = cfg.detector
    mode = meta["anchors"].get("mode") if isinstance(meta.get("anchors"), dict) else None
    for what, theirs, ours, key in (
        ("input", meta["input"], dc.input, "detector.input"),
        ("angle mode", mode, dc.angle_mode, "detector.angle_mode"),
    ):
        if theirs != ours:
            raise MgbtError(f"--init {path}: the weights' {what} is {theirs}, the config's {ours} (--set {key}={theirs})")
    if list(meta["classes"]) != list(cfg.class_names):
        raise MgbtError(
            f"--init {path}: the weights' classes ({', '.join(meta['classes'])}) are not the config's"
            f" ({', '.join(cfg.class_names)}); fine-tuning keeps the classes"
        )
    if int(meta["image_size"]) != int(dc.image_size):
        raise MgbtError(f"--init {path}: the weights' image size is {meta['image_size']}, the config's {dc.image_size}")
    held = meta.get("scale_range_px_per_m")
    if cfg.train.scale_range_px_per_m is None and held is not None:
        cfg = _with_train(cfg, scale_range_px_per_m=(float(held[0]), float(held[1])))
        log.info("--init: frames held to the weights' network scale %s px/m", held)
    record = {
        "weights": path.name,
        "sha256": file_sha256(path),
        "steps": meta.get("global_step"),
        "elapsed_min": meta.get("elapsed_min"),
        "init": (meta.get("init") or None),  # what those weights started from, if anything
    }
    return cfg, _Init(path, sd, meta, record)


def _export_finished_run(opts: TrainOptions, out: Path, run: _Run, dist_: Dist) -> TrainResult | None:
    """``--resume --export`` of a finished run: its ``best.pt`` and card exported as step 6
    exports them, without reading and caching the data again (minutes for thousands of
    frames). None when the run is not finished or has no card (the full path then runs)."""
    from .model import ModelSpec, RotatedYolo
    from .weights import read_model_card

    finished = bool(run.meta.get("done")) and opts.epochs is None and opts.minutes is None
    best = out / "best.pt"
    if not (opts.export is not None and run.ckpt is not None and finished and best.is_file()):
        return None
    card = read_model_card(best)
    if not isinstance(card, dict) or not isinstance(card.get("training"), dict):
        return None
    training = {**card["training"], "commands": list(card["training"].get("commands", [])) + [command_line()]}
    card = {**card, "training": training}
    if dist_.main:
        export_weights(best, Path(opts.export), card)
    spec = ModelSpec.from_json(run.meta["spec"])
    model, ema = RotatedYolo(spec), RotatedYolo(spec)
    model.load_state_dict(run.ckpt["model"])
    ema.load_state_dict(run.ckpt["ema"])
    summary = {k: v for k, v in training.items() if k != "commands"} | {"exported": str(opts.export)}
    dist_.barrier()
    return TrainResult(model, ema, dist_.rank, dist_.world, summary, [])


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


def _build_network(cfg, data: _Data, ckpt: dict | None, meta: dict, dist_: Dist, init: _Init | None = None) -> _Net:
    """Step 3: the anchors (k-means of the training boxes, paper §III-B; or the
    checkpoint's), the network (biases set from the boxes per image on a new run), its EMA
    and the AdamW optimiser, wrapped for DDP under torchrun.

    Raises:
        MgbtError: ``angle_mode=paper`` with angles that do not divide into the scales.
    """
    import torch

    from .anchors import AnchorSet, build_anchors, kmeans_sizes
    from .model import ModelSpec, RotatedYolo, count_parameters

    tc, dc = cfg.train, cfg.detector
    if ckpt is not None:
        anchors = AnchorSet.from_json(meta["anchors"])
        spec = ModelSpec.from_json(meta["spec"])
    elif init is not None:  # --init: the weights' own network and anchors
        anchors = AnchorSet.from_json(init.meta["anchors"])
        spec = ModelSpec.from_json(init.meta["spec"])
    else:
        ns = len(dc.strides)
        k = dc.anchors_per_scale * ns
        if dc.angle_mode == "paper":
            k = len(dc.anchor_angles_deg)
            if k % ns:
                raise MgbtError(f"detector.angle_mode=paper: {k} angles (one per anchor) do not divide into {ns} scales")
        sizes = kmeans_sizes(_model_px_sizes(data.train_samples, data.long_sides), k, seed=tc.seed)
        anchors = build_anchors(sizes, dc.anchor_angles_deg, dc.strides, dc.angle_mode, dc.angle_residual_deg, dc.cells)
        spec = ModelSpec.from_config(dc, len(cfg.class_names), anchors.per_scale)
    model = RotatedYolo(spec)  # draws the initial weights: after the seed, before anything else draws
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.momentum = tc.bn_momentum
    if init is not None and ckpt is None:
        try:
            model.load_state_dict(init.state_dict, strict=True)  # every tensor is the file's
        except RuntimeError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise MgbtError(f"--init {init.path}: the tensors do not fit the network in its metadata ({first})") from None
    elif ckpt is None:
        model.init_biases(objects_per_image=max(1.0, data.n_boxes / len(data.train_samples)), image_size=dc.image_size)
    # channels-last: oneDNN's convolutions run 1.1-1.3x faster in that memory order here
    model.to(dist_.device, memory_format=torch.channels_last)
    ema = _Ema(model, tc.ema_decay)
    opt = torch.optim.AdamW(_param_groups(model, tc.weight_decay), lr=tc.lr, betas=(0.9, 0.999))
    train_model = model
    if dist_.enabled:
        from torch.nn.parallel import DistributedDataParallel as DDP

        train_model = DDP(model, device_ids=[dist_.device] if dist_.device.type == "cuda" else None)
    precision = resolve_precision(tc.precision, dist_.device)
    eager = train_model
    if tc.compile:
        train_model = torch.compile(train_model)  # compiled on the first step
    return _Net(anchors, spec, model, ema, opt, train_model, count_parameters(model), precision, eager)


def _resume_state(run: _Run, net: _Net, opts: TrainOptions) -> _State:
    """Where the run starts: the beginning, or (``--resume``) the checkpoint's weights,
    optimiser, position and history. A finished run resumed without ``--epochs`` or
    ``--minutes`` is ``done``: only the export is left."""
    ckpt = run.ckpt
    if ckpt is None:
        return _State()
    net.model.load_state_dict(ckpt["model"])
    net.ema.module.load_state_dict(ckpt["ema"])
    net.ema.updates = int(ckpt.get("ema_updates", 0))
    net.opt.load_state_dict(ckpt["optimizer"])
    return _State(
        epoch=int(ckpt["epoch"]),
        step=int(ckpt["step_in_epoch"]),
        g=int(ckpt["global_step"]),
        best=float(ckpt["best"]),
        best_epoch=int(ckpt["best_epoch"]),
        history=run.meta.get("history", []),
        done=bool(run.meta.get("done", False)) and opts.epochs is None and opts.minutes is None,
        elapsed_prev=float(ckpt["elapsed_s"]),
    )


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


def _run_meta(cfg, run: _Run, data: _Data, net: _Net) -> dict:
    """What the checkpoint, the weights and the model card say about the run."""
    dc = cfg.detector
    ds, train_samples = data.sets[0], data.train_samples
    data_summary = {
        "root": str(ds.root),
        "format": ds.label_format,
        "train_frames": len(train_samples),
        "val_frames": len(data.val_samples),
        "train_boxes": int(data.n_boxes),
        "data_yaml": ds.meta,
        "channel_order": "bgr" if data.swap_rb else "rgb",
        "images_hold": ds.input,
        "input_sources": {k: sum(s.source == k for s in train_samples) for k in sorted({s.source for s in train_samples})},
    }
    if len(data.sets) > 1:  # several --data: each one's own summary too
        data_summary["sets"] = [
            {"root": str(d.root), "format": d.label_format, "data_yaml": d.meta, "images_hold": d.input} for d in data.sets
        ]
    if cfg.train.scale_range_px_per_m is not None:
        held = [n for n in data.long_sides if n != dc.image_size]
        data_summary["held_to_scale"] = {"frames_resized": len(held), "long_side_max": max(held, default=dc.image_size)}
    return {
        "config": cfg.model_dump(mode="json"),
        "anchors": net.anchors.to_json(),
        "spec": net.spec.to_json(),
        "classes": cfg.class_names,
        "covered": [c.covered for c in cfg.classes],
        "input": dc.input,
        "image_size": dc.image_size,
        "depth_range_m": dc.depth_range_m,
        "params": net.n_params,
        # the network scale of the training frames: the detector letterboxes other cameras to it
        "scale_range_px_per_m": training_scale_range(train_samples, cfg),
        "scale_at": cfg.detector.scale_at if cfg.detector.scale_at != "auto" else "axis",
        "data": data_summary,
        "minutes": run.minutes,
        # --init: the weights this run started from (a resumed run keeps its own record)
        "init": run.init.record if run.init is not None else run.meta.get("init"),
        "started": run.meta.get("started", time.strftime("%Y-%m-%dT%H:%M:%S")),
        "commands": list(run.meta.get("commands", [])) + [command_line()],
    }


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


def _log_start(cfg, run: _Run, data: _Data, net: _Net, loaders: _Loaders, dist_: Dist) -> None:
    tc, dc = cfg.train, cfg.detector
    log.info(
        "mgbt train: %s params, %d anchors (%s), input %s %dpx, %d train / %d val frames, "
        "%d steps/epoch x %d epochs, batch %d x %d process(es), %d threads, %s%s",
        f"{net.n_params / 1e6:.2f}M",
        sum(net.anchors.per_scale),
        net.anchors.mode + ("" if net.anchors.cells == "centre" else f", {net.anchors.cells} cells"),
        dc.input,
        dc.image_size,
        len(data.train_samples),
        len(data.val_samples),
        loaders.steps_per_epoch,
        tc.epochs,
        tc.batch_size,
        dist_.world,
        run.threads,
        net.precision,
        f", budget {run.minutes} min" if run.minutes else "",
    )


class _Checkpoint:
    """Step 5's files: ``last.pt`` (everything to resume from) and the meta of a weights file."""

    def __init__(self, path: Path, run_meta: dict, net: _Net, state: _State, dist_: Dist) -> None:
        self.path = path
        self.run_meta = run_meta
        self.net = net
        self.state = state
        self.dist = dist_

    def save(self, finished: bool) -> None:
        """Write ``last.pt`` atomically (rank 0)."""
        from .weights import atomic_torch_save

        if not self.dist.main:
            return
        net, st = self.net, self.state
        m = dict(self.run_meta)
        m["history"] = st.history
        m["done"] = finished
        atomic_torch_save(
            {
                "format": CKPT_FORMAT,
                "model": {k: v.detach().cpu() for k, v in net.model.state_dict().items()},
                "ema": {k: v.detach().cpu() for k, v in net.ema.module.state_dict().items()},
                "ema_updates": net.ema.updates,
                "optimizer": net.opt.state_dict(),
                "epoch": st.epoch,
                "step_in_epoch": st.step,
                "global_step": st.g,
                "elapsed_s": st.elapsed(),
                "best": st.best,
                "best_epoch": st.best_epoch,
                "meta": json.dumps(m),
            },
            self.path,
        )

    def weights_meta(self, val_metrics: dict | None) -> dict:
        """The metadata of ``best.pt``: what the detector needs to load it, and how it scored."""
        rm, st = self.run_meta, self.state
        m = {k: rm[k] for k in ("spec", "anchors", "classes", "covered", "input", "image_size")}
        m.update(
            depth_range_m=rm["depth_range_m"],
            scale_range_px_per_m=rm["scale_range_px_per_m"],
            scale_at=rm.get("scale_at", "axis"),  # a run begun before it was recorded: the axis
            config=rm["config"],
            params=rm["params"],
            data=rm["data"],
            val_metrics=val_metrics,
            epoch=st.epoch,
            global_step=st.g,
            elapsed_min=round(st.elapsed() / 60.0, 2),
        )
        if rm.get("init"):
            m["init"] = rm["init"]
        return m


def _train_loop(
    opts, out: Path, cfg, run: _Run, net: _Net, loaders: _Loaders, state: _State, ckpt: _Checkpoint, dist_: Dist
) -> list[int]:
    """Step 5: epoch after epoch until ``train.epochs`` or the budget; a checkpoint after
    each epoch (and on Ctrl-C, then re-raised). Returns the sample indices this rank saw."""
    tc = cfg.train
    prog = Progress(dist_.main and opts.progress, tc.epochs, loaders.steps_per_epoch, run.budget_s)
    seen: list[int] = []
    stop = state.done
    eval_s = 0.0
    start_epoch = state.epoch
    try:
        with prog:
            epoch = start_epoch
            while not stop and epoch < tc.epochs:
                first = state.step if epoch == start_epoch else 0
                sums, n_sum, lr, stop = _train_epoch(
                    epoch, first, cfg, run, net, loaders, state, prog, seen, eval_s, dist_
                )
                if n_sum == 0:  # the budget was spent before this epoch's first step
                    break
                finished_epoch, eval_s = _end_epoch(
                    epoch, sums, n_sum, lr, out, cfg, net, loaders, state, ckpt, prog, eval_s, dist_
                )
                ckpt.save(finished=stop or state.epoch >= tc.epochs)
                dist_.barrier()
                if finished_epoch:
                    epoch += 1
    except KeyboardInterrupt:
        ckpt.save(finished=False)
        if dist_.main:
            log.info("interrupted: checkpoint written to %s (continue with --resume)", ckpt.path)
        raise
    return seen


def _train_epoch(
    epoch: int, first: int, cfg, run: _Run, net: _Net, loaders: _Loaders, state: _State, prog, seen: list,
    eval_s: float, dist_: Dist,
) -> tuple[dict, int, float | None, bool]:
    """One epoch's steps from step ``first``: the learning rate by :func:`_lr_at`, the loss
    (paper eq. 2), a clipped AdamW step, the EMA. Returns the summed loss parts, the number
    of steps, the last learning rate, and whether the budget stopped it.

    Raises:
        MgbtError: the loss is not finite.
    """
    import torch
    from torch.utils.data import DataLoader

    from .data import collate
    from .loss import LossWeights, yolo_loss

    tc = cfg.train
    weights_ = LossWeights(
        tc.box_weight, tc.angle_weight, tc.obj_weight, tc.noobj_weight, tc.cls_weight, tc.probiou_weight, tc.objectness_iou
    )
    state.epoch = epoch
    loaders.sampler.set_epoch(epoch)
    loaders.train_ds.set_epoch(epoch)
    idx = list(loaders.sampler)
    batches = [idx[i * tc.batch_size : (i + 1) * tc.batch_size] for i in range(loaders.steps_per_epoch)]
    state.step = first
    loader = DataLoader(loaders.train_ds, batch_sampler=batches[first:], collate_fn=collate, num_workers=tc.workers)
    net.train_model.train()
    sums: dict[str, float] = {}
    n_sum = 0
    lr = None
    prog.start_epoch(epoch, first)
    for k, (imgs, pos, ign, _, _) in enumerate(loader, start=first):
        if dist_.any_flag(bool(run.budget_s and state.elapsed() >= run.budget_s)):
            return sums, n_sum, lr, True
        seen.extend(batches[k])
        t_step = time.time()
        frac = state.g / max(loaders.total_steps, 1)
        if run.budget_s:
            frac = max(frac, state.elapsed() / run.budget_s)
        lr = _lr_at(state.g, frac, tc)
        for gr in net.opt.param_groups:
            gr["lr"] = lr
        x = imgs.to(dist_.device, non_blocking=True).float().div_(255.0)
        try:
            outs = forward_at(net.train_model, x, net.precision, dist_.device)
        except Exception as exc:  # torch.compile fails on the first call (no compiler, ...)
            if net.train_model is net.eager_model:
                raise
            from mgbt.errors import one_line

            log.warning(
                "train.compile: the network did not compile (%s); training it uncompiled",
                one_line(exc, 160) or type(exc).__name__,
            )
            net.train_model = net.eager_model
            outs = forward_at(net.train_model, x, net.precision, dist_.device)
        loss, parts = yolo_loss(
            outs, pos.to(dist_.device), ign.to(dist_.device), net.anchors, net.spec.num_classes, weights_, tc.ignore_threshold
        )
        if not torch.isfinite(loss):
            raise MgbtError(
                f"training diverged at epoch {epoch} step {k} (loss {float(loss)}); lower train.lr or check the labels"
            )
        net.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.model.parameters(), tc.grad_clip)
        net.opt.step()
        net.ema.update(net.model)
        state.g += 1
        state.step = k + 1
        for kk, v in parts.items():
            sums[kk] = sums.get(kk, 0.0) + v
        sums["loss"] = sums.get("loss", 0.0) + float(loss.detach())
        n_sum += 1
        prog.step(k + 1, float(loss.detach()), parts, time.time() - t_step, state.elapsed(), lr, eval_s)
    return sums, n_sum, lr, False


def _end_epoch(
    epoch: int, sums: dict, n_sum: int, lr: float, out: Path, cfg, net: _Net, loaders: _Loaders, state: _State,
    ckpt: _Checkpoint, prog, eval_s: float, dist_: Dist,
) -> tuple[bool, float]:
    """After an epoch (or the part of it the budget left): ranks agree on the weights; rank
    0 evaluates the EMA on the held-out set, appends to ``metrics.jsonl`` and keeps
    ``best.pt``. Returns whether the epoch was complete, and the evaluation's seconds."""
    from .weights import save_weights

    dist_.sync_module(net.model)
    dist_.sync_module(net.ema.module)
    finished_epoch = state.step >= loaders.steps_per_epoch
    if finished_epoch:
        state.epoch, state.step = epoch + 1, 0
    rec = {
        "epoch": epoch + 1,
        "complete": finished_epoch,
        "steps": state.g,
        "lr": lr,
        "minutes": round(state.elapsed() / 60.0, 3),
    }
    rec.update({kk: round(v / max(n_sum, 1), 5) for kk, v in sums.items()})
    if dist_.main:
        vm = None
        if loaders.val_ds is not None:
            t_e = time.time()
            vm = validate(net.ema.module, loaders.val_ds, net.anchors, cfg, device=dist_.device)
            eval_s = time.time() - t_e
            rec.update(
                {
                    "val_map50_ariou": vm["map50_ariou"],
                    "val_map50_iou": vm["map50_iou"],
                    "val_map50_ariou_covered": vm.get("map50_ariou_covered"),
                    "val_angle_error_deg_median": vm["angle_error_deg_median"],
                    "val_center_error_px_median": vm["center_error_px_median"],
                }
            )
        score = (vm["map50_ariou"] or 0.0) if vm is not None else float(state.g)
        state.history.append(rec)
        with open(out / "metrics.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(rec) + "\n")
        if score > state.best:
            state.best, state.best_epoch = score, epoch + 1
            save_weights(out / "best.pt", net.ema.module.state_dict(), ckpt.weights_meta(vm), half=False)
        prog.epoch_done(rec)
    return finished_epoch, eval_s


def _finish(
    opts, out: Path, run: _Run, data: _Data, net: _Net, loaders: _Loaders, state: _State, run_meta: dict,
    dist_: Dist, wall0: float,
) -> dict:
    """Step 6: the run's summary; rank 0 writes the model card beside ``best.pt`` and
    (``--export``) a float16 copy with its card."""
    from .weights import write_model_card

    tc = run.cfg.train
    summary = {
        "out": str(out),
        "epochs_done": state.epoch,
        "steps": state.g,
        "steps_per_epoch": loaders.steps_per_epoch,
        "elapsed_min": round(state.elapsed() / 60.0, 2),
        "wall_min_this_session": round((time.time() - wall0) / 60.0, 2),
        "best_epoch": state.best_epoch,
        "best_val_map50_ariou": state.best if loaders.val_ds is not None or data.val_samples else None,
        "params": net.n_params,
        "world_size": dist_.world,
        "threads": run.threads,
        "precision": net.precision,
        "compiled": net.train_model is not net.eager_model,
        "budget_stop": bool(run.budget_s and state.elapsed() >= run.budget_s and state.epoch < tc.epochs),
    }
    if dist_.main and (out / "best.pt").exists():
        card = model_card(out / "best.pt", run_meta, state.history, summary, dist_)
        write_model_card(out / "best.pt", card)
        if opts.export is not None:
            export_weights(out / "best.pt", Path(opts.export), card)
            summary["exported"] = str(opts.export)
    return summary
