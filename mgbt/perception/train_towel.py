"""``mgbt weights towel-head``: add a towel mask (:mod:`~mgbt.perception.towel_mask`) to
detector weights, trained on synthetic frames with the network frozen.

The network runs as the detector runs it (the same input, letterbox and table scale; the
whole frame), and its conv-set outputs at the finest stride are kept (float16, in memory);
the head then trains on them alone, which takes minutes on a CPU where the network's own
training takes an hour. The boxes are the weights' own, bit for bit: the head is added,
nothing else moves. Targets are each cell's share of towel pixels (a synthetic frame's
``instance_ids`` 1000-1999), weighted by its share of image (letterbox padding counts for
nothing).

The weights written are the input's with ``spec.towel_mask`` set, the head's tensors and a
``towel_mask`` record (what it was trained on, how it scored on the held-out frames); their
ONNX export is written beside them.
"""

from __future__ import annotations

import glob
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError

log = logging.getLogger(__name__)

__all__ = ["TowelHeadOptions", "add_towel_head", "frame_files", "mask_scores"]

#: A synthetic frame's ``instance_ids`` of towels: ``1000 + j`` (mgbt.sim.render).
TOWEL_IDS = (1000, 2000)


@dataclass(frozen=True)
class TowelHeadOptions:
    """How to train the head: ``epochs`` over the training frames, batches of
    ``batch_size``, AdamW at a one-cycle peak ``lr``, ``seed`` for the init and order."""

    epochs: int = 12
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0


def frame_files(dirs: Sequence[str | Path]) -> list[Path]:
    """The frames of synthetic data sets (``DIR/frames/*/*.npz``, as ``mgbt synth`` writes
    them), sorted per set.

    Raises:
        MgbtError: a set with no frames (made with ``--no-frames``: no instance ids).
    """
    out: list[Path] = []
    for d in dirs:
        fs = sorted(Path(p) for p in glob.glob(str(Path(d) / "frames" / "*" / "*.npz")))
        if not fs:
            raise MgbtError(f"{d}: no frames (frames/*/*.npz); the towel head needs mgbt synth's frames, not --no-frames")
        out += fs
    return out


def _features(det, model, files: Sequence[Path], what: str):
    """Per frame: the neck features (C, h, w) float16, the towel target and valid shares (h, w) float16."""
    import torch

    from mgbt.frame.npz import load_frame

    from .encode import letterbox_image, letterbox_params
    from .model import neck_stack
    from .towel_mask import cell_shares

    stride = min(det.anchors.strides)
    top = max(det.anchors.strides)
    xs, ts, vs = [], [], []
    t0 = time.perf_counter()
    for i, f in enumerate(files):
        frame = load_frame(f)
        with np.load(f) as z:
            if "instance_ids" not in z.files:
                raise MgbtError(f"{f}: instance_ids: missing (a synthetic frame of mgbt synth is needed)")
            ids = z["instance_ids"]
        img = det.compose(frame)
        lb = letterbox_params(img.shape[0], img.shape[1], int(det.network_size(frame, img)), det.rect, top)
        x = torch.from_numpy(letterbox_image(img, lb)).permute(2, 0, 1)[None].float().div_(255.0)
        with torch.inference_mode():
            _, necks = model.forward_neck(x)
            feat = neck_stack(necks)[0].to(torch.float16).numpy()
        t, v = cell_shares((ids >= TOWEL_IDS[0]) & (ids < TOWEL_IDS[1]), lb, stride)
        xs.append(feat)
        ts.append(t.astype(np.float16))
        vs.append(v.astype(np.float16))
        if (i + 1) % 200 == 0:
            log.info("%s: %d of %d frames (%.0f s)", what, i + 1, len(files), time.perf_counter() - t0)
    return xs, ts, vs


def mask_scores(probs: Sequence[np.ndarray], targets: Sequence[np.ndarray], valids: Sequence[np.ndarray]) -> dict:
    """How a towel mask scores on frames, cell by cell (a cell is towel at share >= 0.5).

    Returns:
        ``iou`` (over all frames' cells), ``found`` (share of the frames with a towel whose
        towel cells are at least half predicted), ``false_frames`` (share of the frames
        without a towel with more than 4 cells predicted), and the frame counts.
    """
    inter = union = 0
    found = with_towel = false = without = 0
    for p, t, v in zip(probs, targets, valids):
        ok = v >= 0.5
        pm, tm = (p >= 0.5) & ok, (t >= 0.5) & ok
        inter += int((pm & tm).sum())
        union += int((pm | tm).sum())
        if tm.any():
            with_towel += 1
            found += int((pm & tm).sum() >= 0.5 * tm.sum())
        else:
            without += 1
            false += int(pm.sum() > 4)
    return {
        "iou": round(inter / max(union, 1), 4),
        "found": round(found / max(with_towel, 1), 4),
        "false_frames": round(false / max(without, 1), 4),
        "frames_with_towel": with_towel,
        "frames_without": without,
    }


def _predict(head, xs) -> list[np.ndarray]:
    import torch

    with torch.inference_mode():
        return [torch.sigmoid(head(torch.from_numpy(x)[None].float()))[0, 0].numpy() for x in xs]


def add_towel_head(
    weights: str | Path,
    train_dirs: Sequence[str | Path],
    val_dirs: Sequence[str | Path],
    out: str | Path,
    cfg,
    options: TowelHeadOptions = TowelHeadOptions(),
) -> dict:
    """Train a towel head on ``weights``' frozen network and write ``out`` (+ its ONNX export).

    Args:
        weights: detector weights (.pt) without a towel class or head.
        train_dirs, val_dirs: synthetic data sets with frames (``mgbt synth``).
        out: the weights to write (a .pt; atomic).
        cfg: the config (the detector's input, table fit, thresholds).
        options: the training's settings.

    Returns:
        The ``towel_mask`` record written into the weights' metadata.

    Raises:
        MgbtError: weights with a towel class or head already, a set without frames.
    """
    import torch

    from .detector import YoloDetector
    from .model import TowelHead, build_model
    from .runtime import export_onnx
    from .weights import file_sha256, load_weights, save_weights

    sd, meta = load_weights(weights)
    if meta["spec"].get("towel_mask"):
        raise MgbtError(f"{weights}: has a towel head already")
    if "towel" in meta["classes"]:
        raise MgbtError(f"{weights}: has a towel box class; a towel head is for weights without one")
    train_files, val_files = frame_files(train_dirs), frame_files(val_dirs)
    torch.manual_seed(options.seed)
    model = build_model(meta)
    model.load_state_dict(sd, strict=True)
    model.eval()
    # the detector's input pipeline on whole frames (planning runs its object windows: the head is
    # convolutional, and a window is cut on its cells)
    det = YoloDetector.from_weights(weights, cfg, runtime="torch")
    t0 = time.perf_counter()
    xs, ts, vs = _features(det, model, train_files, "train")
    xv, tv, vv = _features(det, model, val_files, "val")
    t_feat = time.perf_counter() - t0

    head = TowelHead(int(xs[0].shape[0]))
    opt = torch.optim.AdamW(head.parameters(), lr=options.lr, weight_decay=options.weight_decay)
    # frames differ in size (the table's scale): each batch holds frames of one size
    sizes: dict = {}
    for x in xs:
        sizes[x.shape] = sizes.get(x.shape, 0) + 1
    per_epoch = sum((n + options.batch_size - 1) // options.batch_size for n in sizes.values())
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, options.lr, total_steps=options.epochs * per_epoch)
    gen = torch.Generator().manual_seed(options.seed)
    t1 = time.perf_counter()
    scores = None
    for epoch in range(options.epochs):
        head.train()
        order = torch.randperm(len(xs), generator=gen).tolist()
        groups: dict = {}
        for i in order:
            groups.setdefault(xs[i].shape, []).append(i)
        batches = [g[j : j + options.batch_size] for g in groups.values() for j in range(0, len(g), options.batch_size)]
        perm = torch.randperm(len(batches), generator=gen).tolist()
        total = 0.0
        for bi in perm:
            b = batches[bi]
            x = torch.from_numpy(np.stack([xs[i] for i in b])).float()
            t = torch.from_numpy(np.stack([ts[i] for i in b])).float()
            v = torch.from_numpy(np.stack([vs[i] for i in b])).float()
            logit = head(x)[:, 0]
            loss = (torch.nn.functional.binary_cross_entropy_with_logits(logit, t, reduction="none") * v).sum() / v.sum().clamp(min=1.0)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(b)
        head.eval()
        scores = mask_scores(_predict(head, xv), tv, vv)
        log.info("epoch %d: loss %.4f, val %s", epoch + 1, total / len(xs), scores)
    t_train = time.perf_counter() - t1

    new_sd = dict(sd)
    new_sd.update({f"towel_head.{k}": v.detach().clone() for k, v in head.state_dict().items()})
    record = {
        "class": "towel",
        "stride": int(min(meta["spec"]["strides"])),
        "from_weights": {"name": Path(weights).name, "sha256": file_sha256(weights)},
        "train_sets": [str(Path(d).name) for d in train_dirs],
        "train_frames": len(train_files),
        "val_sets": [str(Path(d).name) for d in val_dirs],
        "val_frames": len(val_files),
        "epochs": options.epochs,
        "lr": options.lr,
        "seed": options.seed,
        "minutes": round((t_feat + t_train) / 60.0, 2),
        "val": scores if scores is not None else mask_scores(_predict(head, xv), tv, vv),  # the last epoch's
    }
    new_meta = dict(meta)
    new_meta["spec"] = {**meta["spec"], "towel_mask": True}
    new_meta["towel_mask"] = record
    check = build_model(new_meta)
    check.load_state_dict(new_sd, strict=True)  # the file loads as the network it says
    save_weights(out, new_sd, new_meta)
    export_onnx(out)
    return record
