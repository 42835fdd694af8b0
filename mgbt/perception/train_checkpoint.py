"""A training run's folder and checkpoint: the config of a new run, or the checkpoint of
``--resume`` and where it left off; ``--init`` weights a new run starts from; ``last.pt``
(everything to resume from, written atomically) and the metadata of ``best.pt``; the export of
a finished run without reading its data again."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from mgbt.errors import MgbtError
from mgbt.perception.distributed import Dist
from mgbt.perception.train_report import command_line, export_weights

from .train_data import training_scale_range
from .train_records import TrainOptions, TrainResult, _Data, _Init, _Net, _Run, _State

# the run's messages keep the logger they always had (one name for all of mgbt train)
log = logging.getLogger("mgbt.perception.train")

__all__ = ["CKPT_FORMAT"]


CKPT_FORMAT = "mgbt.train-checkpoint/v1"


def _config_from_json(d: dict):
    from mgbt.config import Config

    return Config.model_validate(d)


def _with_train(cfg, **upd):
    return cfg.model_copy(update={"train": cfg.train.model_copy(update=upd)})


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
    boxes, and classes are matched by name (the weights' five into a config with a towel:
    :mod:`mgbt.perception.init_transfer`); with ``train.scale_range_px_per_m`` unset, frames are held to the network scale the
    weights were trained at (what the detector will hold them to).

    Returns:
        ``(cfg, the weights)``.

    Raises:
        WeightsError: not readable weights. MgbtError: input mode, angle mode, image size
            or anchors differ from the config's; no class in common
            (:mod:`mgbt.perception.init_transfer`).
    """
    from .init_transfer import check_anchors, class_sources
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
    if int(meta["image_size"]) != int(dc.image_size):
        raise MgbtError(f"--init {path}: the weights' image size is {meta['image_size']}, the config's {dc.image_size}")
    check_anchors(path, meta, dc, cfg.cloth_anchor_sizes)
    # classes matched by name: the shared ones keep their channels, new ones start fresh
    src = class_sources(path, meta, cfg)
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
    if src is not None:  # the tensors copied are added when the network is built
        theirs = list(meta["classes"])
        record["classes"] = {
            "copied": [n for n, s in zip(cfg.class_names, src) if s is not None],
            "fresh": [n for n, s in zip(cfg.class_names, src) if s is None],
            "dropped": [n for n in theirs if n not in cfg.class_names],
        }
        log.info("--init: classes copied %s, fresh %s", record["classes"]["copied"], record["classes"]["fresh"])
    return cfg, _Init(path, sd, meta, record, src)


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
