"""``mgbt weights export``: detector weights (.pt) to ONNX, for ONNX Runtime.
``mgbt weights towel-head``: add a towel mask to weights.

The export is :func:`mgbt.perception.runtime.export_onnx`'s; the command picks the target
(by default beside the weights, where ``detector.runtime: auto`` looks), checks it can be
written before any work, and prints what it wrote. The towel head is
:func:`mgbt.perception.train_towel.add_towel_head`'s.
"""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["export", "towel_head"]


def export(weights: Path, *, out: Path | None = None) -> None:
    """``mgbt weights export``: write the ONNX file, print its path and size."""
    from mgbt.atomic import check_out_file
    from mgbt.perception.runtime import export_onnx, onnx_path_for

    dst = check_out_file(out if out is not None else onnx_path_for(weights), "--out")
    written = export_onnx(weights, dst)
    typer.echo(f"{written} ({written.stat().st_size / 1e6:.1f} MB)")


def towel_head(
    weights: Path,
    *,
    data: list[Path],
    val: list[Path],
    out: Path,
    epochs: int = 12,
    seed: int = 0,
    config: Path | None = None,
    overrides: list[str] = (),
) -> None:
    """``mgbt weights towel-head``: train the head, write the weights, print the held-out scores."""
    import logging

    from mgbt.atomic import check_out_file
    from mgbt.config import load_config
    from mgbt.perception.train_towel import TowelHeadOptions, add_towel_head

    progress = logging.getLogger("mgbt.perception.train_towel")  # frames read, each epoch's scores
    if not progress.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        progress.addHandler(handler)
    progress.setLevel(logging.INFO)
    progress.propagate = False  # the CLI's root handler would print each line again
    cfg = load_config(config, overrides)
    dst = check_out_file(out, "--out")
    rec = add_towel_head(weights, data, val, dst, cfg, TowelHeadOptions(epochs=epochs, seed=seed))
    v = rec["val"]
    typer.echo(
        f"{dst}: towel mask trained on {rec['train_frames']} frames in {rec['minutes']} min; held-out "
        f"{rec['val_frames']} frames: cell IoU {v['iou']:.3f}, towel found on {v['found']:.0%}, "
        f"false towel on {v['false_frames']:.0%} of the frames without one"
    )
