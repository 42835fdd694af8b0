"""Workspace mask files: a ``.npy`` array or an image OpenCV reads, nonzero = workspace.

Read by ``mgbt frame pack --mask`` (stored as the frame's ``mask``) and by the config's
``workspace.mask`` (one mask for every frame of a fixed camera, recordings included).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_mask_file"]


def read_mask_file(path: str | Path) -> np.ndarray:
    """(H, W) bool of a mask file; a colour image counts a pixel in when any channel is nonzero.

    Raises:
        ValueError: the problem in a few words (the caller names the file and the option):
            missing, a folder, unreadable, not 2-D, or holding no pixel.
    """
    p = Path(path)
    try:
        if p.suffix.lower() == ".npy":
            if not p.is_file():
                raise ValueError("is a folder, not a mask file" if p.is_dir() else "no such file")
            arr = np.load(p, allow_pickle=False)
        else:
            import cv2

            from mgbt.frame.imagefile import read_image_file

            arr = read_image_file(p, cv2.IMREAD_UNCHANGED, "a mask file")
    except OSError as exc:
        raise ValueError(exc.strerror or "cannot be read") from None
    arr = np.asarray(arr)
    if arr.ndim == 3:
        arr = (arr != 0).any(axis=2)
    if arr.ndim != 2 or arr.dtype.kind not in "biuf":
        raise ValueError(f"expected a 2-D mask, got shape {tuple(arr.shape)} dtype {arr.dtype}")
    m = np.asarray(arr != 0)
    if not m.any():
        raise ValueError("holds no pixel (the workspace would be empty)")
    return m
