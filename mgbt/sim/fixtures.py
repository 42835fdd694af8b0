"""Hand-laid fixture scenes: one small committed frame per branch of the policy.

Every layout is written out by hand (no random search): positions, sizes and gaps are
chosen so that the branch each fixture is meant to reach is clear-cut for the paper's
parameters (finger 10 mm thick, 22 mm wide, 40 mm deep; opening 1.5 w_r; samples at the
centre and +-0.3 h_r along the main axis; C_T = 60 points; max opening 0.085 m; rotate-90
opening 1.2 h_r). Objects meant to collide touch with gaps of 2-3 mm; free sides have more
than 4 cm of empty table. The camera looks straight down from 0.7 m (fx = fy = 600,
640x480: about 1.2 mm per pixel, so a finger box over an object holds some 150 points),
except for the tilted fixture. Objects are listed in the order the planner should try them
(the ``labels`` detector gives every box score 1.0 and the planner breaks ties by index).

``mgbt synth --fixtures`` regenerates them into ``fixtures/`` with ``fixtures/README.md``.
The depth noise is on (seeded by the fixture's name), colour noise reduced so that the
files stay small.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from mgbt.sim.scene import Camera, Scene, Towel, Wrinkle, camera_from_pose, make_object

DEG = math.pi / 180.0
WOOD = (0.56, 0.42, 0.29)
GREY = (0.50, 0.50, 0.52)
WHITE = (0.92, 0.92, 0.91)


@dataclass(frozen=True)
class FixtureSpec:
    """A fixture: file name (without ``.npz``), the branch it should reach, one line on what it shows."""

    name: str
    kind: str
    branch: str  # branch name of trees/mixed_grasp.xml
    action: str  # grasp_towel | grasp_rigid | push | none
    shows: str
    build: Callable[[], Scene]


def _camera(tilt_deg: float = 0.0, height_m: float = 0.70, look_at: Sequence[float] = (0.0, 0.0)) -> Camera:
    """fx = fy = 600 at 640x480; image +x = base +x, image +y = base -y when straight down."""
    return camera_from_pose(640, 480, 600.0, 600.0, 319.5, 239.5, height_m, tilt_deg, math.pi / 2, look_at)


def _scene(kind: str, camera: Camera, objects=(), towels=(), table=WOOD, pattern="wood", hard=False) -> Scene:
    el, az = 65 * DEG, 35 * DEG
    light = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return Scene(
        kind=kind,
        seed=[],
        camera=camera,
        objects=list(objects),
        towels=list(towels),
        table_color=table,
        table_pattern=pattern,
        light=light,
        hard_case=hard,
        pixel_noise=0.25,
    )


def _towel(center, yaw_deg, size, color, wrinkles, thickness=0.004, slope=0.9) -> Towel:
    return Towel(
        center=(float(center[0]), float(center[1])),
        yaw=yaw_deg * DEG,
        size=(float(size[0]), float(size[1])),
        thickness=thickness,
        color=color,
        wrinkles=list(wrinkles),
        slope=slope,
        smooth=0.006,
        fold=None,
        edge_coeffs=(0.0015, 0.001, 0.0008, 0.0005),
        edge_phase=(0.3, 1.7, 2.9, 4.1),
        undulation=((0.0012, 25.0, -12.0, 0.4), (0.0008, -9.0, 31.0, 1.9)),
        border=True,
    )


# ----------------------------------------------------------------------------- layouts


def _toothpaste(xy, yaw_deg, h=0.035, color=(0.92, 0.92, 0.95), color2=(0.15, 0.35, 0.80)):
    return make_object("toothpaste", xy, yaw_deg * DEG, (0.19, 0.045, h), color, color2, "ends")


def _box(xy, yaw_deg, size, color, color2=(0.95, 0.95, 0.95)):
    return make_object("box", xy, yaw_deg * DEG, size, color, color2, "band", 0.0)


def _can(xy, yaw_deg, length=0.11, diameter=0.062, color=(0.80, 0.08, 0.08), color2=(0.95, 0.95, 0.95)):
    return make_object("can", xy, yaw_deg * DEG, (length, diameter), color, color2, "band", 0.1)


def empty_table() -> Scene:
    return _scene("empty", _camera())


def towel_only_wrinkled() -> Scene:
    wr = [
        Wrinkle(center=(-0.06, 0.05), angle=20 * DEG, length=0.16, height=0.022, sigma=0.010, bend=0.02),
        Wrinkle(center=(0.08, -0.03), angle=95 * DEG, length=0.14, height=0.018, sigma=0.009, bend=-0.015),
        Wrinkle(center=(-0.07, -0.08), angle=160 * DEG, length=0.10, height=0.014, sigma=0.008, bend=0.0),
        Wrinkle(center=(0.10, 0.09), angle=45 * DEG, length=0.08, height=0.012, sigma=0.007, bend=0.01),
    ]
    t = _towel((0.0, 0.0), 15, (0.36, 0.30), (0.35, 0.50, 0.80), wr)
    return _scene("towel_only", _camera(), towels=[t], table=GREY, pattern="speckle")


def rigid_apart_three(tilt_deg: float = 0.0) -> Scene:
    objs = [
        _toothpaste((-0.17, 0.08), 20),
        _box((0.13, 0.10), -30, (0.09, 0.055, 0.05), (0.95, 0.75, 0.10), (0.10, 0.10, 0.12)),
        _can((0.03, -0.12), 70, color=(0.80, 0.08, 0.08)),
    ]
    if tilt_deg:
        # a cell camera looking in from the side: lean 30 degrees, same height
        cam = _camera(tilt_deg=tilt_deg, height_m=0.70, look_at=(0.0, 0.0))
        return _scene("clear_rigid", cam, objs)
    return _scene("clear_rigid", _camera(), objs)


def rigid_crowded_pair() -> Scene:
    # A and B side by side (3 mm gap): each has the other under one finger at all three
    # samples (B is 5 mm taller so its top is well inside A's finger boxes). C is free.
    a = _toothpaste((-0.10, 0.06), 0, h=0.035)
    b = _toothpaste((-0.10, 0.06 - 0.045 - 0.003), 0, h=0.040, color=(0.15, 0.60, 0.25), color2=(0.95, 0.95, 0.95))
    c = _box((0.17, -0.10), 30, (0.08, 0.055, 0.045), (0.10, 0.35, 0.80))
    return _scene("crowded_rigid", _camera(), [a, b, c])


def rotate90_boxes() -> Scene:
    # three short boxes (0.06 long) in a row, long sides touching (3 mm gaps): every
    # across-width sample has a neighbour under a finger; across the length the opening is
    # 1.2 * 0.06 = 0.072 m <= 0.085 m and both ends have > 6 cm of free table.
    size = (0.06, 0.045, 0.05)
    pitch = 0.045 + 0.003
    cols = [(0.85, 0.30, 0.55), (0.95, 0.45, 0.05), (0.20, 0.70, 0.75)]
    objs = [_box((0.0, (1 - i) * pitch), 0, size, cols[i]) for i in range(3)]
    return _scene("crowded_rigid", _camera(), objs)


def push_packed() -> Scene:
    # three toothpastes packed side by side (2 mm gaps): every plain sample collides, and
    # rotated the opening would be 1.2 * 0.19 = 0.228 m > 0.085 m: only a push remains.
    pitch = 0.045 + 0.002
    hs = (0.035, 0.038, 0.035)
    cols = [(0.92, 0.92, 0.95), (0.95, 0.85, 0.35), (0.92, 0.92, 0.95)]
    objs = [_toothpaste((0.02, (1 - i) * pitch), 0, h=hs[i], color=cols[i]) for i in range(3)]
    return _scene("crowded_rigid", _camera(), objs)


def _covered_layout(white: bool) -> Scene:
    towel_col = WHITE if white else (0.95, 0.80, 0.30)
    box_col = WHITE if white else (0.10, 0.35, 0.80)
    can_col = WHITE if white else (0.80, 0.08, 0.08)
    tp_col = WHITE if white else (0.92, 0.92, 0.95)
    objs = [
        _box((-0.04, 0.04), 0, (0.09, 0.06, 0.045), box_col, WHITE),  # under the towel
        _can((0.07, -0.05), 0, color=can_col, color2=WHITE),  # under the towel
        _toothpaste((-0.03, -0.215), 0, color=tp_col, color2=WHITE if white else (0.15, 0.35, 0.80)),  # visible
    ]
    # towel-local coordinates = base coordinates shifted by the towel centre (yaw 0);
    # wrinkles > 4 cm from the covered objects, so a grasp outside C(sob) exists.
    wr = [
        Wrinkle(center=(0.10, 0.075), angle=100 * DEG, length=0.10, height=0.020, sigma=0.009, bend=0.005),
        Wrinkle(center=(-0.09, -0.08), angle=0 * DEG, length=0.11, height=0.018, sigma=0.009, bend=0.008),
        Wrinkle(center=(0.02, 0.115), angle=5 * DEG, length=0.08, height=0.012, sigma=0.007, bend=0.0),
    ]
    t = _towel((0.02, 0.0), 0, (0.34, 0.30), towel_col, wr)
    table, pattern = (WHITE, "plain") if white else (WOOD, "wood")
    return _scene("covered", _camera(), objs, [t], table=table, pattern=pattern, hard=white)


def covered_box_can() -> Scene:
    return _covered_layout(white=False)


def covered_white_hard() -> Scene:
    return _covered_layout(white=True)


FIXTURES: tuple[FixtureSpec, ...] = (
    FixtureSpec(
        "covered_box_can", "covered", "towel_covered", "grasp_towel",
        "a box and a can under a yellow towel (bumps only), a toothpaste beside it; wrinkles away from the bumps",
        covered_box_can,
    ),
    FixtureSpec(
        "covered_white_hard", "covered", "towel_covered", "grasp_towel",
        "the paper's hard case: the same layout all white (objects, table, towel); only depth shows the bumps",
        covered_white_hard,
    ),
    FixtureSpec(
        "rigid_apart_three", "clear_rigid", "rigid", "grasp_rigid",
        "a toothpaste, a box and a can well apart (> 10 cm): the first candidate's centre sample is free",
        rigid_apart_three,
    ),
    FixtureSpec(
        "rigid_apart_tilt30", "clear_rigid", "rigid", "grasp_rigid",
        "the same three objects seen by a camera tilted 30 degrees: grasps approach along the table normal",
        lambda: rigid_apart_three(tilt_deg=30.0),
    ),
    FixtureSpec(
        "rigid_crowded_pair", "crowded_rigid", "rigid", "grasp_rigid",
        "two toothpastes side by side (3 mm gap): all three samples of both collide; the third object, a box, is free",
        rigid_crowded_pair,
    ),
    FixtureSpec(
        "rotate90_boxes", "crowded_rigid", "rigid_rotated", "grasp_rigid",
        "three short boxes (0.06 m) in a row, long sides touching: every across-width sample collides; "
        "across the length (opening 0.072 m) the free ends let the rotate-90 grasp through",
        rotate90_boxes,
    ),
    FixtureSpec(
        "push_packed", "crowded_rigid", "push", "push",
        "three toothpastes packed (2 mm gaps): every sample collides and rotated the opening (0.228 m) is over the limit",
        push_packed,
    ),
    FixtureSpec(
        "towel_only_wrinkled", "towel_only", "towel_only", "grasp_towel",
        "one blue towel with four wrinkles, nothing else: the towel-only grasp on a wrinkle",
        towel_only_wrinkled,
    ),
    FixtureSpec(
        "empty_table", "empty", "none", "none",
        "the bare table: no detection, no wrinkle, the plan is none",
        empty_table,
    ),
)


def fixture_names() -> list[str]:
    return [f.name for f in FIXTURES]


def fixture_scene(name: str) -> Scene:
    """The hand-laid scene of fixture ``name`` (see :data:`FIXTURES`)."""
    for f in FIXTURES:
        if f.name == name:
            scene = f.build()
            scene.seed = [zlib.crc32(name.encode())]
            return scene
    raise KeyError(f"no fixture {name!r}; fixtures: {', '.join(fixture_names())}")


def make_fixture(name: str, class_names: Sequence[str] | None = None, covered_visible_fraction: float = 1.0):
    """Render fixture ``name`` into a :class:`~mgbt.sim.synth.SynthFrame` (deterministic)."""
    from mgbt.sim.synth import DEFAULT_CLASS_NAMES, synthesize

    spec = next(f for f in FIXTURES if f.name == name) if name in fixture_names() else None
    scene = fixture_scene(name)
    rng = np.random.default_rng(scene.seed)
    sf = synthesize(
        scene,
        rng,
        noise=True,
        class_names=class_names or DEFAULT_CLASS_NAMES,
        covered_visible_fraction=covered_visible_fraction,
    )
    assert spec is not None
    sf.scene_json["fixture"] = {"name": spec.name, "expect_branch": spec.branch, "expect_action": spec.action}
    return sf


def readme_text(sizes: dict[str, int] | None = None) -> str:
    lines = [
        "# Fixtures",
        "",
        "Small synthetic frames (mgbt.frame/v1, compressed npz, 640x480), one per branch of the policy",
        "(`trees/mixed_grasp.xml`). Hand-laid in `mgbt/sim/fixtures.py`; regenerate with",
        "`mgbt synth --fixtures` (deterministic). Each frame holds ground-truth boxes, instance ids and",
        "the full scene JSON, whose `fixture` entry names the branch it should reach.",
        "",
        "| file | branch (action) | what it shows |",
        "|---|---|---|",
    ]
    for f in FIXTURES:
        size = f" ({sizes[f.name] // 1024} KiB)" if sizes and f.name in sizes else ""
        lines.append(f"| `{f.name}.npz`{size} | `{f.branch}` ({f.action}) | {f.shows} |")
    lines += [
        "",
        "Camera: straight down from 0.7 m (fx = fy = 600), except `rigid_apart_tilt30` (tilted 30 degrees).",
        "Objects are listed in the order the planner should try them (the `labels` detector scores every",
        "box 1.0; ties go by index). Which branch each really reaches is checked by the planner's tests.",
        "",
    ]
    return "\n".join(lines)


def write_fixtures(
    out_dir: str | Path,
    names: Sequence[str] | None = None,
    class_names: Sequence[str] | None = None,
    covered_visible_fraction: float = 1.0,
    readme: bool = True,
) -> dict[str, Path]:
    """Render and write fixtures (all by default) and ``README.md`` into ``out_dir``."""
    from mgbt.sim.dataset import atomic_write_bytes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for name in names or fixture_names():
        sf = make_fixture(name, class_names, covered_visible_fraction)
        paths[name] = sf.save(out / f"{name}.npz")
    if readme:
        sizes = {n: p.stat().st_size for n, p in paths.items()}
        if names:  # keep the sizes of fixtures not rewritten now
            for f in FIXTURES:
                q = out / f"{f.name}.npz"
                if f.name not in sizes and q.exists():
                    sizes[f.name] = q.stat().st_size
        atomic_write_bytes(out / "README.md", readme_text(sizes).encode())
    return paths
