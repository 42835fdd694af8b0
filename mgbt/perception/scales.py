"""The network size of training frames: the long side each frame is letterboxed to so that
its table is at the network scale (``train.scale_range_px_per_m``), as the detector sizes
frames, and the table scale measured for it -- at the optical axis, or at the frame's objects
(:class:`ObjectsScale`) -- kept between runs (:class:`TableScaleCache`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.errors import MgbtError

from .sample_input import has_geometry, sample_frame

if TYPE_CHECKING:
    from .samples import Sample

# the reader's messages keep the logger they always had (one name for the whole reader)
log = logging.getLogger("mgbt.perception.data")

__all__ = ["ObjectsScale", "network_long_sides", "network_scales", "TableScaleCache"]


@dataclass(frozen=True)
class ObjectsScale:
    """How a frame's objects are found to measure its table scale there
    (``detector.scale_at: objects``), as :meth:`YoloDetector.objects
    <mgbt.perception.detector.YoloDetector.objects>` finds them: the frame's composed
    input (``mode``, ``depth_range_m``, ``fill_holes_px``) and the crop's thresholds."""

    mode: str
    depth_range_m: float
    fill_holes_px: int
    crop: object  # mgbt.perception.inputs.ObjectCrop

    @classmethod
    def of(cls, detector) -> "ObjectsScale | None":
        """From a config's ``detector`` section; None for RGB input (no height channel: the
        detector measures at the axis then too)."""
        from .inputs import ObjectCrop

        if detector.input == "rgb":
            return None
        return cls(str(detector.input), float(detector.depth_range_m), int(detector.fill_holes_px), ObjectCrop.of(detector))

    def px_per_m(self, frame, fit) -> float | None:
        """:func:`~mgbt.perception.inputs.frame_px_per_m` at the centre of the frame's
        objects (:func:`~mgbt.perception.inputs.frame_object_rect`); the axis's when none stand out."""
        from .inputs import frame_input, frame_object_rect, frame_px_per_m

        try:
            image = frame_input(frame, self.mode, self.depth_range_m, fit, self.fill_holes_px)  # type: ignore[arg-type]
        except MgbtError:  # no table plane: no scale either
            return None
        rect = frame_object_rect(frame, image, self.mode, self.depth_range_m, fit, self.crop)  # type: ignore[arg-type]
        return frame_px_per_m(frame, fit, rect)


def network_long_sides(
    samples: Sequence[Sample],
    image_size: int,
    scale_range: tuple[float, float] | None,
    fit=None,
    max_size: int = 1280,
    progress=None,
    objects: ObjectsScale | None = None,
) -> list[int]:
    """The long side each sample is letterboxed to for the network:
    :func:`~mgbt.perception.inputs.network_long_side` of its frame (``train.scale_range_px_per_m``:
    the detector's own sizing; ``objects``: measured at the frame's objects, else at its
    optical axis), ``image_size`` for samples without depth and K (stored GBD images alone)
    or with ``scale_range`` None.

    Raises:
        MgbtError: a frame or depth image that cannot be read (names the file).
    """
    return [n for n, _ in network_scales(samples, image_size, scale_range, fit, max_size, progress, objects)]


def network_scales(
    samples: Sequence[Sample],
    image_size: int,
    scale_range: tuple[float, float] | None,
    fit=None,
    max_size: int = 1280,
    progress=None,
    objects: ObjectsScale | None = None,
) -> list[tuple[int, float | None]]:
    """Per sample ``(long side, network px/m)``: the long side of :func:`network_long_sides`
    and the pixels per metre of table the network sees at it (None without depth and K, a
    usable table plane, or ``scale_range``).

    Raises:
        MgbtError: a frame or depth image that cannot be read (names the file).
    """
    from mgbt.geometry.plane import TableFit

    from .encode import metric_size
    from .inputs import frame_px_per_m

    if scale_range is None:
        return [(int(image_size), None)] * len(samples)
    fit = fit if fit is not None else TableFit()
    cache = TableScaleCache.open(fit, objects)
    out: list[tuple[int, float | None]] = []
    for i, s in enumerate(samples):
        if not has_geometry(s):
            out.append((int(image_size), None))
        else:
            key = cache.key(s)
            known = cache.get(key)
            if known is None:
                frame = sample_frame(s)
                ppm = objects.px_per_m(frame, fit) if objects is not None else frame_px_per_m(frame, fit)
                known = (*frame.depth.shape, ppm)
                cache.put(key, known)
            h, w, ppm = known
            n = metric_size(h, w, image_size, ppm, scale_range, max_size)
            usable = ppm is not None and math.isfinite(ppm) and ppm > 0
            out.append((n, float(ppm) * n / max(h, w) if usable else None))
        if progress is not None:
            progress(i + 1, len(samples))
    cache.save()
    return out


class TableScaleCache:
    """What sizing a training frame for the network costs a table-plane fit for (its image
    size and :func:`~mgbt.perception.inputs.frame_px_per_m`), kept between runs: 50-80 ms a
    frame, minutes for a few thousand frames before every ``mgbt train``.

    One JSON file, ``$MGBT_CACHE_DIR/table-scale.json`` (default ``$XDG_CACHE_HOME/mgbt``, else
    ``~/.cache/mgbt``; ``MGBT_CACHE_DIR=off``: no cache). An entry is keyed by the file's path,
    size and modification time, the data set's K and depth scale (depth/ samples) and the
    table fit, so an edited file or another fit is measured again. A cache that cannot be read
    or written is left alone: sizing then measures every frame, as without one.
    """

    MAX_ENTRIES = 200_000  # about 20 MB; beyond it the oldest entries go

    def __init__(self, path: Path | None, fit, entries: dict, objects=None) -> None:
        self.path = path
        # what the scale depends on besides the file: the fit, and where it is measured
        self.fit = repr(fit) if objects is None else f"{fit!r}|{objects!r}"
        self.entries = entries
        self.dirty = False

    @classmethod
    def open(cls, fit, objects=None) -> "TableScaleCache":
        import json
        import os

        env = os.environ.get("MGBT_CACHE_DIR", "")
        if env.strip().lower() == "off":
            return cls(None, fit, {}, objects)
        base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mgbt"
        path = base / "table-scale.json"
        try:
            entries = json.loads(path.read_text())
            if not isinstance(entries, dict):
                entries = {}
        except (OSError, ValueError):
            entries = {}
        return cls(path, fit, entries, objects)

    def key(self, sample: "Sample") -> str | None:
        import hashlib

        f = sample.frame if sample.source != "depth" and sample.frame is not None else sample.depth
        try:
            st = Path(f).stat()  # type: ignore[arg-type]
        except (OSError, TypeError):
            return None
        k = np.asarray(sample.K, np.float64).tobytes() if sample.K is not None else b""
        ident = f"{Path(f).resolve()}|{st.st_size}|{st.st_mtime_ns}|{sample.depth_scale}|{self.fit}|".encode() + k
        return hashlib.sha1(ident).hexdigest()

    def get(self, key: str | None) -> tuple | None:
        v = self.entries.get(key) if key is not None else None
        if not (isinstance(v, list) and len(v) == 3):
            return None
        try:  # an entry edited or damaged by hand is measured again
            h, w, ppm = int(v[0]), int(v[1]), (None if v[2] is None else float(v[2]))
        except (TypeError, ValueError):
            return None
        return (h, w, ppm) if h > 0 and w > 0 and (ppm is None or math.isfinite(ppm)) else None

    def put(self, key: str | None, value: tuple) -> None:
        if key is None or self.path is None:
            return
        h, w, ppm = value
        self.entries.pop(key, None)  # re-inserted last: the newest
        self.entries[key] = [int(h), int(w), None if ppm is None else float(ppm)]
        self.dirty = True

    def save(self) -> None:
        import json

        from mgbt.atomic import atomic_write

        if not self.dirty or self.path is None:
            return
        items = list(self.entries.items())[-self.MAX_ENTRIES :]
        try:
            atomic_write(self.path, json.dumps(dict(items)), make_parents=True)
        except Exception as exc:  # a read-only home, a full disk: sizing just measures again next time
            log.debug("table-scale cache %s not written (%s)", self.path, exc)
        self.dirty = False
