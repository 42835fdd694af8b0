"""Albedo of issue 35's world (:mod:`mgbt.sim.world_records`): each distractor, the floor, the
walls and the blocks in their own flat colour times the frame's texture grain. No generator
draws, so the shading's own draws stay in step with a scene without them. (The table's slab
edge and legs carry the table's id and look; how any of it is textured is the shading's to
change, mgbt/sim/shading.py.)
"""

from __future__ import annotations

import numpy as np

from mgbt.sim.scene_records import Scene
from mgbt.sim.world_records import DISTRACTOR_ID0, surround_ids

__all__ = ["world_albedo", "paint_world"]


def world_albedo(scene: Scene) -> dict[int, tuple[float, float, float]]:
    """Instance id -> RGB in [0, 1] of every distractor and every surface beyond the table."""
    out = {DISTRACTOR_ID0 + d: tuple(dis.color) for d, dis in enumerate(scene.distractors)}
    if scene.world is not None:
        floor_id, wall_ids, block_ids = surround_ids(scene.world)
        out[floor_id] = tuple(scene.world.floor_color)
        out.update({i: tuple(w.color) for i, w in zip(wall_ids, scene.world.walls)})
        out.update({i: tuple(b.color) for i, b in zip(block_ids, scene.world.blocks)})
    return out  # type: ignore[return-value]


def paint_world(scene: Scene, inst: np.ndarray, albedo: list[np.ndarray], grain: np.ndarray) -> None:
    """Write the world's colours into ``albedo`` (three (H, W) float32 planes R, G, B) where the
    instance map ``inst`` (H, W) shows them, times ``grain`` (H, W) float32, in place."""
    for iid, col in world_albedo(scene).items():
        m = inst == iid
        if m.any():
            g = grain[m]
            for c in range(3):
                albedo[c][m] = g * np.float32(col[c])
