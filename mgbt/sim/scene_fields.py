"""The plain pieces of the scene JSON (``mgbt.scene/v1``) its writers and readers share: the
reader's error and number checks, and the writers' rounding. A module of its own so that
:mod:`mgbt.sim.scene_format` (the reader), :mod:`mgbt.sim.synth` (the writer) and
:mod:`mgbt.sim.world_json` (issue 35's keys, both ways) need not import each other.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

__all__ = ["MAX_SCENE_VALUE", "SceneFormatError", "missing", "numbers", "round_json"]

#: Largest magnitude a scene number may have (sizes and positions in metres, boxes in pixels):
#: beyond it products overflow and the geometry means nothing.
MAX_SCENE_VALUE = 1e6


class SceneFormatError(ValueError):
    """A scene JSON that cannot be read; the message names the key and the object
    (``objects[2]: center: missing``)."""


def missing(where: str, key: str) -> SceneFormatError:
    """The error for a key a reader needs and the scene lacks."""
    return SceneFormatError(f"{where}{key}: missing")


def numbers(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    """``value`` as finite float64 numbers of ``shape`` (``(-1,)``: any length).

    Raises:
        SceneFormatError: not numbers, another count, not finite, or beyond
            :data:`MAX_SCENE_VALUE`.
    """
    if isinstance(value, (str, bytes, Mapping)) or isinstance(value, bool):
        raise SceneFormatError(f"{where}: expected numbers")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SceneFormatError(f"{where}: expected numbers") from None
    n = math.prod(shape)
    if shape == (-1,):
        a = a.reshape(-1)
    elif a.size != n:
        raise SceneFormatError(f"{where}: expected {n} number{'s' if n != 1 else ''}, got {a.size}")
    else:
        a = a.reshape(shape)
    if not np.isfinite(a).all():
        raise SceneFormatError(f"{where}: not finite")
    if a.size and float(np.abs(a).max()) > MAX_SCENE_VALUE:  # metres, pixels, unit vectors: nothing a table holds
        raise SceneFormatError(f"{where}: a value beyond {MAX_SCENE_VALUE:g} (not a table-top scene)")
    return a


def round_json(x, nd: int = 6):
    """Round floats (recursively) so the JSON stays small and stable."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [round_json(v, nd) for v in x]
    if isinstance(x, (float, np.floating)):
        v = round(float(x), nd)
        return 0.0 if v == 0 else v
    if isinstance(x, (np.integer,)):
        return int(x)
    return x
