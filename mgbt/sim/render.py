"""Render a :class:`~mgbt.sim.scene.Scene`: open3d raycasting for depth, instance ids, normals;
Lambert shading with cast shadows for colour; a depth-sensor model (:func:`render_scene`).

open3d is imported on first use only (``mgbt --help`` stays fast). All geometry is in the base
frame (table z = 0); the table itself is the analytic plane z = 0, not a mesh.

The steps, one module each (this module gathers their public names):

==================================  ==============================================================
:mod:`mgbt.sim.scene_meshes`        the scene as meshes with instance ids, towels draped or as
                                    their cloth mesh -- :func:`build_geometry`, :func:`object_mesh`,
                                    :func:`vertex_normals`, :func:`support_function`,
                                    :func:`cloth_covers`, :class:`SceneGeometry`, ``TOWEL_ID0``
:mod:`mgbt.sim.raycast`             the camera's rays: depth, instance ids, normals
:mod:`mgbt.sim.shading`             the colour image
:mod:`mgbt.sim.render_fields`       noise and masks the shading and the sensors share --
                                    :func:`depth_jumps`
:mod:`mgbt.sim.sensors.structured`  ``sensor="structured"`` (the default, byte for byte what it
                                    was) -- ``PROJECTOR_BASELINE_M``
:mod:`mgbt.sim.sensors.stereo`      ``sensor="stereo"`` (the camera presets of
                                    :mod:`mgbt.sim.cameras`) -- :class:`StereoModel`,
                                    ``STEREO_BASELINE_M``
==================================  ==============================================================

``sensor="ideal"`` is the exact depth (as ``noise=False``).

Instance ids: -1 table, object k -> k, towel j -> 1000 + j (:data:`TOWEL_ID0`); distractor d -> 2000 + d,
the floor, walls and blocks beyond a finite table from 3000 (:mod:`mgbt.sim.world_records`).

A towel with a cloth mesh (``Towel.mesh``, a simulator's state) is drawn as that mesh
(:func:`mgbt.sim.towel.mesh_surface`) instead of the draped height field, and the objects it
lies over are found by raycasting (:func:`cloth_covers`); rigid objects may have any pose. Its
normals are interpolated from its vertices' (:func:`vertex_normals`), so its coarse triangles
shade smoothly, as a real towel does, instead of as facets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mgbt.sim.appearance import SceneLooks
from mgbt.sim.cameras import SENSORS
from mgbt.sim.raycast import cast_camera_rays
from mgbt.sim.scene_records import Scene
from mgbt.sim.shading import shade
from mgbt.sim.towel import DEFAULT_CELL_M

# Re-exports: callers import the renderer's names from here.
from mgbt.sim.render_fields import depth_jumps  # noqa: F401
from mgbt.sim.scene_meshes import (  # noqa: F401
    COVER_MIN_SAMPLES,
    COVER_SAMPLE_M,
    TOWEL_ID0,
    SceneGeometry,
    build_geometry,
    cloth_covers,
    object_mesh,
    support_function,
    vertex_normals,
)
from mgbt.sim.sensors.stereo import STEREO_BASELINE_M, StereoModel, stereo_depth  # noqa: F401
from mgbt.sim.sensors.structured import PROJECTOR_BASELINE_M, structured_depth  # noqa: F401


@dataclass
class RenderResult:
    """What the camera sees.

    Attributes:
        depth_clean: (H, W) float32 camera z, metres, every pixel valid (no noise).
        depth: (H, W) float32 metres with noise and NaN where there is no reading
            (equals ``depth_clean`` without noise).
        rgb: (H, W, 3) uint8 RGB.
        instance_ids: (H, W) int32 (-1 table, k object, 1000 + j towel, 2000 + d distractor, 3000+ beyond the table).
        normals_planar: (3, H, W) float32 unit surface normals, base frame, facing the
            camera (:attr:`normals_base` as (H, W, 3); :attr:`normals` in the camera frame).
        R_base_camera: (3, 3) camera-to-base rotation.
        geometry: the meshes and towel surfaces.
    """

    depth_clean: np.ndarray
    depth: np.ndarray
    rgb: np.ndarray
    instance_ids: np.ndarray
    normals_planar: np.ndarray
    R_base_camera: np.ndarray
    geometry: SceneGeometry = field(repr=False)

    @property
    def normals_base(self) -> np.ndarray:
        """(H, W, 3) float32 unit normals in the base frame, facing the camera."""
        return np.ascontiguousarray(np.moveaxis(self.normals_planar, 0, -1))

    @property
    def normals(self) -> np.ndarray:
        """(H, W, 3) float32 unit normals in the camera frame, facing the camera."""
        return _rotate(self.normals_base, self.R_base_camera.T)


def _rotate(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``v @ R.T`` for (..., 3) float32 arrays without BLAS (which oversubscribes threads here)."""
    R = np.asarray(R, np.float32)
    out = np.empty(v.shape, np.float32)
    for i in range(3):
        out[..., i] = v[..., 0] * R[i, 0] + v[..., 1] * R[i, 1] + v[..., 2] * R[i, 2]
    return out


def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    noise: bool = True,
    cell: float = DEFAULT_CELL_M,
    sensor: str = "structured",
    looks: SceneLooks | None = None,
) -> RenderResult:
    """Raycast ``scene``; shade colour; add depth noise when ``noise``.

    Args:
        scene: the scene (base frame).
        rng: generator for textures, image noise and depth noise (deterministic per state).
        noise: apply the depth-noise model (False: exact depth whatever ``sensor`` says).
        cell: towel grid spacing.
        sensor: depth-sensor model, one of :data:`SENSORS` (module docstring).
        looks: the scene's looks (:func:`mgbt.sim.appearance.draw_looks`, their base colours
            already in ``scene``: :func:`~mgbt.sim.appearance.apply_looks`); None: plain.
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}; expected one of {', '.join(SENSORS)}")
    cam = scene.camera
    geo = build_geometry(scene, cell)
    hits, sc = cast_camera_rays(scene, geo)
    rgb = shade(scene, geo, hits, sc, rng, looks)
    if noise and sensor == "stereo":
        depth = stereo_depth(hits, scene, sc, rng)
    elif noise and sensor == "structured":
        depth = structured_depth(hits, cam, sc, rng)
    else:
        depth = hits.t.copy()
    return RenderResult(
        depth_clean=hits.t,
        depth=depth,
        rgb=rgb,
        instance_ids=hits.inst,
        normals_planar=hits.N,
        R_base_camera=cam.R_bc.copy(),
        geometry=geo,
    )
