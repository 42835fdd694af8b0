"""A training run's network (step 3 of :func:`mgbt.perception.train.run_training`): the seeds,
the anchors (k-means of the training boxes, or the checkpoint's or ``--init``'s), the network,
its EMA and the AdamW optimiser, wrapped for DDP and compiled as the config says."""

from __future__ import annotations

import dataclasses
import random

import numpy as np

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist
from mgbt.perception.precision import resolve_precision

from .ema import ModelEma
from .train_records import _Data, _Init, _Net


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


def _model_px_sizes(samples, long_sides) -> np.ndarray:
    """(N, 2) box sizes in network pixels (each sample at its long side), for the anchors."""
    out = []
    for s, n in zip(samples, long_sides):
        r = n / max(s.hw)
        if len(s.boxes):
            out.append(s.boxes[:, 2:4] * r)
    return np.concatenate(out) if out else np.zeros((0, 2))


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
    if init is not None and ckpt is None and init.class_src is not None:
        from .init_transfer import transfer_state

        # a fresh network first (its class priors are the new classes' start), then the weights
        model.init_biases(objects_per_image=max(1.0, data.n_boxes / len(data.train_samples)), image_size=dc.image_size)
        try:
            done = transfer_state(model, init.state_dict, ModelSpec.from_json(init.meta["spec"]), init.class_src)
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
