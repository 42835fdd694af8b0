"""Reading one image file with OpenCV, its problems as a few words (the caller names the file
and the option): shared by ``mgbt frame pack`` (depth, colour) and workspace mask files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_image_file"]


def read_image_file(path: str | Path, flags: int, what: str = "an image file") -> np.ndarray:
    """The image OpenCV reads from ``path`` with ``cv2.imread`` ``flags``.

    Raises:
        ValueError: ``"no such file"``, ``"is a folder, not <what>"`` or ``"not an image OpenCV
            can read (truncated or another format)"``.
    """
    import cv2

    try:  # OpenCV logs its own line on a broken file; the caller's is the one line the user gets
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    except AttributeError:  # pragma: no cover - builds without the logging module
        pass
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"is a folder, not {what}" if p.is_dir() else "no such file")
    img = cv2.imread(str(p), flags)
    if img is None:
        raise ValueError("not an image OpenCV can read (truncated or another format)")
    return img
