"""MuJoCo as a second renderer of a settled world: the same geometry as the project's renderer."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from mgbt.config import load_config  # noqa: E402
from mgbt.bench.cameras import camera_synth_options  # noqa: E402
from mgbt.sim.dataset import draw_scene, frame_rng, settled_state  # noqa: E402
from mgbt.sim.physics.episode import render_state  # noqa: E402
from mgbt.sim.physics.render import mujoco_K, mujoco_renderer_available, render_mujoco, shift_rboxes  # noqa: E402


def test_shift_rboxes_moves_centres_to_the_other_principal_point():
    K = np.array([[600.0, 0, 323.0], [0, 602.0, 237.5], [0, 0, 1]])
    K2 = mujoco_K(K, 640, 480)
    assert K2[0, 0] == K2[1, 1] == 602.0 and K2[0, 2] == 319.5 and K2[1, 2] == 239.5
    b = np.array([[323.0, 237.5, 40.0, 20.0, 30.0], [423.0, 137.5, 40.0, 20.0, -10.0]])
    out = shift_rboxes(b, K, K2)
    # the principal point maps to the principal point; a point 100 px right in K is 100 * fx2/fx right in K2
    assert np.allclose(out[0, :2], [319.5, 239.5])
    assert np.allclose(out[1, :2], [319.5 + 100 * 602 / 600, 239.5 - 100.0])
    assert np.allclose(out[:, 4], b[:, 4]) and np.all(out[:, 2:4] > b[:, 2:4])


@pytest.mark.skipif(not mujoco_renderer_available(), reason="no offscreen GL context for MuJoCo here")
def test_mujoco_draws_the_settled_world_where_the_project_renderer_does():
    cfg = load_config(None, [])
    opts = camera_synth_options(cfg, "d415_640", 777, scale=0.5, sensor="ideal")
    scene, _ = draw_scene(0, opts)  # a towel over objects, rigid ones beside it
    state = settled_state(scene, 0, opts)
    sf = render_state(state, scene, frame_rng(777, 10_000_000), cfg, noise=False, sensor="ideal")
    H, W = sf.render.depth.shape
    rgb, depth, K = render_mujoco(state, sf.K, sf.T_base_camera, W, H, scene.table_color)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8 and depth.shape == (H, W)
    assert np.allclose(K, mujoco_K(sf.K, W, H))
    # our depth, sampled where MuJoCo's pixel centres fall: the same surfaces to a fraction of a mm
    v, u = np.mgrid[0:H, 0:W]
    us = np.clip(np.round(sf.K[0, 2] + (u - K[0, 2]) * sf.K[0, 0] / K[0, 0]).astype(int), 0, W - 1)
    vs = np.clip(np.round(sf.K[1, 2] + (v - K[1, 2]) * sf.K[1, 1] / K[1, 1]).astype(int), 0, H - 1)
    d0 = sf.render.depth[vs, us]
    ok = (d0 > 0) & (depth > 0)
    assert ok.mean() > 0.95
    assert np.median(np.abs(d0[ok] - depth[ok])) < 1e-3
    # and it is another look: not the project's pixels
    assert np.abs(rgb.astype(int) - sf.render.rgb[vs, us].astype(int)).mean() > 5
