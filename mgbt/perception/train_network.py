"""A training run's network (step 3 of :func:`mgbt.perception.train.run_training`): the seeds,
the anchors (k-means of the training boxes, or the checkpoint's or ``--init``'s), the network,
its EMA and the AdamW optimiser, wrapped for DDP and compiled as the config says."""

from __future__ import annotations

import dataclasses
import logging
import random

import numpy as np

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist
from mgbt.perception.precision import resolve_precision

from .ema import ModelEma
from .train_records import _Data, _Init, _Net

log = logging.getLogger("mgbt.perception.train")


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


def _model_px_sizes(samples, long_sides, cloth: set[int] | None = None, of_cloth: bool = False) -> np.ndarray:
    """(N, 2) box sizes in network pixels (each sample at its long side), for the anchors.

    With ``cloth`` (the cloth class ids), only the boxes of those classes (``of_cloth``) or
    only the others."""
    out = []
    for s, n in zip(samples, long_sides):
        r = n / max(s.hw)
        keep = np.ones(len(s.boxes), bool)
        if cloth is not None:
            keep = np.isin(np.asarray(s.classes, np.int64), sorted(cloth)) == of_cloth
        if keep.any():
            out.append(s.boxes[keep, 2:4] * r)
    return np.concatenate(out) if out else np.zeros((0, 2))


def _cloth_ids(cfg) -> set[int]:
    return {i for i, c in enumerate(cfg.classes) if c.cloth}


def _cloth_anchors(cfg, data: _Data, anchors):
    """``anchors`` with the config's cloth sizes (k-means of the cloth boxes) appended, or as
    they are when the config wants none, they hold some already, or the data holds no cloth box."""
    from .anchors import kmeans_sizes, with_cloth_sizes

    k = cfg.cloth_anchor_sizes
    if not k or anchors.cloth_sizes:
        return anchors
    sizes = _model_px_sizes(data.train_samples, data.long_sides, _cloth_ids(cfg), of_cloth=True)
    if len(sizes) == 0:
        log.warning("detector.cloth_anchors=%d: the training data holds no cloth box; no cloth anchors", k)
        return anchors
    found = kmeans_sizes(sizes, k, seed=cfg.train.seed)
    log.info("cloth anchors: %s network px (k-means of %d cloth boxes)", np.round(found, 1).tolist(), len(sizes))
    return with_cloth_sizes(anchors, found, cfg.detector.anchor_angles_deg)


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
    elif init is not None:  # --init: the weights' own network and anchors (the config's classes)
        anchors = AnchorSet.from_json(init.meta["anchors"])
        spec = ModelSpec.from_json(init.meta["spec"])
        if init.class_src is not None:
            spec = dataclasses.replace(spec, num_classes=len(cfg.class_names))
        grown = _cloth_anchors(cfg, data, anchors)  # weights without cloth sizes: added, fresh
        if grown is not anchors:
            anchors, spec = grown, dataclasses.replace(spec, anchors_per_scale=grown.per_scale)
            init.record["cloth_anchors_added"] = grown.cloth_sizes
    else:
        ns = len(dc.strides)
        k = dc.anchors_per_scale * ns
        if dc.angle_mode == "paper":
            k = len(dc.anchor_angles_deg)
            if k % ns:
                raise MgbtError(f"detector.angle_mode=paper: {k} angles (one per anchor) do not divide into {ns} scales")
        cloth = _cloth_ids(cfg) if cfg.cloth_anchor_sizes else None
        objects = _model_px_sizes(data.train_samples, data.long_sides, cloth, of_cloth=False)
        if len(objects) == 0:  # only cloth boxes: the objects' sizes from them too
            objects = _model_px_sizes(data.train_samples, data.long_sides)
        sizes = kmeans_sizes(objects, k, seed=tc.seed)
        anchors = build_anchors(sizes, dc.anchor_angles_deg, dc.strides, dc.angle_mode, dc.angle_residual_deg, dc.cells)
        anchors = _cloth_anchors(cfg, data, anchors)
        spec = ModelSpec.from_config(dc, len(cfg.class_names), anchors.per_scale)
    model = RotatedYolo(spec)  # draws the initial weights: after the seed, before anything else draws
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.momentum = tc.bn_momentum
    init_spec = ModelSpec.from_json(init.meta["spec"]) if init is not None and ckpt is None else None
    if init_spec is not None and (init.class_src is not None or anchors.per_scale != init_spec.anchors_per_scale):
        from .init_transfer import transfer_state

        # a fresh network first (its class priors are the new classes' start), then the weights
        model.init_biases(objects_per_image=max(1.0, data.n_boxes / len(data.train_samples)), image_size=dc.image_size)
        src = init.class_src if init.class_src is not None else list(range(len(cfg.class_names)))
        try:
            done = transfer_state(model, init.state_dict, init_spec, src)
        except MgbtError as exc:
            raise MgbtError(f"--init {init.path}: {exc}") from None
        init.record["tensors"] = done
    elif init is not None and ckpt is None:
        try:
            model.load_state_dict(init.state_dict, strict=True)  # every tensor is the file's
        except RuntimeError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise MgbtError(f"--init {init.path}: the tensors do not fit the network in its metadata ({first})") from None
    elif ckpt is None:
        model.init_biases(objects_per_image=max(1.0, data.n_boxes / len(data.train_samples)), image_size=dc.image_size)
    # channels-last: oneDNN's convolutions run 1.1-1.3x faster in that memory order here
    model.to(dist_.device, memory_format=torch.channels_last)
    ema = ModelEma(model, tc.ema_decay)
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
