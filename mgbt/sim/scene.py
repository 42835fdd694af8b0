"""Scene descriptions for synthetic mixed tables: pure data, sampled from a seeded Generator.

A :class:`Scene` says what lies on the table and where the camera is; nothing here renders.
Everything is built in the **base (table) frame**: z up, the table top at z = 0, metres.

This module gathers the public names of three modules, one job each:

==================================  ==================================================================
:mod:`mgbt.sim.camera_model`        the pinhole camera and its pose -- :class:`Camera`,
                                    :func:`camera_from_pose`, :func:`corner_depression_deg`
:mod:`mgbt.sim.scene_records`       the scene as data -- :class:`Scene`, :class:`RigidObject`,
                                    :class:`Towel`, :class:`Wrinkle`, :class:`SceneParams`,
                                    :func:`make_object`, :func:`towel_from_mesh`, :func:`rot_z`,
                                    ``KINDS``, ``DEFAULT_KIND_WEIGHTS``, ``RIGID_SHAPES``,
                                    ``COVERED_CLASS``
:mod:`mgbt.sim.camera_sampling`     where the frame's camera stands -- :func:`sample_camera`
:mod:`mgbt.sim.scene_sampling`      drawing a scene (the kinds, the hard case) --
                                    :func:`sample_scene`, :func:`sample_size`,
                                    :func:`sample_wrinkles`, :func:`make_towel`,
                                    :func:`polygon_gap`, ``WHITE``
==================================  ==================================================================
"""

from __future__ import annotations

# Re-exports: callers import the scene's names from here.
from .camera_model import Camera, camera_from_pose, corner_depression_deg  # noqa: F401
from .scene_records import (  # noqa: F401
    COVERED_CLASS,
    DEFAULT_KIND_WEIGHTS,
    KINDS,
    RIGID_SHAPES,
    RigidObject,
    Scene,
    SceneParams,
    Towel,
    Wrinkle,
    make_object,
    rot_z,
    towel_from_mesh,
)
from .camera_sampling import sample_camera  # noqa: F401
from .scene_sampling import WHITE, make_towel, polygon_gap, sample_scene, sample_size, sample_wrinkles  # noqa: F401
