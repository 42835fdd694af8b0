"""A second renderer: MuJoCo's OpenGL view of a :class:`~mgbt.sim.physics.world.WorldState`.

The project's frames all come from its own ray-cast renderer (:mod:`mgbt.sim.render`); a
detector trained on them may have learned that renderer's look. This draws the same settled
world — the same table, objects and cloth meshes, seen from the same camera — with MuJoCo's
rasteriser instead: its own shading, lights and no texture, and exact (noise-free) depth. With
the ground-truth boxes of the project's render of the same state (shifted to MuJoCo's principal
point), it measures what another renderer costs the detector
(``benchmarks/other_renderer.py``).

MuJoCo renders headless through EGL (``MUJOCO_GL=egl``, set here unless already set; mesa's
``libegl1`` provides it); where no GL context can be made, :func:`mujoco_renderer_available` is
False and :func:`render_mujoco` raises :class:`~mgbt.errors.MgbtError` with one line.

Camera conventions: the scene's camera is OpenCV's (x right, y down, looking along +z); MuJoCo's
looks along -z with y up, so its axes are the scene camera's x and -y. MuJoCo's pinhole is square
(fx = fy, from ``fovy``) with the principal point at the image centre, ``((W - 1) / 2, (H - 1) / 2)``
in pixel-centre coordinates: the frame it returns carries that K.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from mgbt.errors import MgbtError

from .world import WorldState, _f, geom_shape

__all__ = ["mujoco_renderer_available", "render_mujoco", "mujoco_K", "shift_rboxes"]


def _gl() -> Any:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


def mujoco_K(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(3, 3) the intrinsics MuJoCo renders with for a camera of intrinsics ``K``: fy kept, fx = fy,
    the principal point at the image centre."""
    fy = float(K[1, 1])
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def shift_rboxes(rboxes: np.ndarray, K_from: np.ndarray, K_to: np.ndarray) -> np.ndarray:
    """(N, 5) rotated boxes ``(cx, cy, length, width, theta)`` of an image with ``K_from`` moved
    to the same camera with ``K_to`` (same pose): centres re-projected, sizes scaled by
    fx ratio along x and fy along y (at most 0.4 % apart for the synthetic cameras: kept as the
    mean), angles kept."""
    b = np.array(rboxes, np.float64, copy=True).reshape(-1, 5)
    sx, sy = K_to[0, 0] / K_from[0, 0], K_to[1, 1] / K_from[1, 1]
    b[:, 0] = K_to[0, 2] + (b[:, 0] - K_from[0, 2]) * sx
    b[:, 1] = K_to[1, 2] + (b[:, 1] - K_from[1, 2]) * sy
    b[:, 2:4] *= 0.5 * (sx + sy)
    return b


def _mjcf(state: WorldState, K: np.ndarray, T_base_camera: np.ndarray, width: int, height: int, table_rgb) -> str:
    R = np.asarray(T_base_camera, float)[:3, :3]
    t = np.asarray(T_base_camera, float)[:3, 3]
    fovy = math.degrees(2.0 * math.atan(0.5 * height / float(K[1, 1])))
    x_axis, y_axis = R[:, 0], -R[:, 1]  # MuJoCo's camera: x right, y up, looking along -z
    tr, tg, tb = (float(c) for c in table_rgb)
    parts = [
        "<mujoco model='mgbt_view'>",
        f"<visual><global offwidth='{int(width)}' offheight='{int(height)}'/>"
        "<headlight ambient='0.3 0.3 0.3' diffuse='0.25 0.25 0.25' specular='0.05 0.05 0.05'/>"
        "<quality shadowsize='2048'/></visual>",
        "<worldbody>",
        "<light pos='0.3 -0.4 2.0' dir='-0.15 0.2 -1' diffuse='0.35 0.35 0.35' specular='0.1 0.1 0.1' castshadow='true'/>",
        f"<geom name='table' type='plane' size='3 3 0.1' rgba='{tr:.4g} {tg:.4g} {tb:.4g} 1'/>",
        f"<camera name='cam' pos='{_f(t)}' xyaxes='{_f(x_axis)} {_f(y_axis)}' fovy='{fovy:.9g}'/>",
    ]
    for o in state.objects:
        r, g, b = (float(c) for c in o.color)
        parts.append(f"<body pos='{_f(o.pos)}' quat='{_f(o.quat)}'><geom {geom_shape(o)} rgba='{r:.4g} {g:.4g} {b:.4g} 1'/></body>")
    for c in state.towels:
        r, g, b = (float(x) for x in c.color)
        parts.append(
            f"<flexcomp name='towel{c.id}' type='direct' dim='2' radius='{c.radius:.6g}' rgba='{r:.4g} {g:.4g} {b:.4g} 1' "
            f"point='{_f(c.vertices)}' element='{' '.join(str(int(i)) for i in c.triangles.reshape(-1))}'>"
            "<contact contype='0' conaffinity='0'/></flexcomp>"
        )
    parts += ["</worldbody>", "</mujoco>"]
    return "\n".join(parts)


def mujoco_renderer_available() -> bool:
    """Whether MuJoCo can make an offscreen GL context here (EGL, or what ``MUJOCO_GL`` says)."""
    try:
        mujoco = _gl()
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom type='plane' size='1 1 .1'/></worldbody></mujoco>")
        r = mujoco.Renderer(m, 8, 8)
        r.close()
        return True
    except Exception:  # no GL library, no display, no driver: all mean "not here"
        return False


def render_mujoco(
    state: WorldState,
    K: np.ndarray,
    T_base_camera: np.ndarray,
    width: int,
    height: int,
    table_rgb=(0.55, 0.42, 0.30),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's view of ``state`` from the camera ``K`` (3, 3) at ``T_base_camera`` (4, 4).

    Returns:
        ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres along the optical axis (0 where
        nothing was hit), and the (3, 3) K it was rendered with (:func:`mujoco_K`).
    """
    mujoco = _gl()
    try:
        model = mujoco.MjModel.from_xml_string(_mjcf(state, K, T_base_camera, width, height, table_rgb))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        r = mujoco.Renderer(model, int(height), int(width))
    except Exception as exc:  # noqa: BLE001 - GL or model errors become one line
        raise MgbtError(f"MuJoCo renderer: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    try:
        r.update_scene(data, camera="cam")
        rgb = np.ascontiguousarray(r.render(), dtype=np.uint8)
        r.enable_depth_rendering()
        r.update_scene(data, camera="cam")
        depth = np.asarray(r.render(), np.float32).copy()
    finally:
        r.close()
    far = float(model.stat.extent) * float(model.vis.map.zfar)
    depth[~np.isfinite(depth) | (depth >= 0.999 * far)] = 0.0
    return rgb, depth, mujoco_K(K, width, height)
