"""One rank of the two-process DDP test (importable by torch.multiprocessing.spawn)."""

from __future__ import annotations

import os
from pathlib import Path


def worker(rank: int, world: int, port: int, data: str, out: str, dump: str, overrides: list[str], epochs: int) -> None:
    import torch

    os.environ.update(
        RANK=str(rank),
        WORLD_SIZE=str(world),
        LOCAL_RANK=str(rank),
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
    )
    from mgbt.perception.train import TrainOptions, run_training

    res = run_training(TrainOptions(data=Path(data), out=Path(out), overrides=overrides, epochs=epochs, progress=False))
    torch.save(
        {
            "model": res.model.state_dict(),
            "ema": res.ema.state_dict(),
            "seen": res.seen_indices,
            "world": res.world_size,
            "steps": res.summary["steps"],
        },
        Path(dump) / f"rank{rank}.pt",
    )
