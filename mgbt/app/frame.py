"""``mgbt frame pack``: loose images (depth, colour, a workspace mask) into one frame file.

The packing and its checks are :func:`mgbt.pack.pack_frame`'s; the command prints the path
it wrote.
"""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["pack"]


def pack(
    *,
    depth: Path,
    K: str,
    out: Path,
    rgb: Path | None = None,
    depth_scale: float = 0.001,
    mask: Path | None = None,
) -> None:
    """``mgbt frame pack`` with its command-line options: write the frame, print its path."""
    from mgbt.pack import pack_frame

    written = pack_frame(depth, K, out, rgb=rgb, depth_scale=depth_scale, mask=mask)
    typer.echo(str(written))
