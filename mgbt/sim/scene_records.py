"""Scene descriptions for synthetic mixed tables: pure data (:class:`Scene`, its rigid objects
and towels) and what :func:`~mgbt.sim.scene_sampling.sample_scene` draws them from
(:class:`SceneParams`).

A :class:`Scene` says what lies on the table and where the camera is
(:class:`~mgbt.sim.camera_model.Camera`); nothing here renders or draws random numbers.
Everything is in the **base (table) frame**: z up, the table top at z = 0, metres. Rigid
objects rest on the table (never on each other) in sampled scenes, in any pose in a physics
state; towels lie over whatever is beneath them (their surface is made in
:mod:`mgbt.sim.towel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from mgbt.geometry.rbox import min_area_box

from .camera_model import Camera
from .world_records import Distractor, World

__all__ = [
    "KINDS", "DEFAULT_KIND_WEIGHTS", "RIGID_SHAPES", "COVERED_CLASS", "rot_z", "RigidObject", "Wrinkle", "Towel",
    "Scene", "SceneParams", "make_object", "towel_from_mesh",
]


KINDS: tuple[str, ...] = ("clear_rigid", "crowded_rigid", "covered", "towel_only", "empty")
DEFAULT_KIND_WEIGHTS: dict[str, float] = {
    "clear_rigid": 0.30,
    "crowded_rigid": 0.25,
    "covered": 0.30,
    "towel_only": 0.10,
    "empty": 0.05,
}
#: Rigid classes and their shapes (docs/conventions.md#classes); class ids come from the config's class list.
RIGID_SHAPES: dict[str, str] = {"toothpaste": "box", "box": "box", "can": "cylinder"}
#: Class an object of each shape gets when it is covered (visible share below the threshold).
COVERED_CLASS: dict[str, str] = {"box": "covered_rectangle", "cylinder": "covered_cylinder"}


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` radians about the base z axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class RigidObject:
    """A rigid object on the table (base frame).

    ``rotation`` columns are the length, width and height axes; ``size`` the full extents
    ``[length, width, height]``. A cylinder (can): length = axis length, width = height =
    diameter, axis = the length axis. Sampled scenes rest every object on a face (a can on
    its side: ``rotation = rot_z(yaw)``); a physics state may leave any rotation (toppled,
    leaning, rolled) and the object a hair below or above the table.
    """

    cls: str
    shape: str  # "box" | "cylinder"
    center: np.ndarray  # (3,)
    rotation: np.ndarray  # (3, 3)
    size: np.ndarray  # (3,)
    color: tuple[float, float, float]
    color2: tuple[float, float, float]  # label / band colour
    pattern: str = "plain"  # plain | band | ends (texture drawn by the renderer)
    pattern_pos: float = 0.0  # band centre along the length axis, fraction of the length in [-0.5, 0.5]

    @property
    def yaw(self) -> float:
        return math.atan2(self.rotation[1, 0], self.rotation[0, 0])

    def footprint(self) -> np.ndarray:
        """Base-frame xy outline of the object seen from above, counter-clockwise.

        (4, 2) rectangle corners when the height axis is vertical (the object rests on a
        face, or a can lies on its side); otherwise (toppled, leaning) the (k, 2) convex
        hull of :meth:`outline_points` in the table plane.
        """
        if abs(self.rotation[2, 2]) < 1.0 - 1e-9:
            from mgbt.sim.outline import outline_hull  # cv2, imported on first use

            return outline_hull(self.outline_points()[:, :2])
        hl, hw = 0.5 * self.size[0], 0.5 * self.size[1]
        local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
        return self.center[:2] + local @ self.rotation[:2, :2].T

    def outline_points(self, segments: int = 96) -> np.ndarray:
        """(N, 3) base-frame points whose convex hull is the solid, in any pose.

        A box's eight corners; a can's two end circles, ``segments`` points each (not its
        bounding box, whose corners stick out past the cylinder). Any view of the solid
        (a camera's silhouette, the shadow on the table) is the hull of their projection.
        """
        if self.shape != "cylinder":
            return self.corners3d()
        L, r = self.size[0], 0.5 * self.size[1]
        a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
        ring = np.stack([np.cos(a) * r, np.sin(a) * r], 1)
        local = np.concatenate(
            [np.concatenate([np.full((len(a), 1), s * L / 2), ring], 1) for s in (-1.0, 1.0)]
        )
        return self.center + local @ self.rotation.T

    def corners3d(self) -> np.ndarray:
        """(8, 3) corners of the bounding box (bottom four, then top four), base frame."""
        hl, hw, hh = 0.5 * self.size
        sx = np.array([-1, 1, 1, -1, -1, 1, 1, -1]) * hl
        sy = np.array([-1, -1, 1, 1, -1, -1, 1, 1]) * hw
        sz = np.array([-1, -1, -1, -1, 1, 1, 1, 1]) * hh
        return self.center + np.stack([sx, sy, sz], axis=1) @ self.rotation.T


@dataclass
class Wrinkle:
    """One ridge of a towel, in towel-local coordinates (metres).

    The crest runs through ``center`` along ``angle`` for ``length``; it bends sideways by
    ``bend`` at its ends (a parabola); the cross-section is a Gaussian of height ``height``
    and standard deviation ``sigma`` (full width at half height = 2.355 sigma).
    """

    center: tuple[float, float]
    angle: float
    length: float
    height: float
    sigma: float
    bend: float = 0.0


@dataclass
class Towel:
    """A towel lying on the table or over objects.

    ``center`` is the base-frame xy of the towel's middle, ``yaw`` the direction of its
    length; ``size`` = (length, width) of the flat cloth. The surface is made by
    :func:`mgbt.sim.towel.build_towel` from these parameters and what lies beneath.

    ``mesh`` (a cloth simulator's state): ``((V, 3) float base-frame vertices, (T, 3) int
    triangles)``, the mid-surface of the cloth's vertex spheres of radius ``thickness / 2``.
    When given, it is the towel's surface (:func:`mgbt.sim.towel.mesh_surface`) and the drape
    parameters (wrinkles, slope, smooth, fold, edges, undulation, border) are not used;
    ``center``, ``yaw`` and ``size`` should then be the cloth's current rectangle in the table
    plane, which the scene JSON and the judge read as the towel's shape
    (:func:`towel_from_mesh` sets them so).
    """

    center: tuple[float, float]
    yaw: float
    size: tuple[float, float]
    thickness: float
    color: tuple[float, float, float]
    wrinkles: list[Wrinkle] = field(default_factory=list)
    slope: float = 0.9  # how steeply the cloth falls from a covered object (rise / run)
    smooth: float = 0.006  # Gaussian rounding of the drape (metres)
    fold: tuple[float, float, float] | None = None  # fold line (nx, ny, offset) in local coords: n.p > offset folds over
    edge_coeffs: tuple[float, ...] = ()  # edge waviness: amplitudes (metres) of sinusoids along the edges
    edge_phase: tuple[float, ...] = ()
    undulation: tuple[tuple[float, float, float, float], ...] = ()  # (amplitude, kx, ky, phase) low-frequency swell
    border: bool = True  # a woven band near the edges (texture only)
    mesh: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    def rect_corners(self) -> np.ndarray:
        """(4, 2) base-frame xy corners of the flat towel rectangle."""
        hl, hw = 0.5 * self.size[0], 0.5 * self.size[1]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
        R = np.array([[c, -s], [s, c]])
        return np.asarray(self.center) + local @ R.T


@dataclass
class Scene:
    """Everything the renderer needs, as plain data (base frame).

    Attributes:
        kind: one of :data:`KINDS` (or a fixture's own name).
        seed: the seeds the scene was drawn from (``[seed, index]`` for data sets).
        camera: the :class:`Camera`.
        objects: rigid objects; index k is instance id k.
        towels: towels in lying order (later ones lie over earlier ones); index j is instance id 1000 + j.
        table_color: RGB in [0, 1].
        table_pattern: ``plain`` | ``wood`` | ``speckle``.
        light: (3,) unit vector toward the light, base frame.
        hard_case: white objects on a white table under a white towel.
        pixel_noise: scale of the per-pixel colour noise (texture grain, sensor noise);
            the committed fixtures use less, so that they compress well.
        distractors: objects of none of the classes on the table, never labelled; index d
            is instance id 2000 + d (:mod:`mgbt.sim.world_records`).
        world: a finite table and what lies beyond it; None: the unbounded plane z = 0.
    """

    kind: str
    seed: list[int]
    camera: Camera
    objects: list[RigidObject] = field(default_factory=list)
    towels: list[Towel] = field(default_factory=list)
    table_color: tuple[float, float, float] = (0.55, 0.42, 0.30)
    table_pattern: str = "wood"
    light: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.2, 0.93]))
    hard_case: bool = False
    pixel_noise: float = 1.0
    distractors: list[Distractor] = field(default_factory=list)
    world: World | None = None


@dataclass(frozen=True)
class SceneParams:
    """What :func:`sample_scene` draws from (the ``sim`` config section feeds it)."""

    width: int = 640
    height: int = 480
    focal_px: float = 600.0
    focal_jitter: float = 0.03  # relative
    camera_height_m: tuple[float, float] = (0.6, 0.8)
    tilt_deg: tuple[float, float] = (0.0, 25.0)
    kind_weights: tuple[tuple[str, float], ...] = tuple(DEFAULT_KIND_WEIGHTS.items())
    hard_case_fraction: float = 0.15
    max_objects: int = 7
    towel_size_m: tuple[float, float] = (0.25, 0.40)  # a towel's long side (sim.towel_size_m)
    towel_aspect: tuple[float, float] = (0.75, 1.0)  # short side / long side, kept in towel_size_m
    # A camera drawn anew per frame (mgbt.sim.cameras' ``random`` preset): (width, height)
    # choices and a uniform fx range. Empty / None: the fixed camera above, drawn exactly as
    # it always was (same generator calls, so the same seed gives the same frames).
    resolutions: tuple[tuple[int, int], ...] = ()
    focal_range_px: tuple[float, float] | None = None
    #: a random camera's image corners stay this far below the horizon (degrees): a wide lens
    #: tilted 40 degrees would otherwise see the table run out to the horizon
    min_corner_depression_deg: float = 20.0


def make_object(
    cls: str,
    xy: Sequence[float],
    yaw: float,
    size: Sequence[float],
    color: Sequence[float] = (0.8, 0.1, 0.1),
    color2: Sequence[float] = (0.95, 0.95, 0.95),
    pattern: str = "plain",
    pattern_pos: float = 0.0,
) -> RigidObject:
    """A rigid object of class ``cls`` resting on the table at base ``xy`` with ``yaw`` (radians).

    ``size`` is (length, width, height) for boxes and (length, diameter) or
    (length, diameter, diameter) for cans.
    """
    shape = RIGID_SHAPES.get(cls, "box")
    s = [float(v) for v in size]
    if shape == "cylinder":
        s = [s[0], s[1], s[1]]
    if len(s) != 3:
        raise ValueError(f"size of a {cls} needs 3 values, got {size}")
    if s[1] > s[0]:
        raise ValueError(f"{cls}: width {s[1]} exceeds length {s[0]}")
    return RigidObject(
        cls=cls,
        shape=shape,
        center=np.array([xy[0], xy[1], s[2] / 2.0]),
        rotation=rot_z(yaw),
        size=np.array(s),
        color=tuple(float(c) for c in color),  # type: ignore[arg-type]
        color2=tuple(float(c) for c in color2),  # type: ignore[arg-type]
        pattern=pattern,
        pattern_pos=pattern_pos,
    )


def towel_from_mesh(
    vertices: np.ndarray,
    triangles: np.ndarray,
    thickness: float,
    color: tuple[float, float, float] = (0.9, 0.9, 0.9),
) -> Towel:
    """A towel whose surface is a cloth mesh (see :class:`Towel`).

    Args:
        vertices: (V, 3) base-frame mid-surface vertices, V >= 1.
        triangles: (T, 3) int vertex indices.
        thickness: the cloth's thickness (twice its vertex-sphere radius), metres.
        color: RGB in [0, 1].

    Returns:
        A :class:`Towel` with that mesh; its rectangle (``center``, ``yaw``, ``size``) is the
        minimum-area rectangle of the vertices in the table plane, the cloth as it lies now.
    """
    v = np.array(vertices, dtype=np.float64)  # copies: the towel is a snapshot of the cloth
    cx, cy, length, width, angle = min_area_box(v[:, :2])
    return Towel(
        center=(float(cx), float(cy)),
        yaw=math.radians(float(angle)),
        size=(float(length), float(width)),
        thickness=float(thickness),
        color=tuple(float(c) for c in color),  # type: ignore[arg-type]
        mesh=(v, np.array(triangles)),
    )
