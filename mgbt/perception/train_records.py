"""What ``mgbt train`` is asked (:class:`TrainOptions`) and leaves (:class:`TrainResult`), and
the small records its steps hand each other (see :func:`mgbt.perception.train.run_training`):
the run's config and checkpoint (step 1), the data (2), the network (3), where the run is, and
the data loaders (4)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from .ema import ModelEma

__all__ = ["TrainOptions", "TrainResult"]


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


@dataclass
class _Init:
    """``--init``: the weights a new run starts from."""

    path: Path
    state_dict: dict
    meta: dict  # their metadata (network spec, anchors, ...)
    record: dict  # what the card's training.init_from says of them
    # per config class, its index among the weights' classes (None: a fresh channel);
    # None: the same classes, every tensor loads as it is
    class_src: list | None = None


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
    ema: ModelEma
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
