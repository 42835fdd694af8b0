"""The image, depth and frame files of a data set: read (:func:`read_image`,
:func:`read_depth`), found beside a label file (:func:`_find`), and measured without decoding
them where the header tells (a PNG's IHDR, a frame's ``depth.npy`` header).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError

__all__ = ["IMAGE_EXTS", "DEPTH_EXTS", "read_image", "read_depth"]


IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_EXTS = (".png", ".tif", ".tiff", ".npy")


def _find(folder: Path, stem: str, exts: Sequence[str] = IMAGE_EXTS) -> Path | None:
    for ext in exts:
        p = folder / f"{stem}{ext}"
        if p.is_file():
            return p
    return None


def _png_size(path: Path) -> tuple[int, int] | None:
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) == 24 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        return int(h), int(w)
    return None


def _image_hw(path: Path) -> tuple[int, int]:
    hw = _png_size(path)
    if hw is None:
        img = read_image(path)
        hw = img.shape[:2]
    return hw


def _depth_hw(path: Path) -> tuple[int, int]:
    hw = _png_size(path)
    if hw is None:
        hw = read_depth(path).shape[:2]
    return int(hw[0]), int(hw[1])


def _frame_hw(path: Path) -> tuple[int, int]:
    """The depth size of a frame file, from its header (the whole frame when that fails)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf, zf.open("depth.npy") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape = np.lib.format.read_array_header_1_0(fh)[0]
            else:
                shape = np.lib.format.read_array_header_2_0(fh)[0]
        if len(shape) == 2:
            return int(shape[0]), int(shape[1])
    except Exception:  # noqa: BLE001 - any damage: the frame reader names it
        pass
    from mgbt.frame import load_frame

    fr = load_frame(path)
    return fr.height, fr.width


def read_image(path: Path) -> np.ndarray:
    """(H, W, C) uint8, RGB(A) channel order (files hold RGB, cv2 reads BGR)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MgbtError(f"{path}: cannot read image")
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise MgbtError(f"{path}: unsupported image type {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    elif img.shape[2] == 3:
        img = img[..., ::-1]
    elif img.shape[2] == 4:
        img = img[..., [2, 1, 0, 3]]
    elif img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img)


def read_depth(path: Path) -> np.ndarray:
    """A depth file as stored: (H, W) uint16 (PNG / TIFF / .npy) or float (TIFF / .npy)."""
    if path.suffix.lower() == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise MgbtError(f"{path}: cannot read the depth array ({' '.join(str(exc).split())[:120]})") from None
        if not isinstance(d, np.ndarray):
            raise MgbtError(f"{path}: not a depth array")
    else:
        import cv2

        d = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if d is None:
            raise MgbtError(f"{path}: cannot read the depth image")
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2:
        raise MgbtError(f"{path}: depth must be one channel (H, W), got shape {tuple(d.shape)}")
    return d
