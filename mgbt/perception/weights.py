"""Detector weights files: plain tensors + JSON metadata, read with ``weights_only=True``.

A weights file (``torch.save``) holds only a dict of plain data, so that
``torch.load(path, map_location="cpu", weights_only=True)`` can read it and an
unrestricted pickle is never run::

    {"format": "mgbt.detector/v1",
     "state_dict": {name: tensor, ...},      # the network (EMA weights), float16 or float32
     "meta": "<JSON text>"}                  # model spec, anchors, classes, input mode,
                                             # config, training and data summary, metrics

The shipped weights live in ``mgbt/resources/weights/`` as ``yolo_<input>_<angle_mode>.pt``
with their model cards in ``model_card.json`` (one entry per weights file). A missing,
corrupt or foreign file is one :class:`~mgbt.errors.WeightsError` line naming the path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mgbt.atomic import atomic_open, atomic_write
from mgbt.config import RESOURCES
from mgbt.errors import WeightsError, one_line
from mgbt.perception.anchors import CELL_MODES
from mgbt.perception.inputs import SCALE_AT

__all__ = [
    "FORMAT",
    "WEIGHTS_DIR",
    "shipped_weights_path",
    "save_weights",
    "load_weights",
    "atomic_torch_save",
    "file_sha256",
    "write_model_card",
    "read_model_card",
]

FORMAT = "mgbt.detector/v1"
CKPT_FORMAT = "mgbt.train-checkpoint/v1"  # mgbt train's last.pt (read for its EMA weights)
WEIGHTS_DIR = RESOURCES / "weights"
CARD_NAME = "model_card.json"


def shipped_weights_path(input_mode: str, angle_mode: str) -> Path:
    """Where the package's weights for an input and angle mode live."""
    return WEIGHTS_DIR / f"yolo_{input_mode}_{angle_mode}.pt"


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file (model cards, ONNX exports), read 1 MB at a time."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` to a temporary file beside ``path``, then rename over it."""
    import torch

    with atomic_open(path, make_parents=True) as fh:
        torch.save(obj, fh)


def save_weights(path: str | Path, state_dict: dict, meta: dict, half: bool = True) -> None:
    """Write a weights file (atomically). ``meta`` must be JSON-able."""
    sd = {}
    for k, v in state_dict.items():
        t = v.detach().cpu().clone()
        if half and t.is_floating_point():
            t = t.half()
        sd[k] = t.contiguous()
    meta = dict(meta)
    meta["dtype"] = "float16" if half else "float32"
    atomic_torch_save({"format": FORMAT, "state_dict": sd, "meta": json.dumps(meta, sort_keys=True)}, path)


def load_weights(path: str | Path) -> tuple[dict, dict]:
    """Read a weights file with ``weights_only=True``.

    Returns:
        ``(state_dict, meta)``: float32 tensors, and the parsed metadata.

    Raises:
        WeightsError: ``"<path>: <problem>"`` on one line: missing, unreadable, refused
        (objects other than plain data), or not an mgbt detector weights file.
    """
    import pickle

    import torch

    p = Path(path)
    if not p.exists():
        raise WeightsError(f"{p}: no such weights file (train one with 'mgbt train', see README)")
    if not p.is_file():
        raise WeightsError(f"{p}: not a file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise WeightsError(f"{p}: cannot read ({exc.strerror or type(exc).__name__})") from None
    if head != b"PK\x03\x04":  # torch.save's zip archive; a bare pickle is never unpickled
        raise WeightsError(f"{p}: not a torch weights file (no zip archive); expected a file written by mgbt train")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        msg = str(exc)
        if "GLOBAL" in msg or "global" in msg:
            raise WeightsError(
                f"{p}: refused: the file holds objects other than tensors and plain data (loaded with weights_only=True)"
            ) from None
        raise WeightsError(f"{p}: corrupt weights file (cannot be unpickled as plain data)") from None
    except Exception as exc:  # zip errors, EOF, RuntimeError from a truncated archive, ...
        raise WeightsError(f"{p}: corrupt or truncated weights file ({type(exc).__name__}: {one_line(exc, 160)})") from None
    if isinstance(obj, dict) and obj.get("format") == CKPT_FORMAT:  # a run's last.pt: its EMA weights
        obj = {"format": FORMAT, "state_dict": obj.get("ema"), "meta": obj.get("meta")}
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise WeightsError(f"{p}: not an mgbt detector weights file (expected format {FORMAT})")
    sd, meta_text = obj.get("state_dict"), obj.get("meta")
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise WeightsError(f"{p}: state_dict: missing or not a dict of tensors")
    try:
        meta = json.loads(meta_text)
    except (TypeError, ValueError):
        raise WeightsError(f"{p}: meta: missing or not JSON") from None
    check_meta(p, meta)
    sd = {k: (v.float() if v.is_floating_point() else v) for k, v in sd.items()}
    return sd, meta


INPUT_CHANNELS = {"gbd": 3, "rgb": 3, "rgbd": 4}


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x: Any) -> bool:
    import math

    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def check_meta(path: str | Path, meta: Any) -> None:
    """Everything the detector reads from a weights file's metadata, checked up front: the
    network spec, the anchors, the classes, the input mode and size, and that they agree
    (what :class:`~mgbt.perception.model.ModelSpec` and
    :class:`~mgbt.perception.anchors.AnchorSet` would otherwise trip over).

    Raises:
        WeightsError: ``"<path>: meta: <key>: <problem>"``.
    """
    p = Path(path)

    def bad(where: str, problem: str) -> WeightsError:
        return WeightsError(f"{p}: meta: {where}: {problem}")

    if not isinstance(meta, dict):
        raise WeightsError(f"{p}: meta: not a JSON object")
    for key in ("spec", "anchors", "classes", "input", "image_size"):
        if key not in meta:
            raise WeightsError(f"{p}: meta: no {key!r}")
    spec = meta["spec"]
    if not isinstance(spec, dict):
        raise bad("spec", "not a JSON object")
    for key in ("in_channels", "num_classes", "anchors_per_scale", "angle_output", "strides",
                "width_multiple", "depth_multiple"):
        if key not in spec:
            raise bad("spec", f"no {key!r}")
    strides = spec["strides"]
    if (not isinstance(strides, list) or not 1 <= len(strides) <= 3 or not all(_is_int(s) for s in strides)
            or any(s not in (8, 16, 32) for s in strides) or strides != sorted(set(strides))):
        raise bad("spec: strides", "expected 1 to 3 of 8, 16, 32, increasing")
    aps = spec["anchors_per_scale"]
    if (not isinstance(aps, list) or len(aps) != len(strides)
            or not all(_is_int(a) and 1 <= a <= 1024 for a in aps)):
        raise bad("spec: anchors_per_scale", "expected one anchor count (1 to 1024) per stride")
    if not (_is_int(spec["num_classes"]) and 1 <= spec["num_classes"] <= 10000):
        raise bad("spec: num_classes", "expected an integer from 1 to 10000")
    if not isinstance(spec["angle_output"], bool):
        raise bad("spec: angle_output", "expected true or false")
    if not isinstance(spec.get("towel_mask", False), bool):
        raise bad("spec: towel_mask", "expected true or false")
    for key in ("width_multiple", "depth_multiple"):
        if not (_is_num(spec[key]) and 0 < spec[key] <= 2.0):
            raise bad(f"spec: {key}", "expected a number in (0, 2]")
    inp = meta["input"]
    if inp not in INPUT_CHANNELS:
        raise bad("input", f"expected one of {', '.join(INPUT_CHANNELS)}")
    if spec["in_channels"] != INPUT_CHANNELS[inp]:
        raise bad("spec: in_channels", f"{spec['in_channels']!r} does not fit input {inp!r} ({INPUT_CHANNELS[inp]} channels)")
    classes = meta["classes"]
    if not isinstance(classes, list) or not all(isinstance(c, str) for c in classes):
        raise bad("classes", "expected a list of class names")
    if len(classes) != spec["num_classes"]:
        raise bad("classes", f"{len(classes)} names for a network of {spec['num_classes']} classes")
    if not (_is_int(meta["image_size"]) and 32 <= meta["image_size"] <= 2048):
        raise bad("image_size", "expected an integer from 32 to 2048")
    if "depth_range_m" in meta and not (_is_num(meta["depth_range_m"]) and meta["depth_range_m"] > 0):
        raise bad("depth_range_m", "expected a positive number of metres")
    sr = meta.get("scale_range_px_per_m")
    if sr is not None and not (isinstance(sr, list) and len(sr) == 2 and all(_is_num(v) for v in sr) and 0 < sr[0] <= sr[1]):
        raise bad("scale_range_px_per_m", "expected null or [lo, hi] pixels per metre, 0 < lo <= hi")
    if meta.get("scale_at", "axis") not in SCALE_AT:
        raise bad("scale_at", "expected axis or objects")
    anchors = meta["anchors"]
    if not isinstance(anchors, dict):
        raise bad("anchors", "not a JSON object")
    if anchors.get("strides") != strides:
        raise bad("anchors: strides", f"{anchors.get('strides')!r} differ from the network's {strides}")
    lists = anchors.get("anchors")
    if not isinstance(lists, list) or len(lists) != len(strides):
        raise bad("anchors: anchors", "expected one list of anchors per stride")
    for k, (scale, n) in enumerate(zip(lists, aps)):
        if not isinstance(scale, list) or len(scale) != n:
            raise bad(f"anchors: anchors[{k}]", f"expected {n} anchors (spec: anchors_per_scale)")
        for a in scale:
            if (not isinstance(a, list) or len(a) != 3 or not all(_is_num(v) for v in a)
                    or not (a[0] > 0 and a[1] > 0)):
                raise bad(f"anchors: anchors[{k}]", "each anchor is [length > 0, width > 0, angle] in pixels and degrees")
    mode = anchors.get("mode", "regress")
    if mode not in ("regress", "paper"):
        raise bad("anchors: mode", "expected regress or paper")
    if spec["angle_output"] != (mode == "regress"):
        raise bad("spec: angle_output", f"{spec['angle_output']} does not fit angle mode {mode!r}")
    if anchors.get("cells", "centre") not in CELL_MODES:
        raise bad("anchors: cells", "expected " + " or ".join(CELL_MODES))
    if "residual_deg" in anchors and not (_is_num(anchors["residual_deg"]) and 0 < anchors["residual_deg"] <= 90):
        raise bad("anchors: residual_deg", "expected a number in (0, 90]")


def write_model_card(weights_path: str | Path, card: dict) -> Path:
    """Merge ``card`` into ``model_card.json`` beside the weights, under the weights' file name."""
    wp = Path(weights_path)
    cp = wp.parent / CARD_NAME
    cards: dict = {}
    if cp.is_file():
        try:
            cards = json.loads(cp.read_text(encoding="utf-8"))
        except ValueError:
            cards = {}
    cards[wp.name] = _portable(card, [Path.cwd(), RESOURCES.parent.parent])
    atomic_write(cp, json.dumps(cards, indent=2, sort_keys=True) + "\n")
    return cp


def _portable(value: Any, roots: list[Path]) -> Any:
    """``value`` with absolute paths under one of ``roots`` made relative to it (a card that
    ships names ``data/train3k``, not the folder of the machine that trained it)."""
    if isinstance(value, dict):
        return {k: _portable(v, roots) for k, v in value.items()}
    if isinstance(value, list):
        return [_portable(v, roots) for v in value]
    if isinstance(value, str) and value.startswith("/"):
        for root in roots:
            prefix = str(root.resolve()).rstrip("/") + "/"
            if value.startswith(prefix):
                return value[len(prefix):]
    return value


def read_model_card(weights_path: str | Path) -> dict | None:
    wp = Path(weights_path)
    cp = wp.parent / CARD_NAME
    if not cp.is_file():
        return None
    try:
        return json.loads(cp.read_text(encoding="utf-8")).get(wp.name)
    except ValueError:
        return None
