"""Scene appearance (``mgbt synth --appearance``): what the objects, towels, table and light of
a frame look like beyond what the scene sampler draws -- printed labels, towel weaves and hems,
table surfaces, varying light. Colour only: the geometry, labels and depth noise stay as they
are (the ``stereo`` sensor reads a surface's colour, so dark looks lose its readings there).

The looks of frame ``(seed, index)`` are drawn from their own generators,
``default_rng([seed, index, LOOK_STREAM, part])``, one per part, never from the frame's: a
frame drawn without them is byte for byte what it was, and turning one part on leaves the
others' draws where they were. :func:`draw_looks` draws them (pure data, :class:`SceneLooks`),
:func:`apply_looks` puts their base colours and light into the scene (so that the scene JSON
and the sensors see them), :mod:`mgbt.sim.textures` turns them into pixels.

Parts (``--appearance real`` is all of them; ``plain``, the default, none):

* ``objects``: random colours; printed labels (a wrap or a panel), colour blocks, stripes,
  text-like rows of dashes, logos (discs, rings, triangles); gloss from matte card to glossy film;
* ``towels``: terry (fine grain), stripes, checks; dark and light colours; a hem along the
  cloth's visible edge; creases darkened (cavity shading of the wrinkles and folds);
* ``tables``: planked wood grain, mats (a rectangle of another colour with a border), white,
  grey, carpet-like noise;
* ``light``: direction, intensity, colour temperature, ambient share, soft shadow edges, an
  uneven falloff across the image.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from mgbt.sim.scene_records import Scene

__all__ = [
    "LOOK_STREAM",
    "APPEARANCE_PARTS",
    "Appearance",
    "parse_appearance",
    "look_rng",
    "TableLook",
    "ObjectLook",
    "TowelLook",
    "LightLook",
    "SceneLooks",
    "draw_looks",
    "apply_looks",
    "looks_json",
]

#: the generator stream of the looks: ``default_rng([seed, index, LOOK_STREAM, part])``
#: (streams 1, 2, 3 are a frame's split, settling and repeated captures)
LOOK_STREAM = 35
APPEARANCE_PARTS = ("objects", "towels", "tables", "light")
_PART_ID = {p: i for i, p in enumerate(APPEARANCE_PARTS)}


@dataclass(frozen=True)
class Appearance:
    """Which parts of a scene get the new looks (module docstring); all off: the plain scenes."""

    objects: bool = False
    towels: bool = False
    tables: bool = False
    light: bool = False

    @property
    def on(self) -> bool:
        return self.objects or self.towels or self.tables or self.light

    @property
    def parts(self) -> list[str]:
        """The parts that are on, in :data:`APPEARANCE_PARTS` order (what data.yaml records)."""
        return [p for p in APPEARANCE_PARTS if getattr(self, p)]


def parse_appearance(text: str | None) -> Appearance:
    """``--appearance``: ``plain`` (or None), ``real`` (every part), or parts joined by commas."""
    if text is None or text.strip() in ("", "plain"):
        return Appearance()
    if text.strip() == "real":
        return Appearance(True, True, True, True)
    parts = [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in parts if p not in APPEARANCE_PARTS]
    if bad:
        raise ValueError(f"--appearance: unknown part {bad[0]!r}; expected plain, real or some of {', '.join(APPEARANCE_PARTS)}")
    return Appearance(**{p: True for p in parts})


def look_rng(seed: Sequence[int], part: str) -> np.random.Generator:
    """The generator of ``part``'s looks for the scene drawn from ``seed`` (``[seed, index]``)."""
    return np.random.default_rng([int(s) for s in seed] + [LOOK_STREAM, _PART_ID[part]])


# ----------------------------------------------------------------------------- the looks as data

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class TableLook:
    """A table top. ``kind``: wood | mat | white | grey | carpet."""

    kind: str
    color: RGB
    color2: RGB  # wood: the late-wood (dark grain) colour; mat: the mat; carpet: the fleck colour
    angle: float  # grain / plank / mat direction, radians in the table plane
    scale_m: float  # wood: grain period; carpet: blotch size; mat: border width
    plank_m: float  # wood: plank width; mat: (half) length of the mat
    offset: tuple[float, float]  # mat centre (base xy) / plank phase
    noise_seed: int


@dataclass(frozen=True)
class ObjectLook:
    """A rigid object's print. ``layout``: label | blocks | stripes | text."""

    layout: str
    color: RGB
    color2: RGB
    ink: RGB  # text rows and logo
    band: tuple[float, float]  # label / block extent along the length, fractions in [-0.5, 0.5]
    logo: str  # disc | ring | triangle | none
    logo_at: tuple[float, float]  # logo centre, face coordinates in [-0.5, 0.5]
    logo_r: float  # logo radius, fraction of the face
    stripes: int  # stripe count (stripes layout) / text rows (others)
    gloss: float  # specular strength, 0 (matte card) .. 0.6 (glossy film)
    noise_seed: int


@dataclass(frozen=True)
class TowelLook:
    """A towel's weave. ``weave``: terry | stripes | checks."""

    weave: str
    color: RGB
    color2: RGB  # stripes / checks / hem colour
    period_m: float  # stripe / check period
    duty: float  # share of a period in color2
    across: bool  # stripes across the length (else along it)
    hem_m: float  # hem width along the visible edge (0: none)
    grain: float  # terry grain contrast
    noise_seed: int


@dataclass(frozen=True)
class LightLook:
    """The light of a frame."""

    direction: tuple[float, float, float]  # unit vector toward the light, base frame
    intensity: float  # multiplies the exposure
    kelvin: float  # colour temperature
    ambient: float  # share of the light that is ambient (the plain scenes: 0.38)
    shadow: float  # light left in a cast shadow, share of the direct light (plain: 0.2)
    softness_px: float  # blur of the shadow's edge (penumbra), pixels at full size
    falloff: tuple[float, float, float]  # light gradient across the image: (amount, angle, curvature)


@dataclass(frozen=True)
class SceneLooks:
    """Every look of a scene; a part that is off is None (objects / towels: empty)."""

    appearance: Appearance
    table: TableLook | None = None
    objects: tuple[ObjectLook, ...] = ()
    towels: tuple[TowelLook, ...] = ()
    light: LightLook | None = None


# ----------------------------------------------------------------------------- drawing them


def _hsv(rng: np.random.Generator, s: tuple[float, float], v: tuple[float, float]) -> RGB:
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(*s), rng.uniform(*v))
    return (float(r), float(g), float(b))


def _grey(level: float, rng: np.random.Generator, tint: float = 0.02) -> RGB:
    return tuple(float(np.clip(level + rng.uniform(-tint, tint), 0, 1)) for _ in range(3))  # type: ignore[return-value]


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


def _table_look(rng: np.random.Generator, hard: bool) -> TableLook:
    kind = "white" if hard else str(rng.choice(["wood", "mat", "white", "grey", "carpet"], p=[0.34, 0.16, 0.18, 0.16, 0.16]))
    angle = float(rng.uniform(0, math.pi))
    if kind == "wood":  # light oak to dark walnut; late wood darker and redder
        light = rng.uniform(0.35, 0.75)
        color = (light, light * rng.uniform(0.68, 0.78), light * rng.uniform(0.45, 0.58))
        k = rng.uniform(0.62, 0.82)
        color2 = (color[0] * k, color[1] * k * 0.95, color[2] * k * 0.9)
        scale, plank = rng.uniform(0.004, 0.012), rng.uniform(0.08, 0.2)
    elif kind == "mat":  # a placemat or cutting mat on a plainer table
        color = _grey(rng.uniform(0.55, 0.9), rng)
        color2 = _hsv(rng, (0.2, 0.8), (0.15, 0.6))
        scale, plank = rng.uniform(0.005, 0.02), rng.uniform(0.15, 0.3)
    elif kind == "white":
        color, color2 = _grey(rng.uniform(0.82, 0.95), rng, 0.015), _grey(0.8, rng)
        scale, plank = rng.uniform(0.02, 0.08), 0.0
    elif kind == "grey":
        color, color2 = _grey(rng.uniform(0.3, 0.65), rng), _grey(0.4, rng)
        scale, plank = rng.uniform(0.02, 0.08), 0.0
    else:  # carpet: a felt or carpet tile, coloured with a fleck
        color = _hsv(rng, (0.05, 0.5), (0.2, 0.6))
        color2 = _hsv(rng, (0.0, 0.4), (0.3, 0.8))
        scale, plank = rng.uniform(0.01, 0.04), 0.0
    offset = (float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)))
    return TableLook(kind, color, color2, angle, float(scale), float(plank), offset, _seed(rng))


_LIGHT_INKS: tuple[RGB, ...] = ((0.96, 0.96, 0.94), (0.95, 0.85, 0.2))
_DARK_INKS: tuple[RGB, ...] = ((0.06, 0.06, 0.08), (0.1, 0.12, 0.35), (0.45, 0.05, 0.05))


def _object_look(rng: np.random.Generator, base: RGB, base2: RGB, hard: bool) -> ObjectLook:
    layout = str(rng.choice(["label", "blocks", "stripes", "text"], p=[0.4, 0.25, 0.15, 0.2]))
    keep = hard or rng.random() < 0.35  # the sampler's own colours stay for some (and white hard cases)
    color = base if keep else _hsv(rng, (0.3, 1.0), (0.2, 1.0))
    color2 = base2 if keep else _hsv(rng, (0.0, 1.0), (0.3, 1.0))
    lum = 0.299 * color2[0] + 0.587 * color2[1] + 0.114 * color2[2]
    inks = _DARK_INKS if lum > 0.45 else _LIGHT_INKS
    ink = inks[int(rng.integers(len(inks)))]
    a = rng.uniform(-0.45, 0.1)
    band = (float(a), float(min(a + rng.uniform(0.3, 0.8), 0.5)))
    logo = str(rng.choice(["disc", "ring", "triangle", "none"]))
    logo_at = (float(rng.uniform(-0.25, 0.25)), float(rng.uniform(-0.2, 0.2)))
    return ObjectLook(
        layout, color, color2, ink, band, logo, logo_at, float(rng.uniform(0.08, 0.22)),
        int(rng.integers(3, 9)), float(rng.uniform(0.0, 0.6)), _seed(rng),
    )


def _towel_look(rng: np.random.Generator, base: RGB, hard: bool) -> TowelLook:
    weave = "terry" if hard else str(rng.choice(["terry", "stripes", "checks"], p=[0.55, 0.25, 0.2]))
    if hard:
        color = base
    else:  # dark (navy, charcoal, bordeaux, bottle green), light, or the sampler's own
        u = rng.random()
        if u < 0.35:
            color = _hsv(rng, (0.3, 0.9), (0.08, 0.3))
        elif u < 0.65:
            color = _hsv(rng, (0.0, 0.25), (0.75, 0.97))
        else:
            color = base
    lum = 0.299 * color[0] + 0.587 * color[1] + 0.114 * color[2]
    if rng.random() < 0.5:  # a hem / stripe colour: the cloth's own, a shade off
        k = rng.uniform(0.75, 0.9) if lum > 0.3 else rng.uniform(1.2, 1.6)
        color2 = tuple(float(np.clip(c * k, 0, 1)) for c in color)
    else:
        color2 = _hsv(rng, (0.0, 0.8), (0.3, 0.95))
    hem = float(rng.uniform(0.012, 0.04)) if rng.random() < 0.75 else 0.0
    return TowelLook(
        weave, color, color2, float(rng.uniform(0.015, 0.08)), float(rng.uniform(0.2, 0.5)),  # type: ignore[arg-type]
        bool(rng.random() < 0.5), hem, float(rng.uniform(0.03, 0.09)), _seed(rng),
    )


def _light_look(rng: np.random.Generator) -> LightLook:
    el = math.radians(rng.uniform(35, 88))
    az = rng.uniform(0, 2 * math.pi)
    d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
    return LightLook(
        direction=tuple(float(v) for v in d),  # type: ignore[arg-type]
        intensity=float(rng.uniform(0.7, 1.25)),
        kelvin=float(rng.uniform(2800, 7000)),
        ambient=float(rng.uniform(0.25, 0.6)),
        shadow=float(rng.uniform(0.1, 0.5)),
        softness_px=float(rng.uniform(0.0, 4.0)),
        falloff=(float(rng.uniform(0.0, 0.3)), float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-0.2, 0.2))),
    )


def draw_looks(scene: Scene, appearance: Appearance) -> SceneLooks:
    """The looks of ``scene`` (drawn from ``scene.seed``'s look streams, never the scene's)."""
    hard = bool(scene.hard_case)
    table = objects = towels = light = None
    if appearance.tables:
        table = _table_look(look_rng(scene.seed, "tables"), hard)
    if appearance.objects:
        r = look_rng(scene.seed, "objects")
        objects = tuple(_object_look(r, o.color, o.color2, hard) for o in scene.objects)
    if appearance.towels:
        r = look_rng(scene.seed, "towels")
        towels = tuple(_towel_look(r, t.color, hard) for t in scene.towels)
    if appearance.light:
        light = _light_look(look_rng(scene.seed, "light"))
    return SceneLooks(appearance, table, objects or (), towels or (), light)


def apply_looks(scene: Scene, looks: SceneLooks) -> Scene:
    """``scene`` with the looks' base colours and light: what the scene JSON records and the
    sensors read (the ``stereo`` sensor loses readings on dark surfaces). Kinds and patterns
    stay, so the frame's own draws do not move."""
    objects = [replace(o, color=lk.color, color2=lk.color2) for o, lk in zip(scene.objects, looks.objects)]
    objects += scene.objects[len(objects):]
    towels = [replace(t, color=lk.color) for t, lk in zip(scene.towels, looks.towels)]
    towels += scene.towels[len(towels):]
    kw: dict = {"objects": objects, "towels": towels}
    if looks.table is not None:
        kw["table_color"] = looks.table.color
    if looks.light is not None:
        kw["light"] = np.array(looks.light.direction, float)
    return replace(scene, **kw)


def _rounded(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, float):
            v = round(v, 4)
        elif isinstance(v, tuple):
            v = [round(x, 4) if isinstance(x, float) else x for x in v]
        out[k] = v
    return out


def looks_json(looks: SceneLooks) -> dict:
    """The ``appearance`` entry of a frame's scene JSON: the parts and what was drawn."""
    from dataclasses import asdict

    return {
        "parts": looks.appearance.parts,
        "table": None if looks.table is None else _rounded(asdict(looks.table)),
        "objects": [_rounded(asdict(o)) for o in looks.objects],
        "towels": [_rounded(asdict(t)) for t in looks.towels],
        "light": None if looks.light is None else _rounded(asdict(looks.light)),
    }
