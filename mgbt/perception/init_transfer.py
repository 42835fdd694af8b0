"""``mgbt train --init`` across class lists: a weights file whose classes are not the config's
(the shipped five into a config with a ``towel`` class) starts the new network.

Every tensor whose shape is the same in both networks is copied. The heads' last 1x1 convs
are the only tensors whose shape depends on the classes: per anchor they give ``t_x, t_y,
t_l, t_w, [t_theta], objectness, class_0 .. class_C-1``. Their box, angle and objectness
channels are copied, and so are the class channels of every class both lists hold (matched
by name, wherever it stands in either list); a class the weights do not know keeps the fresh
network's channel: its weights as ``nn.Conv2d`` draws them and its bias at the class prior
of :meth:`~mgbt.perception.model.RotatedYolo.init_biases`, as a network trained from nothing
starts. A class of the weights the config lacks is dropped.

The anchors, input and angle mode are what the copied channels mean, so they must be the
config's: :func:`check_anchors` refuses weights whose anchors the config would not build. One
difference is allowed: weights without cloth sizes (``detector.cloth_anchors``) start a config
with them, the cloth anchors appended at the coarsest scale starting fresh as a new class does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from mgbt.errors import MgbtError

__all__ = ["class_sources", "check_anchors", "transfer_state"]


def class_sources(path: Path, meta: dict, cfg) -> list[int | None] | None:
    """For each of the config's classes, its index among the weights' classes (None: new).

    Returns:
        None when the lists are the same (the weights load as they are).

    Raises:
        MgbtError: no class in common, or a class of both lists covered in one and not the
            other (its channel would mean another thing), one line.
    """
    theirs = [str(n) for n in meta["classes"]]
    ours = list(cfg.class_names)
    if theirs == ours:
        return None
    src = [theirs.index(n) if n in theirs else None for n in ours]
    if all(s is None for s in src):
        raise MgbtError(
            f"--init {path}: the weights' classes ({', '.join(theirs)}) share none with the config's ({', '.join(ours)})"
        )
    covered = meta.get("covered")
    if isinstance(covered, list) and len(covered) == len(theirs):
        for c, s in zip(cfg.classes, src):
            if s is not None and bool(covered[s]) != bool(c.covered):
                raise MgbtError(
                    f"--init {path}: class {c.name!r} is {'covered' if covered[s] else 'not covered'} in the weights,"
                    f" {'covered' if c.covered else 'not covered'} in the config (classes[].covered)"
                )
    return src


def _angles_text(angles: Sequence[float]) -> str:
    return "[" + ", ".join(f"{a:g}" for a in angles) + "]"


def check_anchors(path: Path, meta: dict, dc, cloth_anchors: int = 0) -> None:
    """The weights' anchors against those the config's ``detector.*`` would build (the sizes
    come from k-means of the boxes, so only their layout is compared: strides, anchors a
    scale, angles, the angle residual's bound, the cells and the cloth sizes).

    Weights without cloth sizes may start a config with them (``cloth_anchors`` > 0): the
    cloth sizes are then added, fresh (:func:`transfer_state`).

    Args:
        cloth_anchors: the cloth sizes the config builds (``detector.cloth_anchors`` where it
            has a cloth class, else 0).

    Raises:
        MgbtError: the first that differs, with the ``--set`` that matches the weights (one line).
    """
    from .anchors import AnchorSet

    a = AnchorSet.from_json(meta["anchors"])
    angles = sorted({round(x[2], 6) for s in a.anchors for x in s})
    ours_angles = sorted({round(float(x), 6) for x in dc.anchor_angles_deg})
    per_scale = a.per_scale[:-1] + [a.per_scale[-1] - a.cloth_anchor_count]  # the objects' anchors
    if a.mode == "regress":
        sizes = [n // max(len(angles), 1) for n in per_scale]
        ours_sizes = [dc.anchors_per_scale] * len(dc.strides)
        size_key, size_val = "detector.anchors_per_scale", sizes[0] if len(set(sizes)) == 1 else sizes
    else:  # paper: one angle an anchor, len(angles) anchors in all
        sizes, ours_sizes = [sum(per_scale)], [len(dc.anchor_angles_deg)]
        size_key, size_val = "detector.anchor_angles_deg", _angles_text(angles)
    if a.cloth_sizes and a.cloth_sizes != cloth_anchors:
        raise MgbtError(
            f"--init {path}: the weights have {a.cloth_sizes} cloth anchor sizes, the config {cloth_anchors};"
            f" fine-tuning keeps the weights' anchors (--set detector.cloth_anchors={a.cloth_sizes}, with a cloth class)"
        )
    checks = [
        ("strides", list(a.strides), list(dc.strides), "detector.strides", list(a.strides)),
        ("anchor angles", angles, ours_angles, "detector.anchor_angles_deg", _angles_text(angles)),
        ("anchors", sizes, ours_sizes, size_key, size_val),
        ("cells", a.cells, dc.cells, "detector.cells", a.cells),
    ]
    if a.mode == "regress":
        checks.append(("angle residual", a.residual_deg, float(dc.angle_residual_deg), "detector.angle_residual_deg", a.residual_deg))
    for what, theirs, ours, key, val in checks:
        if theirs != ours:
            t = _angles_text(theirs) if what == "anchor angles" else theirs
            o = _angles_text(ours) if what == "anchor angles" else ours
            raise MgbtError(
                f"--init {path}: the weights' {what} are {t}, the config's {o}; fine-tuning keeps the weights'"
                f" anchors (--set {key}={str(val).replace(' ', '')})"
            )


def transfer_state(model, state_dict: dict, old_spec, src: list[int | None]) -> dict:
    """Copy ``state_dict`` (a network of ``old_spec``'s classes) into ``model`` (the config's
    classes; already initialised as a fresh network, biases included), in place.

    Args:
        model: the new :class:`~mgbt.perception.model.RotatedYolo`.
        state_dict: the weights' tensors.
        old_spec: their :class:`~mgbt.perception.model.ModelSpec`.
        src: per new class, its index among the weights' classes, or None (fresh).
            The model may hold more anchors at a scale than the weights (cloth sizes appended):
            those start fresh.

    Returns:
        ``{"tensors_copied": n (whole), "tensors_partial": [the head convs, shared channels copied]}``.

    Raises:
        MgbtError: a tensor of the weights that fits nowhere (not a network of their spec).
    """
    import torch

    new_spec = model.spec
    identity = src == list(range(len(src))) and old_spec.num_classes == len(src)  # same classes: heads copy whole
    k_old, k_new = old_spec.outputs_per_anchor, new_spec.outputs_per_anchor
    io = 5 + int(old_spec.angle_output)  # channels before the classes: box (4), [angle], objectness
    # heads[j][-1] of the coarsest scale first (model.py): their conv's names
    head_convs = {f"heads.{j}.{len(h) - 1}" for j, h in enumerate(model.heads)}
    own = model.state_dict()
    copied, partial = 0, []
    missing = sorted(set(own) - set(state_dict))
    if missing or set(state_dict) - set(own):
        extra = sorted(set(state_dict) - set(own))
        raise MgbtError(f"the weights' tensors do not fit the network (missing {missing[:2]}, unexpected {extra[:2]})")
    with torch.no_grad():
        for name, t in state_dict.items():
            dst = own[name]
            if tuple(t.shape) == tuple(dst.shape) and (name.rsplit(".", 1)[0] not in head_convs or identity):
                dst.copy_(t)
                copied += 1
                continue
            if name.rsplit(".", 1)[0] not in head_convs:
                raise MgbtError(f"the weights' tensor {name} is {tuple(t.shape)}, the network's {tuple(dst.shape)}")
            # (A * K, ...) -> (A, K, ...): per anchor, the shared channels; anchors the weights
            # lack (cloth sizes appended at the end of the coarsest scale) keep the fresh network's
            a = t.shape[0] // k_old
            a_new = dst.shape[0] // k_new
            if a * k_old != t.shape[0] or a_new * k_new != dst.shape[0] or a_new < a:
                raise MgbtError(f"the weights' tensor {name} is {tuple(t.shape)}: not {a} anchors of {k_old} outputs")
            old = t.reshape(a, k_old, *t.shape[1:])
            new = dst.view(a_new, k_new, *dst.shape[1:])[:a]
            new[:, :io] = old[:, :io]
            for c, s in enumerate(src):
                if s is not None:
                    new[:, io + c] = old[:, io + s]
            partial.append(name)
    return {"tensors_copied": copied, "tensors_partial": partial}
