"""Procedural albedo and light of the looks of :mod:`mgbt.sim.appearance`: pure functions of
surface coordinates (metres) and a look, no files. Each look's pixel noise comes from its own
``noise_seed`` (cut from the shared noise bank, :func:`mgbt.sim.render_fields.normal_field`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mgbt.sim.appearance import LightLook, ObjectLook, TableLook, TowelLook
from mgbt.sim.render_fields import lowfreq_noise, normal_field

__all__ = ["table_albedo", "object_albedo", "towel_albedo", "light_tint", "light_falloff", "crease_shade"]

f32 = np.float32


def _noise(seed: int, shape: tuple[int, ...], k: int = 0) -> np.ndarray:
    return normal_field(np.random.default_rng([seed, k]), shape)


def _lerp(a, b, t: np.ndarray) -> list[np.ndarray]:
    """Per channel ``a + (b - a) t`` for colours ``a``, ``b`` and weights ``t`` (any shape)."""
    return [f32(a[c]) + f32(b[c] - a[c]) * t for c in range(3)]


def _table1d(seed: int, n: int, k: int) -> np.ndarray:
    return np.random.default_rng([seed, 100 + k]).random(n).astype(f32)


def table_albedo(look: TableLook, X: np.ndarray, Y: np.ndarray, m_per_px: float) -> list[np.ndarray]:
    """The table's albedo planes R, G, B, each (H, W) float32, at table-plane points ``X``, ``Y``
    ((H, W) base-frame metres; ``m_per_px`` the table's size of a pixel, for noise scales)."""
    H, W = X.shape
    ca, sa = f32(math.cos(look.angle)), f32(math.sin(look.angle))
    u = X * ca + Y * sa  # along the grain / mat
    v = -X * sa + Y * ca  # across it
    fine = _noise(look.noise_seed, (H, W), 0)
    lrng = np.random.default_rng([look.noise_seed, 1])
    if look.kind == "wood":
        rel = (v - f32(look.offset[0])) / f32(look.plank_m)
        plank = np.floor(rel).astype(np.int64)
        per = _table1d(look.noise_seed, 64, 0)
        tint = 0.88 + 0.24 * per[plank % 64]  # boards differ in tone
        warp = 3.0 * lowfreq_noise(lrng, (H, W), 5)
        phase = 6.3 * _table1d(look.noise_seed, 64, 1)[plank % 64]
        rings = 0.5 + 0.5 * np.sin(v * f32(2 * math.pi / look.scale_m) + warp + phase + 0.8 * np.sin(u * f32(9.0)))
        rings = rings * rings * rings  # narrow dark late wood
        # thin streaks along the grain: 1D noise across it at 0.6 mm
        streak_tab = _table1d(look.noise_seed, 4096, 2)
        streak = streak_tab[(np.floor(v / f32(0.0006)).astype(np.int64) + plank * 977) % 4096]
        t = np.clip(0.65 * rings + 0.35 * streak, 0, 1)
        A = _lerp(look.color, look.color2, t)
        seam = (rel - plank) < f32(0.0015 / look.plank_m)
        g = tint * (1 + f32(0.03) * fine)
        return [np.where(seam, a * f32(0.55), a) * g for a in A]
    if look.kind == "mat":
        du, dv = u - f32(look.offset[0]), v - f32(look.offset[1])
        hu, hv = f32(look.plank_m), f32(0.7 * look.plank_m)
        inside = (np.abs(du) < hu) & (np.abs(dv) < hv)
        edge = np.minimum(hu - np.abs(du), hv - np.abs(dv))
        border = inside & (edge < f32(look.scale_m))
        g = 1 + f32(0.02) * fine
        base = [np.full((H, W), f32(c)) for c in look.color]
        out = []
        for c in range(3):
            p = np.where(inside, f32(look.color2[c]), base[c])
            p = np.where(border, f32(min(look.color2[c] * 1.35 + 0.1, 1.0)), p)
            out.append(p * g)
        if look.noise_seed % 2:  # a cutting mat's grid, 1 cm
            grid = inside & ~border & ((np.abs(du % f32(0.01)) < f32(0.0006)) | (np.abs(dv % f32(0.01)) < f32(0.0006)))
            out = [np.where(grid, p * f32(1.25) + f32(0.05), p) for p in out]
        return out
    cells = int(np.clip(H * m_per_px / max(look.scale_m, 1e-3), 3, 60))
    blotch = lowfreq_noise(lrng, (H, W), cells)
    if look.kind == "carpet":
        g = 1 + f32(0.14) * fine + f32(0.12) * blotch
        fleck = np.clip(_noise(look.noise_seed, (H, W), 1) - 1.6, 0, 1)
        return [(f32(look.color[c]) + f32(look.color2[c] - look.color[c]) * fleck) * g for c in range(3)]
    g = 1 + f32(0.015) * fine + f32(0.015) * blotch  # white / grey laminate
    return [f32(c) * g for c in look.color]


def _text_ink(a_m: np.ndarray, b_m: np.ndarray, seed: int, rows: int) -> np.ndarray:
    """Text-like ink: rows (pitch 6-12 mm, across ``b_m``) of dashes 2-9 mm long along ``a_m``."""
    pitch = 0.006 + 0.001 * (rows % 7)
    r = np.floor(b_m / pitch)
    frac = b_m / pitch - r
    cell = np.floor(a_m / 0.003).astype(np.int64) + r.astype(np.int64) * 131
    dash = _table1d(seed, 997, 3)[cell % 997] > 0.42
    return dash & (frac > 0.3) & (frac < 0.72)


def _logo(look: ObjectLook, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The logo's pixels: ``x``, ``w`` face coordinates in [-0.5, 0.5]."""
    dx, dw = x - f32(look.logo_at[0]), w - f32(look.logo_at[1])
    r = np.sqrt(dx * dx + dw * dw)
    R = f32(look.logo_r)
    if look.logo == "disc":
        return r < R
    if look.logo == "ring":
        return (r < R) & (r > 0.6 * R)
    if look.logo == "triangle":
        return (dw > -0.5 * R) & (dw < R - 1.7 * np.abs(dx))
    return np.zeros(x.shape, bool)


def object_albedo(look: ObjectLook, shape: str, size, local: np.ndarray) -> np.ndarray:
    """(n, 3) float32 albedo of an object's surface points ``local`` ((3, n) metres in its own
    axes: length, width, height; ``size`` its full extents)."""
    L, Wd = f32(size[0]), f32(size[1])
    x = local[0] / L  # along the length, [-0.5, 0.5]
    if shape == "cylinder":  # around the axis: the wrap
        w = np.arctan2(local[2], local[1]) / f32(2 * math.pi)
        w_m = w * f32(math.pi) * Wd
    else:  # the other long coordinate of each face
        Hh = f32(size[2]) if len(size) > 2 else Wd
        on_top = np.abs(local[2]) / Hh > np.abs(local[1]) / Wd
        w = np.where(on_top, local[1] / Wd, local[2] / Hh)
        w_m = np.where(on_top, local[1], local[2])
    n = x.shape[0]
    col = np.empty((n, 3), f32)
    col[:] = look.color
    b0, b1 = look.band
    inband = (x > b0) & (x < b1)
    if look.layout == "label":
        col[inband] = look.color2
    elif look.layout == "blocks":
        col[inband & (w > 0)] = look.color2
        col[~inband & (w < 0)] = [0.5 * (a + b) for a, b in zip(look.color, look.ink)]
    elif look.layout == "stripes":
        k = np.floor((x + 0.5) * 2 * look.stripes).astype(np.int64)
        col[k % 2 == 1] = look.color2
    text_zone = (inband if look.layout in ("label", "blocks") else np.abs(x) < 0.4) & (np.abs(w) < 0.3)
    ink = text_zone & _text_ink(local[0], w_m, look.noise_seed, look.stripes)
    ink |= _logo(look, x - f32(0.5 * (b0 + b1)) * (look.layout == "label"), w)
    col[ink] = look.ink
    return col


def towel_albedo(look: TowelLook, lx: np.ndarray, ly: np.ndarray, edge_m: np.ndarray) -> np.ndarray:
    """(n, 3) float32 albedo of towel points: ``lx``, ``ly`` (n,) metres along the towel's
    length and width from its middle, ``edge_m`` (n,) metres to its visible edge."""
    n = lx.shape[0]
    col = np.empty((n, 3), f32)
    col[:] = look.color
    P = f32(look.period_m)
    if look.weave == "stripes":
        c = lx if look.across else ly
        col[(c / P) % 1.0 < look.duty] = look.color2
    elif look.weave == "checks":
        sx = (lx / P) % 1.0 < look.duty
        sy = (ly / P) % 1.0 < look.duty
        col[sx ^ sy] = [0.5 * (a + b) for a, b in zip(look.color, look.color2)]
        col[sx & sy] = look.color2
    if look.hem_m > 0:
        hem = edge_m < look.hem_m
        col[hem] = look.color2 if look.weave == "terry" else look.color
        col[np.abs(edge_m - look.hem_m) < 0.0015] *= 0.8  # the stitch line
    # terry: loops of yarn, fine noise per pixel and a little coarser
    g = 1 + f32(look.grain) * _noise(look.noise_seed, (n,), 0)
    return col * g[:, None]


def light_tint(kelvin: float, strength: float = 0.35) -> np.ndarray:
    """(3,) float32 channel gains of light at ``kelvin`` that a camera's white balance left
    (``strength`` of the full blackbody colour; 1 at 6500 K), green 1 (Tanner Helland's fit)."""

    def rgb(k: float) -> np.ndarray:
        t = k / 100.0
        r = 255.0 if t <= 66 else 329.7 * (t - 60) ** -0.1332
        g = 99.47 * math.log(t) - 161.12 if t <= 66 else 288.12 * (t - 60) ** -0.0755
        b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.52 * math.log(t - 10) - 305.04)
        return np.clip(np.array([r, g, b]), 1.0, 255.0)

    ratio = (rgb(kelvin) / rgb(6500.0)) ** strength
    return (ratio / ratio[1]).astype(f32)


def light_falloff(look: LightLook, H: int, W: int) -> np.ndarray:
    """(H, W) float32 light gain across the image: a tilt toward one side and a centre bulge."""
    amount, angle, curv = look.falloff
    xx, yy = np.meshgrid(np.linspace(-1, 1, W, dtype=f32), np.linspace(-1, 1, H, dtype=f32))
    ramp = xx * f32(math.cos(angle)) + yy * f32(math.sin(angle))
    return (1 + f32(amount) * ramp - f32(curv) * (xx * xx + yy * yy)).astype(f32)


def crease_shade(depth: np.ndarray, m_per_px: float) -> np.ndarray:
    """(H, W) float32 light gain from the cavities of a depth map ((H, W) metres): the bottoms
    of creases and folds (farther than what is around them) darker, crests a little brighter;
    the light a real cloth's creases lose to its own folds, which Lambert shading lacks."""
    sigma = max(0.006 / max(m_per_px, 1e-5), 1.0)  # about 6 mm of cloth around each point
    cav = depth - cv2.GaussianBlur(depth, (0, 0), sigma)
    return np.clip(1.0 - cav / f32(0.004) * f32(0.25), 0.7, 1.1).astype(f32)
