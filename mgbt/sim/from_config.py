"""The simulator's camera and scene parameters as a config's ``sim`` section sets them.

Shared by what draws scenes from a config: ``mgbt synth`` (:mod:`mgbt.app.synth`) and the
per-camera scores of ``mgbt eval --cameras`` (:mod:`mgbt.bench.cameras`). It lives in the
simulator, below both, so that neither imports the other.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mgbt.sim.scene import SceneParams

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["scene_params", "sensor_of"]


def scene_params(cfg: "Config", tilt_max: float | None = None, camera: str | None = None) -> SceneParams:
    """:class:`SceneParams` from the config's ``sim`` section.

    ``camera`` (``--camera``; else ``sim.camera``) names a preset of :mod:`mgbt.sim.cameras`,
    which then replaces the camera keys (image size, focal length, height, tilt).
    """
    s = cfg.sim
    tilt = (float(s.tilt_deg[0]), float(s.tilt_deg[1]))
    if tilt_max is not None:
        tilt = (min(tilt[0], float(tilt_max)), float(tilt_max))
    base = SceneParams(
        width=int(s.image_width),
        height=int(s.image_height),
        focal_px=float(s.focal_px),
        focal_jitter=float(s.focal_jitter),
        camera_height_m=(float(s.camera_height_m[0]), float(s.camera_height_m[1])),
        tilt_deg=tilt,
        kind_weights=tuple((k, float(w)) for k, w in s.kind_weights.items()),
        hard_case_fraction=float(s.hard_case_fraction),
        towel_size_m=(float(s.towel_size_m[0]), float(s.towel_size_m[1])),
        towel_aspect=(float(s.towel_aspect[0]), float(s.towel_aspect[1])),
    )
    name = camera if camera is not None else s.camera
    if name is None:
        return base
    from mgbt.sim.cameras import preset_params

    return preset_params(name, base, tilt_max)


def sensor_of(cfg: "Config", camera: str | None = None, sensor: str | None = None) -> str:
    """The depth-sensor model: ``sensor`` (``--sensor``), else ``sim.sensor``, else the
    camera's own (a preset's, ``structured`` for the ``sim.*`` camera)."""
    from mgbt.sim.cameras import camera_preset, check_sensor

    if sensor is not None:
        return check_sensor(sensor)
    if cfg.sim.sensor is not None:
        return check_sensor(cfg.sim.sensor, "sim.sensor")
    name = camera if camera is not None else cfg.sim.camera
    return camera_preset(name).sensor if name is not None else "structured"
