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

This module is the trainer: :func:`run_training` reads as its steps, and the loop (epoch,
end of epoch, checkpoint) and the run's end are here. What is not the loop has a module
each:

=========================================  =================================================
:mod:`mgbt.perception.train_records`       :class:`TrainOptions`, :class:`TrainResult` and
                                           the records the steps hand each other
:mod:`mgbt.perception.train_checkpoint`    step 1 (config or ``--resume``'s checkpoint,
                                           ``--init``), ``last.pt``, the run's metadata
:mod:`mgbt.perception.train_data`          steps 2 and 4: the data, its network sizes, the
                                           loaders; :func:`training_scale_range`
:mod:`mgbt.perception.train_network`       step 3: seeds, anchors, network, EMA, optimiser
:mod:`mgbt.perception.ema`                 the weights' moving average
:mod:`mgbt.perception.train_validate`      :func:`validate`, the held-out evaluation
:mod:`mgbt.perception.train_report`        progress bar, model card, export
:mod:`mgbt.perception.distributed`         the processes of a torchrun
:mod:`mgbt.perception.precision`           bf16 autocast and its resolution per device
=========================================  =================================================
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist
from mgbt.perception.precision import forward_at, resolve_precision
from mgbt.perception.train_report import Progress, export_weights, model_card

# Re-exports: callers, tests and benchmarks reach the steps through this module.
from .train_checkpoint import _Checkpoint, _export_finished_run, _load_run, _resume_state, _run_meta
from .train_data import _make_loaders, _read_data, _read_one, training_scale_range  # noqa: F401
from .train_network import _build_network, _seed_all
from .train_records import TrainOptions, TrainResult, _Data, _Loaders, _Net, _Run, _State  # noqa: F401
from .train_validate import validate

log = logging.getLogger(__name__)

__all__ = ["TrainOptions", "TrainResult", "run_training", "validate", "resolve_precision", "forward_at"]


def _lr_at(step: int, progress: float, tc) -> float:
    """The learning rate of global step ``step`` at ``progress`` (0..1) of the run: linear warm-up
    over ``train.warmup_steps``, then a cosine down to ``train.final_lr_fraction`` of ``train.lr``."""
    if tc.warmup_steps and step < tc.warmup_steps:
        return tc.lr * (step + 1) / tc.warmup_steps
    p = min(max(progress, 0.0), 1.0)
    lo = tc.lr * tc.final_lr_fraction
    return lo + 0.5 * (tc.lr - lo) * (1.0 + math.cos(math.pi * p))


# --------------------------------------------------------------------------- the run
#
# run_training reads as its steps. Each step is a function; what a step hands to the next is
# a small record. The order of the steps is the order of every draw from the seeded
# generators (the network's initial weights after the data, the sampler's order after the
# network), so it must not change: the same seed gives the same weights.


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
