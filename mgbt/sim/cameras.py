"""Camera presets for synthetic scenes: ``mgbt synth --camera NAME``, ``sim.camera``, ``mgbt eval --cameras``.

One table, :data:`CAMERA_PRESETS`: every preset is data (image size, focal length, how high the
camera hangs above the table, how far it tilts, the depth sensor), turned into the
:class:`~mgbt.sim.scene.SceneParams` that :func:`~mgbt.sim.scene.sample_scene` draws from by
:func:`preset_params`. How the camera is then placed is :func:`mgbt.sim.scene.sample_camera`'s:
``height`` is the camera's height above the table (its distance along the optical axis is
``height / cos(tilt)``), the optical axis meets the table within 2 cm of the base origin, the
principal point is the image centre +- 4 px, fy = fx within 0.4 %.

``d415_640`` is the camera every data set, fixture and bench so far was drawn with (640x480,
fx = fy = 600 +- 3 %, 0.6-0.8 m up), tilted 0-35 degrees and seen by the stereo sensor like the
other presets. Its draws are those of the default camera, so with the default's tilt range
and sensor (``--camera d415_640 --tilt-max 25 --sensor structured``) it renders the default's
frames byte for byte (``tests/sim/test_cameras.py``). ``random`` draws a new camera for every
frame: one of the three resolutions, fx 380-950 px, 0.45-1.1 m up, tilted 0-40 degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from mgbt.errors import MgbtError
from mgbt.sim.scene import SceneParams

#: the depth-sensor models of :func:`mgbt.sim.render.render_scene` (``sim.sensor``); the first is the default
SENSORS: tuple[str, ...] = ("structured", "stereo", "ideal")


@dataclass(frozen=True)
class CameraPreset:
    """A camera to draw scenes with.

    Attributes:
        name: what ``--camera`` takes.
        resolutions: ``(width, height)`` pixels; more than one: drawn per frame.
        focal_px: fx ``(lo, hi)``; ``lo == hi``: nominal, jittered by ``focal_jitter``.
        focal_jitter: relative jitter of a nominal fx.
        height_m: camera height above the table ``(min, max)``, metres.
        tilt_deg: tilt from straight down ``(min, max)``, degrees (at most 40).
        sensor: depth-sensor model (:data:`SENSORS`).
        what: one line for tables and ``--help``.
    """

    name: str
    resolutions: tuple[tuple[int, int], ...]
    focal_px: tuple[float, float]
    focal_jitter: float
    height_m: tuple[float, float]
    tilt_deg: tuple[float, float]
    sensor: str
    what: str


_RES = ((640, 480), (848, 480), (1280, 720))

#: Every preset (issue 14's test cameras, and a random one). Why these numbers: d415_640 is the
#: camera the shipped detector was trained with; d435_848 a RealSense D435's 848x480 depth
#: stream (87 degrees wide); hd_1280 an HD stream (71 degrees); wide_640_far a wide lens hung
#: higher, where objects are a third of the default's size in pixels.
CAMERA_PRESETS: dict[str, CameraPreset] = {
    p.name: p
    for p in (
        CameraPreset("d415_640", ((640, 480),), (600.0, 600.0), 0.03, (0.6, 0.8), (0.0, 35.0), "stereo",
                     "640x480, fx 600, 0.6-0.8 m (the default camera)"),
        CameraPreset("d435_848", ((848, 480),), (430.0, 430.0), 0.03, (0.55, 0.8), (0.0, 35.0), "stereo",
                     "848x480, fx 430, 0.55-0.8 m"),
        CameraPreset("hd_1280", ((1280, 720),), (900.0, 900.0), 0.03, (0.6, 0.8), (0.0, 35.0), "stereo",
                     "1280x720, fx 900, 0.6-0.8 m"),
        CameraPreset("wide_640_far", ((640, 480),), (380.0, 380.0), 0.03, (0.95, 1.05), (0.0, 35.0), "stereo",
                     "640x480, fx 380, 1.0 m"),
        CameraPreset("random", _RES, (380.0, 950.0), 0.0, (0.45, 1.1), (0.0, 40.0), "stereo",
                     "per frame: 640x480 | 848x480 | 1280x720, fx 380-950, 0.45-1.1 m, tilt 0-40"),
    )
}


def camera_preset(name: str, option: str = "--camera") -> CameraPreset:
    """The preset called ``name``; an unknown name is one line (:class:`MgbtError`, exit 2)."""
    p = CAMERA_PRESETS.get(str(name).strip())
    if p is None:
        raise MgbtError(f"{option}: unknown camera preset {name!r}; expected one of {', '.join(CAMERA_PRESETS)}")
    return p


def parse_cameras(spec: str, option: str = "--cameras") -> tuple[CameraPreset, ...]:
    """``all`` or a comma-separated list of preset names -> presets, in the order given."""
    s = str(spec).strip()
    if s in ("", "all"):
        return tuple(CAMERA_PRESETS.values())
    out = tuple(camera_preset(n, option) for n in s.split(",") if n.strip())
    if not out:
        raise MgbtError(f"{option}: give preset names or 'all'")
    return out


def check_sensor(name: str, option: str = "--sensor") -> str:
    """``name`` when it is a sensor model; else one line."""
    if name not in SENSORS:
        raise MgbtError(f"{option}: unknown sensor {name!r}; expected one of {', '.join(SENSORS)}")
    return name


def preset_params(
    preset: CameraPreset | str,
    base: SceneParams | None = None,
    tilt_max: float | None = None,
    scale: float = 1.0,
) -> SceneParams:
    """The :class:`SceneParams` of a preset (scene kinds, hard cases and object counts from ``base``).

    Args:
        preset: a preset or its name.
        base: what else to draw from (default :class:`SceneParams`).
        tilt_max: cap the tilt range at this (``--tilt-max``).
        scale: multiply resolution and focal length (same field of view: 0.25 makes tests
            quick); 1 is the preset itself.
    """
    p = camera_preset(preset) if isinstance(preset, str) else preset
    b = base or SceneParams()
    res = tuple((max(16, int(round(w * scale))), max(16, int(round(h * scale)))) for w, h in p.resolutions)
    f_lo, f_hi = p.focal_px[0] * scale, p.focal_px[1] * scale
    tilt = (float(p.tilt_deg[0]), float(p.tilt_deg[1]))
    if tilt_max is not None:
        tilt = (min(tilt[0], float(tilt_max)), float(tilt_max))
    return replace(
        b,
        width=res[0][0],
        height=res[0][1],
        focal_px=f_lo,
        focal_jitter=p.focal_jitter,
        camera_height_m=p.height_m,
        tilt_deg=tilt,
        # a fixed preset draws its camera exactly as the default camera does (no extra draws)
        resolutions=res if len(res) > 1 else (),
        focal_range_px=(f_lo, f_hi) if f_hi > f_lo else None,
    )
