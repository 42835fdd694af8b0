"""Helpers for the sim tests: quick synthetic frames."""

from __future__ import annotations

import numpy as np

from mgbt.sim.scene import SceneParams, sample_scene
from mgbt.sim.synth import synthesize

#: a quarter-size camera (same field of view as 640x480 at fx 600) for quick tests
SMALL = SceneParams(width=320, height=240, focal_px=300.0)


def render(seed: int, index: int, params: SceneParams = SceneParams(), kind: str | None = None, noise: bool = True):
    rng = np.random.default_rng([seed, index])
    scene = sample_scene(rng, params, kind=kind, seed=(seed, index))
    return synthesize(scene, rng, noise=noise)
