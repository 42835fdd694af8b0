"""``mgbt train``: train the rotated-box detector, then print the run's summary.

Training (data, epochs, checkpoints, resuming, DDP under ``torchrun``) is
:func:`mgbt.perception.train.run_training`'s; this module builds its options from the
command line and prints the summary on rank 0 only (every DDP process runs the command).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import typer

__all__ = ["run"]


def run(
    *,
    data: Sequence[Path],
    out: Path,
    epochs: int | None = None,
    minutes: float | None = None,
    resume: bool = False,
    export: Path | None = None,
    init: Path | None = None,
    config: Path | None = None,
    overrides: Sequence[str] = (),
    json_out: bool = False,
) -> None:
    """``mgbt train`` with its command-line options: one ``data`` folder is trained on as
    such, several together; the summary as one line (or one JSON object)."""
    import json

    from mgbt.perception.train import TrainOptions, run_training

    data = list(data)
    res = run_training(
        TrainOptions(
            data=data if len(data) > 1 else data[0],
            out=out,
            config=config,
            overrides=list(overrides),
            epochs=epochs,
            minutes=minutes,
            resume=resume,
            export=export,
            init=init,
        )
    )
    if res.rank == 0:
        if json_out:
            typer.echo(json.dumps(res.summary, sort_keys=True))
        else:
            s = res.summary
            best = s.get("best_val_map50_ariou")
            typer.echo(
                f"trained {s['epochs_done']} epochs ({s['steps']} steps) in {s['elapsed_min']} min; "
                + (f"best val mAP50 (ArIOU) {best:.3f} at epoch {s['best_epoch']}; " if best is not None else "")
                + f"weights {out / 'best.pt'}"
                + (f", exported to {s['exported']}" if s.get("exported") else "")
            )
