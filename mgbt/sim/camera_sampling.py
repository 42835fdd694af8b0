"""Where a synthetic frame's camera stands (:func:`sample_camera`): the fixed camera of the
``sim`` section, jittered, or a random one drawn from ranges (the ``random`` preset), its tilt
held so that no image corner comes near the horizon. Drawn first from the scene's generator
(:func:`mgbt.sim.scene_sampling.sample_scene`): the order of these draws is the data sets'
contract, so none may move.
"""

from __future__ import annotations

import math

import numpy as np

from .camera_model import Camera, camera_from_pose, corner_depression_deg
from .scene_records import SceneParams

__all__ = ["sample_camera", "OLD_TILT_LIMIT_DEG", "STEEP_MIN_CORNER_DEPRESSION_DEG"]


def sample_camera(rng: np.random.Generator, p: SceneParams) -> Camera:
    """The frame's camera: the fixed one of ``p`` (jittered), or with ``p.resolutions`` /
    ``p.focal_range_px`` a random one (:func:`_sample_random_camera`)."""
    if p.resolutions or p.focal_range_px is not None:
        return _sample_random_camera(rng, p)
    fx = p.focal_px * (1.0 + rng.uniform(-p.focal_jitter, p.focal_jitter))
    fy = fx * (1.0 + rng.uniform(-0.004, 0.004))
    cx = (p.width - 1) / 2.0 + rng.uniform(-4.0, 4.0)
    cy = (p.height - 1) / 2.0 + rng.uniform(-4.0, 4.0)
    # the draws in the order they always were (the arguments of one call, left to right)
    height_m = rng.uniform(*p.camera_height_m)
    tilt = rng.uniform(*p.tilt_deg)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    look_at = rng.uniform(-0.02, 0.02, size=2)

    def make(t: float) -> Camera:
        return camera_from_pose(p.width, p.height, fx, fy, cx, cy, height_m=height_m, tilt_deg=t, azimuth_rad=azimuth, look_at=look_at)

    cam = make(tilt)
    if tilt > OLD_TILT_LIMIT_DEG and corner_depression_deg(cam) < STEEP_MIN_CORNER_DEPRESSION_DEG:
        cam = make(_largest_tilt(make, OLD_TILT_LIMIT_DEG, tilt, STEEP_MIN_CORNER_DEPRESSION_DEG))
    return cam


#: tilts up to this were all the fixed camera ever drew, unguarded (its frames stay as they
#: were); beyond it (``--tilt-max`` up to 50) its image corners are held this far below the
#: horizon -- fx 600 at 50 degrees keeps 16, a wide lens is tilted less (the random camera
#: keeps its own ``SceneParams.min_corner_depression_deg``)
OLD_TILT_LIMIT_DEG = 40.0
STEEP_MIN_CORNER_DEPRESSION_DEG = 12.0


def _largest_tilt(make, lo: float, hi: float, min_depression_deg: float) -> float:
    """The largest tilt in [lo, hi] whose camera ``make(tilt)`` keeps every image corner
    ``min_depression_deg`` below the horizon (bisection, no draws; ``lo`` if none does)."""
    if corner_depression_deg(make(lo)) < min_depression_deg:
        return lo
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if corner_depression_deg(make(mid)) >= min_depression_deg:
            lo = mid
        else:
            hi = mid
    return lo


def _sample_random_camera(rng: np.random.Generator, p: SceneParams) -> Camera:
    """A camera drawn from ranges: resolution from ``p.resolutions`` (or ``p.width`` x
    ``p.height``), fx uniform in ``p.focal_range_px`` (or the jittered ``p.focal_px``), height
    and tilt from their ranges; a tilt that would bring an image corner within
    ``p.min_corner_depression_deg`` of the horizon is drawn again, up to 20 times, then halved
    until it is not (a wide lens tilted far sees the table run out to infinity)."""
    res = p.resolutions or ((p.width, p.height),)
    w, h = res[int(rng.integers(len(res)))]
    if p.focal_range_px is not None:
        fx = float(rng.uniform(*p.focal_range_px))
    else:
        fx = p.focal_px * (1.0 + rng.uniform(-p.focal_jitter, p.focal_jitter))
    fy = fx * (1.0 + rng.uniform(-0.004, 0.004))
    cx = (w - 1) / 2.0 + rng.uniform(-4.0, 4.0)
    cy = (h - 1) / 2.0 + rng.uniform(-4.0, 4.0)
    height_m = float(rng.uniform(*p.camera_height_m))
    azimuth = float(rng.uniform(0.0, 2.0 * math.pi))
    look_at = rng.uniform(-0.02, 0.02, size=2)

    def make(tilt: float) -> Camera:
        return camera_from_pose(w, h, fx, fy, cx, cy, height_m=height_m, tilt_deg=tilt, azimuth_rad=azimuth, look_at=look_at)

    tilt = float(rng.uniform(*p.tilt_deg))
    for _ in range(20):
        if corner_depression_deg(make(tilt)) >= p.min_corner_depression_deg:
            break
        tilt = float(rng.uniform(*p.tilt_deg))
    while tilt > 0.5 and corner_depression_deg(make(tilt)) < p.min_corner_depression_deg:
        tilt *= 0.5
    return make(tilt)
