"""``mgbt weights export``: detector weights (.pt) to ONNX, for ONNX Runtime.

The export is :func:`mgbt.perception.runtime.export_onnx`'s; the command picks the target
(by default beside the weights, where ``detector.runtime: auto`` looks), checks it can be
written before any work, and prints what it wrote.
"""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["export"]


def export(weights: Path, *, out: Path | None = None) -> None:
    """``mgbt weights export``: write the ONNX file, print its path and size."""
    from mgbt.atomic import check_out_file
    from mgbt.perception.runtime import export_onnx, onnx_path_for

    dst = check_out_file(out if out is not None else onnx_path_for(weights), "--out")
    written = export_onnx(weights, dst)
    typer.echo(f"{written} ({written.stat().st_size / 1e6:.1f} MB)")
