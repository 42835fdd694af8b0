"""A simulated world's state as a scene: the template scene's camera, table and looks with
the objects at the state's poses and its towels as their cloth meshes. Shared by the closed
loop (:mod:`mgbt.sim.physics.episode`) and the data sets of settled frames
(:mod:`mgbt.sim.dataset`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mgbt.sim.physics.world import WorldState

__all__ = ["settled_scene"]


def _rigid_objects(state: WorldState, template: Any) -> list:
    """The scene's RigidObjects at the state's poses (looks kept from ``template``, by id)."""
    from dataclasses import replace

    looks = {k: o for k, o in enumerate(template.objects)}
    out = []
    for b in state.objects:
        base = looks.get(b.id)
        if base is None:
            continue
        out.append(replace(base, center=np.asarray(b.pos, float).copy(), rotation=b.rotation))
    return out


def settled_scene(state: WorldState, template: Any) -> Any:
    """The template :class:`~mgbt.sim.scene.Scene` (camera, table, looks) with the objects at
    ``state``'s poses and its towels as their cloth meshes."""
    from dataclasses import replace

    from mgbt.sim.scene import towel_from_mesh

    towel_looks = {j: t for j, t in enumerate(template.towels)}
    towels = []
    for c in state.towels:
        look = towel_looks.get(c.id)
        colour = look.color if look is not None else c.color
        towels.append(towel_from_mesh(c.vertices, c.triangles, 2.0 * c.radius, colour))
    return replace(template, objects=_rigid_objects(state, template), towels=towels)
