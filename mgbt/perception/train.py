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
"""

from __future__ import annotations

import copy
import json
import logging
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mgbt.errors import MgbtError

log = logging.getLogger(__name__)

__all__ = ["TrainOptions", "TrainResult", "run_training", "validate"]

CKPT_FORMAT = "mgbt.train-checkpoint/v1"


@dataclass
class TrainOptions:
    data: Path
    out: Path
    config: Path | None = None
    overrides: list[str] = field(default_factory=list)
    epochs: int | None = None
    minutes: float | None = None
    resume: bool = False
    export: Path | None = None
    progress: bool = True


@dataclass
class TrainResult:
    """What a training run leaves (every rank gets one; files only on rank 0)."""

    model: object  # the trained network (nn.Module, not the DDP wrapper)
    ema: object  # the EMA network
    rank: int
    world_size: int
    summary: dict
    seen_indices: list[int]


# --------------------------------------------------------------------------- distributed


class _Dist:
    def __init__(self) -> None:
        import torch
        import torch.distributed as dist

        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world > 1
        self.device = torch.device("cpu")
        self.backend = None
        self._own = False
        if self.enabled:
            if torch.cuda.is_available():
                self.backend = "nccl"
                self.device = torch.device("cuda", self.local_rank)
                torch.cuda.set_device(self.device)
            else:
                self.backend = "gloo"
            if not dist.is_initialized():
                dist.init_process_group(backend=self.backend)
                self._own = True
        elif torch.cuda.is_available() and os.environ.get("MGBT_TRAIN_DEVICE", "") != "cpu":
            self.device = torch.device("cuda", 0)

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.enabled:
            import torch.distributed as dist

            dist.barrier()

    def any_flag(self, flag: bool) -> bool:
        """True on every rank when rank 0 says so (rank 0 owns the clock)."""
        if not self.enabled:
            return flag
        import torch
        import torch.distributed as dist

        t = torch.tensor([1.0 if (flag and self.main) else 0.0], device=self.device)
        dist.broadcast(t, 0)
        return bool(t.item() > 0)

    def sync_module(self, module) -> None:
        """Copy rank 0's parameters and buffers (BatchNorm statistics) to every rank."""
        if not self.enabled:
            return
        import torch.distributed as dist

        for t in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(t.data, 0)

    def close(self) -> None:
        if self._own:
            import torch.distributed as dist

            dist.destroy_process_group()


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


def _fmt_min(seconds: float) -> str:
    seconds = max(0, int(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _model_px_sizes(samples, image_size: int) -> np.ndarray:
    out = []
    for s in samples:
        r = image_size / max(s.hw)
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
            )
            for (b, c, sc), it in zip(res, items):
                dets.append(Detections(b, c, sc))
                gts.append((it[1], it[2]))
    return evaluate_detections(
        dets, gts, cfg.class_names, [c.covered for c in cfg.classes], cfg.detector.score_threshold
    )


# --------------------------------------------------------------------------- the run


def run_training(opts: TrainOptions) -> TrainResult:
    """Train (or resume, or only export a finished run). See the module docstring."""
    import torch

    from mgbt.config import load_config

    from .anchors import AnchorSet, build_anchors, kmeans_sizes
    from .data import ObbDataset, check_channel_order, check_depth_range, collate, label_files, open_dataset, read_split
    from .loss import LossWeights, yolo_loss
    from .model import ModelSpec, RotatedYolo, count_parameters
    from .weights import atomic_torch_save, save_weights, write_model_card

    from mgbt.atomic import check_out_dir, check_out_file

    wall0 = time.time()
    if opts.export is not None:  # before any work (and before --out is made)
        check_out_file(opts.export, "--export")
    out = check_out_dir(opts.out)  # a run folder that cannot be written fails now, not after the run
    dist_ = _Dist()
    ckpt_path = out / "last.pt"
    try:
        # ---------------------------------------------------------------- config / resume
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
        upd = {}
        if opts.epochs is not None:
            upd["epochs"] = int(opts.epochs)
        if upd:
            cfg = _with_train(cfg, **upd)
        tc, dc = cfg.train, cfg.detector
        minutes = opts.minutes if opts.minutes is not None else meta.get("minutes")
        budget_s = float(minutes) * 60.0 if minutes else None

        threads = tc.num_threads or dc.num_threads
        torch.set_num_threads(threads)
        _seed_all(tc.seed)

        # ---------------------------------------------------------------- data
        ds = open_dataset(opts.data)
        if "train" in ds.splits:
            train_split = "train"
        elif ds.splits == [""]:
            train_split = ""
        else:
            raise MgbtError(f"{ds.root}: no 'train' split (found: {', '.join(ds.splits)})")
        train_samples = read_split(ds, train_split, cfg.class_names, dc.input)
        has_val = "val" in ds.splits and bool(label_files(ds, "val"))
        val_samples = read_split(ds, "val", cfg.class_names, dc.input) if has_val else []
        if tc.val_max_frames and len(val_samples) > tc.val_max_frames:
            val_samples = val_samples[: tc.val_max_frames]
        if not val_samples and dist_.main:
            log.warning("%s: no 'val' split: no held-out evaluation; best.pt is the last epoch", ds.root)
        if dc.input in ("gbd", "rgbd"):
            check_depth_range(ds, dc.depth_range_m)  # stored GBD: encoded as the config's
        swap_rb = False
        if dc.input in ("gbd", "rgbd"):
            swap_rb = bool(check_channel_order(train_samples[0], dc.depth_range_m))  # stored GBD only
        n_boxes = sum(len(s.boxes) for s in train_samples)
        if n_boxes == 0:
            raise MgbtError(f"{ds.root}: the training split has no boxes")

        # ---------------------------------------------------------------- anchors / model
        if ckpt is not None:
            anchors = AnchorSet.from_json(meta["anchors"])
            spec = ModelSpec.from_json(meta["spec"])
        else:
            ns = len(dc.strides)
            k = dc.anchors_per_scale * ns
            if dc.angle_mode == "paper":
                k = len(dc.anchor_angles_deg)
                if k % ns:
                    raise MgbtError(
                        f"detector.angle_mode=paper: {k} angles (one per anchor) do not divide into {ns} scales"
                    )
            sizes = kmeans_sizes(_model_px_sizes(train_samples, dc.image_size), k, seed=tc.seed)
            anchors = build_anchors(sizes, dc.anchor_angles_deg, dc.strides, dc.angle_mode, dc.angle_residual_deg)
            spec = ModelSpec.from_config(dc, len(cfg.class_names), anchors.per_scale)
        model = RotatedYolo(spec)
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.momentum = tc.bn_momentum
        if ckpt is None:
            model.init_biases(objects_per_image=max(1.0, n_boxes / len(train_samples)), image_size=dc.image_size)
        model.to(dist_.device)
        ema = _Ema(model, tc.ema_decay)
        opt = torch.optim.AdamW(_param_groups(model, tc.weight_decay), lr=tc.lr, betas=(0.9, 0.999))
        start_epoch, start_step, global_step, elapsed_prev = 0, 0, 0, 0.0
        best, best_epoch, history, done = -1.0, -1, [], False
        if ckpt is not None:
            model.load_state_dict(ckpt["model"])
            ema.module.load_state_dict(ckpt["ema"])
            ema.updates = int(ckpt.get("ema_updates", 0))
            opt.load_state_dict(ckpt["optimizer"])
            start_epoch = int(ckpt["epoch"])
            start_step = int(ckpt["step_in_epoch"])
            global_step = int(ckpt["global_step"])
            elapsed_prev = float(ckpt["elapsed_s"])
            best, best_epoch = float(ckpt["best"]), int(ckpt["best_epoch"])
            history = meta.get("history", [])
            done = bool(meta.get("done", False)) and opts.epochs is None and opts.minutes is None
        n_params = count_parameters(model)
        train_model = model
        if dist_.enabled:
            from torch.nn.parallel import DistributedDataParallel as DDP

            train_model = DDP(model, device_ids=[dist_.device] if dist_.device.type == "cuda" else None)

        # ---------------------------------------------------------------- datasets
        def cache_progress(what):
            if not dist_.main:
                return None
            last = [0.0]

            def cb(i, n):
                now = time.time()
                if i == n or now - last[0] > 10:
                    last[0] = now
                    log.info("caching %s images: %d/%d", what, i, n)

            return cb

        train_ds = ObbDataset(
            train_samples,
            dc.input,
            dc.image_size,
            anchors,
            tc,
            augment=True,
            seed=tc.seed,
            cache=tc.cache,
            swap_rb=swap_rb,
            progress=cache_progress("train"),
            depth_range_m=dc.depth_range_m,
        )
        val_ds = None
        if val_samples and dist_.main:
            val_ds = ObbDataset(
                val_samples, dc.input, dc.image_size, anchors, tc, augment=False, cache=tc.cache, swap_rb=swap_rb,
                depth_range_m=dc.depth_range_m,
            )
        from torch.utils.data import DataLoader, DistributedSampler

        sampler = DistributedSampler(
            train_ds, num_replicas=dist_.world, rank=dist_.rank, shuffle=True, seed=tc.seed, drop_last=True
        )
        steps_per_epoch = len(sampler) // tc.batch_size
        if steps_per_epoch == 0:
            raise MgbtError(
                f"{ds.root}: {len(train_samples)} training frames are fewer than batch_size {tc.batch_size}"
                f" x {dist_.world} process(es)"
            )
        total_steps = tc.epochs * steps_per_epoch
        weights_ = LossWeights(tc.box_weight, tc.angle_weight, tc.obj_weight, tc.noobj_weight, tc.cls_weight)

        data_summary = {
            "root": str(ds.root),
            "format": ds.label_format,
            "train_frames": len(train_samples),
            "val_frames": len(val_samples),
            "train_boxes": int(n_boxes),
            "data_yaml": ds.meta,
            "channel_order": "bgr" if swap_rb else "rgb",
            "images_hold": ds.input,
            "input_sources": {k: sum(s.source == k for s in train_samples) for k in sorted({s.source for s in train_samples})},
        }
        run_meta = {
            "config": cfg.model_dump(mode="json"),
            "anchors": anchors.to_json(),
            "spec": spec.to_json(),
            "classes": cfg.class_names,
            "covered": [c.covered for c in cfg.classes],
            "input": dc.input,
            "image_size": dc.image_size,
            "depth_range_m": dc.depth_range_m,
            "params": n_params,
            "data": data_summary,
            "minutes": minutes,
            "started": meta.get("started", time.strftime("%Y-%m-%dT%H:%M:%S")),
            "commands": list(meta.get("commands", [])) + [_command_line()],
        }

        if dist_.main:
            out.mkdir(parents=True, exist_ok=True)
            log.info(
                "mgbt train: %s params, %d anchors (%s), input %s %dpx, %d train / %d val frames, "
                "%d steps/epoch x %d epochs, batch %d x %d process(es), %d threads%s",
                f"{n_params / 1e6:.2f}M",
                sum(anchors.per_scale),
                anchors.mode,
                dc.input,
                dc.image_size,
                len(train_samples),
                len(val_samples),
                steps_per_epoch,
                tc.epochs,
                tc.batch_size,
                dist_.world,
                threads,
                f", budget {minutes} min" if minutes else "",
            )

        # ---------------------------------------------------------------- checkpointing
        state = {"epoch": start_epoch, "step": start_step, "g": global_step}
        session0 = time.time()

        def elapsed() -> float:
            return elapsed_prev + (time.time() - session0)

        def save_ckpt(finished: bool) -> None:
            if not dist_.main:
                return
            m = dict(run_meta)
            m["history"] = history
            m["done"] = finished
            atomic_torch_save(
                {
                    "format": CKPT_FORMAT,
                    "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                    "ema": {k: v.detach().cpu() for k, v in ema.module.state_dict().items()},
                    "ema_updates": ema.updates,
                    "optimizer": opt.state_dict(),
                    "epoch": state["epoch"],
                    "step_in_epoch": state["step"],
                    "global_step": state["g"],
                    "elapsed_s": elapsed(),
                    "best": best,
                    "best_epoch": best_epoch,
                    "meta": json.dumps(m),
                },
                ckpt_path,
            )

        def weights_meta(val_metrics) -> dict:
            m = {k: run_meta[k] for k in ("spec", "anchors", "classes", "covered", "input", "image_size")}
            m.update(
                depth_range_m=dc.depth_range_m,
                config=run_meta["config"],
                params=n_params,
                data=data_summary,
                val_metrics=val_metrics,
                epoch=state["epoch"],
                global_step=state["g"],
                elapsed_min=round(elapsed() / 60.0, 2),
            )
            return m

        # ---------------------------------------------------------------- progress
        prog = _Progress(dist_.main and opts.progress, tc.epochs, steps_per_epoch, budget_s)
        seen: list[int] = []
        stop = done
        eval_s = 0.0
        try:
            with prog:
                epoch = start_epoch
                while not stop and epoch < tc.epochs:
                    state["epoch"] = epoch
                    sampler.set_epoch(epoch)
                    train_ds.set_epoch(epoch)
                    idx = list(sampler)
                    batches = [idx[i * tc.batch_size : (i + 1) * tc.batch_size] for i in range(steps_per_epoch)]
                    first = state["step"] if epoch == start_epoch else 0
                    state["step"] = first
                    loader = DataLoader(
                        train_ds,
                        batch_sampler=batches[first:],
                        collate_fn=collate,
                        num_workers=tc.workers,
                    )
                    train_model.train()
                    sums: dict[str, float] = {}
                    n_sum = 0
                    prog.start_epoch(epoch, first)
                    for k, (imgs, pos, ign, _, _) in enumerate(loader, start=first):
                        if dist_.any_flag(bool(budget_s and elapsed() >= budget_s)):
                            stop = True
                            break
                        seen.extend(batches[k])
                        t_step = time.time()
                        frac = state["g"] / max(total_steps, 1)
                        if budget_s:
                            frac = max(frac, elapsed() / budget_s)
                        lr = _lr_at(state["g"], frac, tc)
                        for gr in opt.param_groups:
                            gr["lr"] = lr
                        x = imgs.to(dist_.device, non_blocking=True).float().div_(255.0)
                        outs = train_model(x)
                        loss, parts = yolo_loss(
                            outs,
                            pos.to(dist_.device),
                            ign.to(dist_.device),
                            anchors,
                            spec.num_classes,
                            weights_,
                            tc.ignore_threshold,
                        )
                        if not torch.isfinite(loss):
                            raise MgbtError(
                                f"training diverged at epoch {epoch} step {k} (loss {float(loss)}); "
                                "lower train.lr or check the labels"
                            )
                        opt.zero_grad(set_to_none=True)
                        loss.backward()
                        torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
                        opt.step()
                        ema.update(model)
                        state["g"] += 1
                        state["step"] = k + 1
                        for kk, v in parts.items():
                            sums[kk] = sums.get(kk, 0.0) + v
                        sums["loss"] = sums.get("loss", 0.0) + float(loss.detach())
                        n_sum += 1
                        prog.step(k + 1, float(loss.detach()), parts, time.time() - t_step, elapsed(), lr, eval_s)
                    # ------------------------------------------------ end of epoch (or budget)
                    if n_sum == 0:  # the budget was spent before this epoch's first step
                        break
                    dist_.sync_module(model)
                    dist_.sync_module(ema.module)
                    finished_epoch = state["step"] >= steps_per_epoch
                    if finished_epoch:
                        state["epoch"], state["step"] = epoch + 1, 0
                    rec = {
                        "epoch": epoch + 1,
                        "complete": finished_epoch,
                        "steps": state["g"],
                        "lr": lr,
                        "minutes": round(elapsed() / 60.0, 3),
                    }
                    rec.update({kk: round(v / max(n_sum, 1), 5) for kk, v in sums.items()})
                    if dist_.main:
                        vm = None
                        if val_ds is not None:
                            t_e = time.time()
                            vm = validate(ema.module, val_ds, anchors, cfg, device=dist_.device)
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
                        score = (vm["map50_ariou"] or 0.0) if vm is not None else float(state["g"])
                        history.append(rec)
                        with open(out / "metrics.jsonl", "a", encoding="utf-8") as fh:
                            fh.write(json.dumps(rec) + "\n")
                        if score > best:
                            best, best_epoch = score, epoch + 1
                            save_weights(out / "best.pt", ema.module.state_dict(), weights_meta(vm), half=False)
                        prog.epoch_done(rec)
                    last_epoch = state["epoch"] >= tc.epochs
                    save_ckpt(finished=stop or last_epoch)
                    dist_.barrier()
                    if finished_epoch:
                        epoch += 1
        except KeyboardInterrupt:
            save_ckpt(finished=False)
            if dist_.main:
                log.info("interrupted: checkpoint written to %s (continue with --resume)", ckpt_path)
            raise

        # ---------------------------------------------------------------- card, export
        summary = {
            "out": str(out),
            "epochs_done": state["epoch"],
            "steps": state["g"],
            "steps_per_epoch": steps_per_epoch,
            "elapsed_min": round(elapsed() / 60.0, 2),
            "wall_min_this_session": round((time.time() - wall0) / 60.0, 2),
            "best_epoch": best_epoch,
            "best_val_map50_ariou": best if val_ds is not None or val_samples else None,
            "params": n_params,
            "world_size": dist_.world,
            "threads": threads,
            "budget_stop": bool(budget_s and elapsed() >= budget_s and state["epoch"] < tc.epochs),
        }
        if dist_.main and (out / "best.pt").exists():
            card = _model_card(out / "best.pt", run_meta, history, summary, dist_)
            write_model_card(out / "best.pt", card)
            if opts.export is not None:
                _export(out / "best.pt", Path(opts.export), card)
                summary["exported"] = str(opts.export)
        dist_.barrier()
        return TrainResult(model, ema.module, dist_.rank, dist_.world, summary, seen)
    finally:
        dist_.close()


def _command_line() -> str:
    argv = sys.argv[1:] if sys.argv and sys.argv[0].endswith(("mgbt", "__main__.py", "cli.py")) else None
    return " ".join(["mgbt"] + argv) if argv is not None else "run_training()"


def _cpu_name() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _model_card(weights: Path, run_meta: dict, history: list, summary: dict, dist_) -> dict:
    import platform

    import torch

    from .weights import load_weights

    _, wmeta = load_weights(weights)
    return {
        "model": "mgbt rotated-box YOLOv3 (paper §III-B), Green-Blue-Depth input (§IV-A)",
        "input": run_meta["input"],
        "angle_mode": run_meta["anchors"]["mode"],
        "image_size": run_meta["image_size"],
        "classes": run_meta["classes"],
        "params": run_meta["params"],
        "anchors": run_meta["anchors"],
        "spec": run_meta["spec"],
        "data": run_meta["data"],
        "training": {
            **summary,
            "started": run_meta["started"],
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "budget_min": run_meta.get("minutes"),
            "backend": dist_.backend or "single process",
            "device": str(dist_.device),
            "torch": torch.__version__,
            "machine": f"{_cpu_name() or platform.machine()}, {os.cpu_count()} cpus",
            "commands": run_meta.get("commands", []),
        },
        "val_metrics": wmeta.get("val_metrics"),
        "history": history,
        "config": run_meta["config"],
    }


def _export(src: Path, dst: Path, card: dict) -> None:
    """Copy the best weights to ``dst`` (float16, smaller) and write the model card beside them."""
    from .weights import load_weights, save_weights, write_model_card

    sd, meta = load_weights(src)
    save_weights(dst, sd, meta, half=True)
    card = dict(card)
    card["weights_file"] = dst.name
    card["size_bytes"] = dst.stat().st_size
    card["sha256"] = _sha256(dst)
    write_model_card(dst, card)
    log.info("exported %s (%.1f MB) and its card to %s", dst, dst.stat().st_size / 1e6, dst.parent / "model_card.json")


# --------------------------------------------------------------------------- progress


class _Progress:
    """A rich progress bar with loss and ETA on a terminal; plain log lines otherwise."""

    def __init__(self, enabled: bool, epochs: int, steps: int, budget_s: float | None) -> None:
        self.enabled = enabled
        self.epochs = epochs
        self.steps = steps
        self.budget_s = budget_s
        self.rate = None
        self._bar = None
        self._task = None
        self._last_log = 0.0
        self.epoch = 0

    def __enter__(self):
        if not self.enabled:
            return self
        from rich.console import Console

        console = Console(stderr=True)
        if console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            self._bar = Progress(
                TextColumn("[bold]epoch {task.fields[ep]}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[info]}"),
                console=console,
                transient=False,
            )
            self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)
        return False

    def start_epoch(self, epoch: int, first: int) -> None:
        self.epoch = epoch
        if self._bar is not None:
            if self._task is not None:
                self._bar.remove_task(self._task)
            self._task = self._bar.add_task(
                "train", total=self.steps, completed=first, ep=f"{epoch + 1}/{self.epochs}", info=""
            )

    def eta(self, step: int, elapsed: float, eval_s: float) -> float:
        remaining = (self.epochs - self.epoch) * self.steps - step
        eta = (self.rate or 0.0) * remaining + eval_s * (self.epochs - self.epoch)
        if self.budget_s:
            eta = min(eta, max(0.0, self.budget_s - elapsed))
        return eta

    def step(self, step: int, loss: float, parts: dict, dt: float, elapsed: float, lr: float, eval_s: float) -> None:
        if not self.enabled:
            return
        self.rate = dt if self.rate is None else 0.95 * self.rate + 0.05 * dt
        eta = self.eta(step, elapsed, eval_s)
        info = (
            f"loss {loss:7.3f} (box {parts['box']:.2f} ang {parts['angle']:.2f} obj {parts['obj']:.2f} "
            f"noobj {parts['noobj']:.2f} cls {parts['cls']:.2f})  {self.rate:.2f}s/step  "
            f"elapsed {_fmt_min(elapsed)}  eta {_fmt_min(eta)}"
        )
        if self._bar is not None:
            self._bar.update(self._task, completed=step, info=info)
        elif time.time() - self._last_log > 30:
            self._last_log = time.time()
            log.info("epoch %d/%d step %d/%d %s", self.epoch + 1, self.epochs, step, self.steps, info)

    def epoch_done(self, rec: dict) -> None:
        if not self.enabled:
            return
        val = rec.get("val_map50_ariou")
        text = (
            f"epoch {rec['epoch']}/{self.epochs}: loss {rec.get('loss', float('nan')):.3f}"
            + (f", val mAP50 ArIOU {val:.3f} (IoU {rec.get('val_map50_iou') or 0:.3f})" if val is not None else "")
            + (
                f", angle err {rec['val_angle_error_deg_median']:.1f} deg"
                if rec.get("val_angle_error_deg_median") is not None
                else ""
            )
            + f", {rec['minutes']:.1f} min"
            + (f", eta {_fmt_min(self.eta(self.steps, rec['minutes'] * 60.0, 0.0))}" if self.rate else "")
        )
        if self._bar is not None:
            self._bar.console.print(text)
        else:
            log.info("%s", text)
