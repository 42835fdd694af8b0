"""What a scene holds besides the classes (issue 35): distractors on the table and the world
beyond a finite table -- pure data, base frame (z up, table top at z = 0, metres), drawn by
:mod:`mgbt.sim.world_sampling`, meshed by :mod:`mgbt.sim.world_meshes`.

A :class:`~mgbt.sim.scene_records.Scene` without them (``distractors`` empty, ``world`` None)
is the unbounded table every scene before issue 35 was: the analytic plane z = 0 everywhere.

Instance ids (beside -1 table, k object, 1000 + j towel): distractor d -> 2000 + d
(:data:`DISTRACTOR_ID0`); the table's slab edge and legs -> -1 (they are the table); the
surfaces beyond it -> :data:`FLOOR_ID` (3000), then each wall w -> 3001 + w, then each block b
(a robot's base or a box beside the table) -> 3001 + len(walls) + b (:func:`surround_ids`).
(Not negative: a frame's instance ids are -1 or more, docs/formats.md.) Ids from 2000 on
are never labelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DISTRACTOR_ID0", "FLOOR_ID", "WORLD_STREAM", "DISTRACTOR_KINDS", "Distractor", "TableExtent", "Block",
    "Wall", "World", "WorldOptions", "surround_ids", "world_rng",
]

DISTRACTOR_ID0 = 2000
FLOOR_ID = 3000
#: the world's draws come from ``default_rng([seed, index, WORLD_STREAM, part])``, apart from
#: the scene's own generator (streams 1: split, 2: settle, 3: looks are taken)
WORLD_STREAM = 35
#: the procedural distractor kinds (:func:`mgbt.sim.world_meshes.distractor_mesh` says what each is)
DISTRACTOR_KINDS: tuple[str, ...] = ("bowl", "mug", "bottle", "fruit", "tool", "toy")


def world_rng(seed: int, index: int, part: int) -> np.random.Generator:
    """The generator of one part of frame ``index``'s world: 0 the table and what lies beyond
    it, 1 the distractors (so that turning one option on does not move the other's draws)."""
    return np.random.default_rng([int(seed), int(index), WORLD_STREAM, int(part)])


def _rect(center: np.ndarray, yaw: float, half: np.ndarray) -> np.ndarray:
    """(4, 2) counter-clockwise corners of a rectangle."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * np.asarray(half, float)
    return np.asarray(center, float)[:2] + local @ np.array([[c, -s], [s, c]]).T


@dataclass
class Distractor:
    """An object of none of the classes, resting on the table (never labelled).

    ``center`` is the base-frame middle of its bounding box's bottom face (on the table),
    ``yaw`` the direction of its local x axis, ``size`` (3,) the box's extents along local
    x, y, z; ``variant`` the shape within ``kind`` and ``params`` its dimensions (metres), from
    which :func:`mgbt.sim.world_meshes.distractor_mesh` rebuilds the mesh exactly.
    """

    kind: str
    variant: str
    center: np.ndarray  # (3,)
    yaw: float
    size: np.ndarray  # (3,)
    color: tuple[float, float, float]
    params: dict[str, float] = field(default_factory=dict)

    def footprint(self) -> np.ndarray:
        """(4, 2) base-frame xy corners of its bounding box, counter-clockwise."""
        return _rect(self.center, self.yaw, 0.5 * np.asarray(self.size[:2]))

    def corners3d(self) -> np.ndarray:
        """(8, 3) corners of its bounding box (bottom four, then top four), base frame."""
        fp = self.footprint()
        z = float(self.center[2])
        return np.concatenate([np.c_[fp, np.full(4, z)], np.c_[fp, np.full(4, z + self.size[2])]])


@dataclass(frozen=True)
class TableExtent:
    """A finite table top: the rectangle of ``half_size`` (2,) about ``center`` (2,) turned by
    ``yaw`` radians, in the table plane z = 0 of the base frame."""

    center: tuple[float, float]
    yaw: float
    half_size: tuple[float, float]

    def corners(self) -> np.ndarray:
        """(4, 2) base-frame xy corners, counter-clockwise."""
        return _rect(np.asarray(self.center), self.yaw, np.asarray(self.half_size))

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) base-frame xy -> (..., 2) coordinates along the table's length and width axes."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = np.asarray(xy, float) - np.asarray(self.center)
        return np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c], -1)

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(...,) bool: base-frame xy (..., 2) on the table, at least ``margin`` from its edge."""
        q = np.abs(self.to_local(xy))
        return (q[..., 0] <= self.half_size[0] - margin) & (q[..., 1] <= self.half_size[1] - margin)


@dataclass(frozen=True)
class Block:
    """A solid standing on the floor beside the table: ``shape`` ``box`` (a cabinet, a crate)
    or ``cylinder`` (a robot's base, ``size`` = (diameter, diameter, height)); ``center`` (2,)
    its base-frame xy, ``yaw`` radians, ``size`` (3,) extents, rising from the floor to
    ``top_z`` (above or below the table top)."""

    kind: str  # robot_base | box
    shape: str  # box | cylinder
    center: tuple[float, float]
    yaw: float
    size: tuple[float, float, float]
    top_z: float
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Wall:
    """A vertical wall through the base-frame xy ``point`` (2,) with unit ``normal`` (2,)
    toward the table, from the floor to 2.5 m above it."""

    point: tuple[float, float]
    normal: tuple[float, float]
    color: tuple[float, float, float]


@dataclass(frozen=True)
class World:
    """The world around a finite table: its top (``extent``), the slab's ``thickness`` and
    legs, the floor ``floor_z`` below the top (negative), walls and blocks."""

    extent: TableExtent
    thickness: float
    floor_z: float
    floor_color: tuple[float, float, float]
    walls: tuple[Wall, ...] = ()
    blocks: tuple[Block, ...] = ()


def surround_ids(world: World) -> tuple[int, list[int], list[int]]:
    """Instance ids of the floor, of each wall and of each block (module docstring)."""
    walls = [FLOOR_ID + 1 + w for w in range(len(world.walls))]
    blocks = [FLOOR_ID + 1 + len(world.walls) + b for b in range(len(world.blocks))]
    return FLOOR_ID, walls, blocks


@dataclass(frozen=True)
class WorldOptions:
    """What ``mgbt synth`` adds to its scenes (all off: the scenes as they always were).

    Attributes:
        distractors: at most this many distractors a frame (1 .. N drawn; 0: none).
        beyond_table: a finite table, its edge, the floor below, walls, a robot's base or a box.
    """

    distractors: int = 0
    beyond_table: bool = False

    @property
    def any(self) -> bool:
        return self.distractors > 0 or self.beyond_table

    def to_yaml(self) -> dict:
        """data.yaml's ``world`` entry: the options and the generator stream they draw from."""
        return {
            "distractors": int(self.distractors),
            "distractor_kinds": list(DISTRACTOR_KINDS) if self.distractors else [],
            "beyond_table": bool(self.beyond_table),
            "stream": f"default_rng([seed, index, {WORLD_STREAM}, part]): part 0 table and beyond, 1 distractors",
        }
