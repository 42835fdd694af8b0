"""Data sets: ``mgbt synth`` writes them; :mod:`mgbt.perception.data` (the one reader, used
by ``mgbt train``, ``mgbt eval`` and ``mgbt data check``) reads them and users' own.

Layout written under ``OUT`` (Ultralytics-style, so any OBB detector can train on it)::

    data.yaml                     path, train, val, names, and an ``mgbt:`` block (see below)
    images/{train,val}/NAME.png   the Green-Blue-Depth composite (mgbt.perception.inputs.compose_input,
                                  mode gbd, with the simulator's true table plane; PNG channel
                                  R = height above the table, G, B = colour)
    rgb/{split}/NAME.png          plain colour
    depth/{split}/NAME.png        uint16 millimetres, 0 = no reading
    labels/{split}/NAME.txt       YOLO-OBB: class x1 y1 x2 y2 x3 y3 x4 y4, normalised
    labelTxt/{split}/NAME.txt     DOTA: x1 y1 ... x4 y4 classname difficult, pixels
    frames/{split}/NAME.npz       the full mgbt.frame/v1 frame (scene JSON, instance ids, ...)

Frame ``i`` of seed ``s`` is drawn from its own generator ``default_rng([s, i])``, so frames
are independent of each other and of ``--n``; its split is drawn from ``default_rng([s, i,
1])``. Every file is written to a temporary name and renamed; the frame ``.npz`` is written
last, so a frame whose ``.npz`` exists is complete and a re-run skips it (an interrupted
run resumes). Temporary files (``.NAME.*.tmp``) are never read.

``data.yaml``'s ``mgbt:`` block::

    mgbt:
      schema: mgbt.dataset/v1
      input: gbd                 # images/ hold Green-Blue-Depth: the reader takes them as they are
                                 # (without this line images/ are read as colour and the input is
                                 # composed from depth)
      depth_range_m: 0.15        # height above the table mapped to 255 in the depth channel
      depth: depth               # folder of uint16 depth PNGs mirroring images/
      depth_scale: 0.001         # metres per depth unit
      rgb: rgb
      frames: frames
      K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]   # nominal; each frame's exact K is in frames/
      width: 640
      height: 480
      camera: d435_848           # only when drawn with a camera preset (mgbt.sim.cameras);
                                 # the random one has K, width, height null and resolutions: [[w, h], ...]
      sensor: stereo             # only when not the default structured-light model
      settled: true              # only with --settle: the world settled in MuJoCo before it was drawn
      appearance: [objects, towels, tables, light]   # only with --appearance: the parts with looks
                                 # (mgbt.sim.appearance; drawn from default_rng([s, i, 35, part]))
      world:                     # only with --distractors / --beyond-table (issue 35)
        distractors: 3           # at most this many a frame; distractor_kinds: the kinds drawn
        beyond_table: true       # a finite table, the floor, walls, a robot's base or a box
        stream: ...              # the generators they draw from: default_rng([seed, i, 35, part])
      label_towels: true         # only with --label-towels: names then end with towel (6 classes)

Every data set ``mgbt synth`` has written carries ``input: gbd`` (since the first version of
this writer), so sets made before the reader changed are read exactly as before.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from mgbt.atomic import atomic_write
from mgbt.errors import MgbtError
from mgbt.sim.appearance import Appearance
from mgbt.sim.labels import format_dota, format_yolo_obb
from mgbt.sim.scene import KINDS, SceneParams, sample_scene
from mgbt.sim.scene_meshes import TOWEL_ID0
from mgbt.sim.world_records import WorldOptions

DATASET_SCHEMA = "mgbt.dataset/v1"
SPLITS = ("train", "val")


# ----------------------------------------------------------------------------- atomic files


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`mgbt.atomic.atomic_write`)."""
    atomic_write(path, data)

def _png_bytes(img: np.ndarray, rgb_order: bool = True) -> bytes:
    import cv2

    if img.ndim == 3 and rgb_order:
        img = np.ascontiguousarray(img[..., ::-1])
    # Huffman-only: the sensor noise leaves LZ77 nothing to find; faster and smaller here
    ok, buf = cv2.imencode(
        ".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
    )
    if not ok:  # pragma: no cover - cv2 failure
        raise MgbtError("cannot encode PNG")
    return buf.tobytes()


# ----------------------------------------------------------------------------- generation


@dataclass(frozen=True)
class SynthOptions:
    """Everything a worker needs to make frame ``index`` (picklable)."""

    out: str
    seed: int
    params: SceneParams
    kinds: tuple[str, ...]
    val_fraction: float
    noise: bool
    class_names: tuple[str, ...]
    covered_visible_fraction: float
    depth_range_m: float
    towel_cell_m: float = 0.0025
    write_frames: bool = True
    sensor: str = "structured"  # depth-sensor model (mgbt.sim.render.SENSORS)
    camera: str | None = None  # the camera preset params were made from (recorded, not applied)
    settle: bool = False  # the world settled in MuJoCo first: towels drawn as simulated cloth
    appearance: Appearance = Appearance()  # the looks' parts (mgbt.sim.appearance); off: plain
    world: WorldOptions = WorldOptions()  # distractors, the world beyond the table (issue 35)
    label_towels: bool = False  # a towel row per towel (class "towel", which class_names must hold)


def frame_name(index: int) -> str:
    return f"{index:06d}"


def frame_split(seed: int, index: int, val_fraction: float) -> str:
    """The split of frame ``index``: drawn from its own generator, independent of ``n``."""
    u = np.random.default_rng([int(seed), int(index), 1]).random()
    return "val" if u < val_fraction else "train"


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """The generator frame ``index`` of ``seed`` is drawn from."""
    return np.random.default_rng([int(seed), int(index)])


def restricted_params(params: SceneParams, kinds: Sequence[str]) -> SceneParams:
    """``params`` with the kind weights limited to ``kinds`` (their relative weights kept)."""
    from dataclasses import replace

    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise MgbtError(f"--kinds: unknown scene kind {bad[0]!r}; expected some of {', '.join(KINDS)}")
    w = dict(params.kind_weights)
    weights = tuple((k, float(w.get(k, 0.0)) or 1.0) for k in kinds)
    return replace(params, kind_weights=weights)


def _synth_kw(opts: SynthOptions) -> dict:
    return dict(
        class_names=opts.class_names,
        covered_visible_fraction=opts.covered_visible_fraction,
        towel_cell_m=opts.towel_cell_m,
        sensor=opts.sensor,
        appearance=opts.appearance,
        label_towels=opts.label_towels,
    )


def draw_scene(index: int, opts: SynthOptions):
    """Scene ``index`` of ``opts``, as :func:`make_frame` draws it. Returns ``(scene, rng)``:
    the :class:`~mgbt.sim.scene.Scene` and the frame's generator after the draw (rendering
    the frame goes on drawing from it)."""
    from mgbt.sim.world_sampling import add_world

    rng = frame_rng(opts.seed, index)
    scene = sample_scene(rng, opts.params, seed=(opts.seed, index))
    # the world's own generators, after the scene's draws: the scene and its rendering's draws stay
    return add_world(scene, opts.seed, index, opts.world), rng


def settled_state(scene, index: int, opts: SynthOptions):
    """Scene ``index`` of ``opts`` (``scene``, from :func:`draw_scene`) built in MuJoCo and
    let settle, as ``mgbt episode`` does before its first look: towels fall and drape as cloth,
    objects come to rest. Returns the :class:`~mgbt.sim.physics.world.WorldState`."""
    from mgbt.sim.physics.world import World, state_from_scene
    from mgbt.sim.synth import synthesize

    # the world is built from a drawn frame's scene JSON; its own draws (noise-free) are apart
    first = synthesize(scene, np.random.default_rng([int(opts.seed), int(index), 2]), noise=False, **_synth_kw(opts))
    world = World(state_from_scene(first.scene_json, source=f"seed {opts.seed} frame {index}"))
    world.settle()
    return world.snapshot()


def _frame_scene(index: int, opts: SynthOptions):
    """Scene ``index`` as frame ``index`` shows it (settled first with ``opts.settle``), and the
    generator its rendering draws from: ``(scene, rng)``."""
    scene, rng = draw_scene(index, opts)
    if opts.settle:  # as a robot sees the table in `mgbt episode`; the drawn frame's own draws follow
        from mgbt.sim.physics.settled import settled_scene

        scene = settled_scene(settled_state(scene, index, opts), scene)
    return scene, rng


def make_frame(index: int, opts: SynthOptions):
    """Draw and render frame ``index`` (no files). Returns a :class:`~mgbt.sim.synth.SynthFrame`."""
    return make_looks(index, opts, 1)[0]


def make_looks(index: int, opts: SynthOptions, looks: int) -> list:
    """Frame ``index`` as a still camera takes it ``looks`` times (``mgbt eval --cameras
    --average N``): the first is :func:`make_frame`'s; each other renders the same (settled)
    scene with depth-sensor noise of its own (generator ``(seed, index, 3, k)``) and the first
    look's colour image, so the looks differ only where a depth camera's frames do.

    Returns:
        ``looks`` :class:`~mgbt.sim.synth.SynthFrame` s.
    """
    from dataclasses import replace

    from mgbt.sim.synth import synthesize

    scene, rng = _frame_scene(index, opts)
    first = synthesize(scene, rng, noise=opts.noise, **_synth_kw(opts))
    out = [first]
    for k in range(1, int(looks)):
        sf = synthesize(scene, np.random.default_rng([int(opts.seed), int(index), 3, k]), noise=opts.noise, **_synth_kw(opts))
        out.append(replace(sf, render=replace(sf.render, rgb=first.render.rgb)))
    return out


def looks_frame(index: int, opts: SynthOptions, looks: int, source: str):
    """Frame ``index`` as planning reads it: validated (named ``source``), and with ``looks``
    > 1 the mean of that many looks (:func:`make_looks`, :func:`mgbt.frame.average_frames`), as
    ``mgbt plan --average N`` plans. Returns ``(first look, frame)``: the
    :class:`~mgbt.sim.synth.SynthFrame` (its scene) and the :class:`~mgbt.frame.Frame`."""
    from mgbt.frame import average_frames, validate_arrays

    renders = make_looks(index, opts, looks)
    return renders[0], average_frames([validate_arrays(sf.frame_arrays(), source=source) for sf in renders])


def _paths(out: Path, split: str, name: str) -> dict[str, Path]:
    return {
        "image": out / "images" / split / f"{name}.png",
        "rgb": out / "rgb" / split / f"{name}.png",
        "depth": out / "depth" / split / f"{name}.png",
        "yolo": out / "labels" / split / f"{name}.txt",
        "dota": out / "labelTxt" / split / f"{name}.txt",
        "frame": out / "frames" / split / f"{name}.npz",
    }


def frame_complete(out: Path, split: str, name: str, write_frames: bool = True) -> bool:
    p = _paths(out, split, name)
    return p["frame"].exists() if write_frames else (p["image"].exists() and p["dota"].exists())


def write_frame_files(out: Path, split: str, name: str, sf: Any, opts: SynthOptions) -> None:
    """Write every file of one frame; the frame ``.npz`` (the completion mark) last."""
    p = _paths(out, split, name)
    cam = sf.scene.camera
    gbd = sf.gbd(opts.depth_range_m)
    depth_mm = np.nan_to_num(sf.render.depth, nan=0.0) * 1000.0
    depth_mm = np.clip(np.rint(depth_mm), 0, 65535).astype(np.uint16)
    difficult = [sf.truth[int(k)].difficult if k < TOWEL_ID0 else False for k in sf.gt_objects]
    atomic_write_bytes(p["image"], _png_bytes(gbd))
    atomic_write_bytes(p["rgb"], _png_bytes(sf.render.rgb))
    atomic_write_bytes(p["depth"], _png_bytes(depth_mm, rgb_order=False))
    atomic_write_bytes(p["yolo"], format_yolo_obb(sf.gt_rboxes, sf.gt_classes, cam.width, cam.height).encode())
    atomic_write_bytes(p["dota"], format_dota(sf.gt_rboxes, sf.gt_classes, opts.class_names, difficult).encode())
    if opts.write_frames:
        sf.save(p["frame"], compress_level=1)  # 4x faster to write, ~12% larger


def frame_stats(sf: Any) -> dict:
    """Numbers for the end-of-run summary: kind, covered objects and their bump heights."""
    objs = sf.scene_json["objects"]
    covered = [o for o in objs if o["covered"] and o["label_class"] is not None]
    return {
        "kind": sf.scene.kind,
        "hard_case": sf.scene.hard_case,
        "n_labels": int(len(sf.gt_classes)),
        "n_covered": len(covered),
        "bumps": [o["bump_height"] for o in covered if o.get("bump_height") is not None],
    }


def _work(args: tuple[int, SynthOptions]) -> dict:
    index, opts = args
    out = Path(opts.out)
    split = frame_split(opts.seed, index, opts.val_fraction)
    name = frame_name(index)
    if frame_complete(out, split, name, opts.write_frames):
        return {"index": index, "skipped": True}
    sf = make_frame(index, opts)
    write_frame_files(out, split, name, sf, opts)
    st = frame_stats(sf)
    st.update(index=index, skipped=False, split=split)
    return st


def _remove_temporaries(out: Path) -> None:
    """Remove the temporary files (``.NAME.*.tmp``) an interrupted writer left under ``out``."""
    for stale in out.rglob(".*.tmp"):
        try:
            stale.unlink()
        except OSError:
            pass


def _pool_init() -> None:  # pragma: no cover - runs in workers
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def data_yaml(out: Path, opts: SynthOptions, extra: dict | None = None) -> dict:
    p = opts.params
    K = [[p.focal_px, 0.0, (p.width - 1) / 2.0], [0.0, p.focal_px, (p.height - 1) / 2.0], [0.0, 0.0, 1.0]]
    doc = {
        "path": str(out.resolve()),
        "train": "images/train",
        "val": "images/val",
        "names": {i: n for i, n in enumerate(opts.class_names)},
        "mgbt": {
            "schema": DATASET_SCHEMA,
            "input": "gbd",
            "depth_range_m": float(opts.depth_range_m),
            "depth": "depth",
            "depth_scale": 0.001,
            "rgb": "rgb",
            "frames": "frames" if opts.write_frames else None,
            "K": K,
            "width": int(p.width),
            "height": int(p.height),
            "seed": int(opts.seed),
            "kinds": list(opts.kinds),
            "noise": bool(opts.noise),
            "val_fraction": float(opts.val_fraction),
        },
    }
    # written only when not the defaults, so that a default set's data.yaml reads as before
    if opts.camera is not None:
        doc["mgbt"]["camera"] = opts.camera
    if p.resolutions:  # a camera drawn per frame: no one K, several sizes
        doc["mgbt"]["K"] = None
        doc["mgbt"]["width"] = doc["mgbt"]["height"] = None
        doc["mgbt"]["resolutions"] = [[int(w), int(h)] for w, h in p.resolutions]
    if opts.sensor != "structured":
        doc["mgbt"]["sensor"] = opts.sensor
    if opts.settle:
        doc["mgbt"]["settled"] = True
    if opts.appearance.on:
        doc["mgbt"]["appearance"] = opts.appearance.parts
    if opts.world.any:
        doc["mgbt"]["world"] = opts.world.to_yaml()
    if opts.label_towels:
        doc["mgbt"]["label_towels"] = True
    default = SceneParams()
    if tuple(p.towel_size_m) != default.towel_size_m or tuple(p.towel_aspect) != default.towel_aspect:
        doc["mgbt"]["towel_size_m"] = [float(v) for v in p.towel_size_m]
        doc["mgbt"]["towel_aspect"] = [float(v) for v in p.towel_aspect]
    if extra:
        doc["mgbt"].update(extra)
    return doc


def write_data_yaml(out: Path, opts: SynthOptions, extra: dict | None = None) -> Path:
    path = out / "data.yaml"
    text = yaml.safe_dump(data_yaml(out, opts, extra), sort_keys=False, default_flow_style=None)
    atomic_write_bytes(path, text.encode())
    return path


@dataclass
class SynthSummary:
    """What :func:`generate_dataset` did."""

    written: int = 0
    skipped: int = 0
    seconds: float = 0.0
    kinds: dict[str, int] = field(default_factory=dict)
    frames_with_covered: int = 0
    covered_objects: int = 0
    bump_heights: list[float] = field(default_factory=list)
    hard_cases: int = 0
    labels: int = 0

    @property
    def rate(self) -> float:
        return self.written / self.seconds if self.seconds > 0 else 0.0

    @property
    def covered_share(self) -> float:
        return self.frames_with_covered / self.written if self.written else 0.0

    @property
    def median_bump(self) -> float | None:
        return float(np.median(self.bump_heights)) if self.bump_heights else None


def generate_dataset(
    opts: SynthOptions,
    n: int,
    workers: int = 1,
    on_frame: Callable[[dict], None] | None = None,
    start: int = 0,
) -> SynthSummary:
    """Write frames ``start .. start + n - 1`` under ``opts.out`` (see the module docstring).

    Complete frames already there are skipped; temporary files left by an interrupted run
    are removed first (so do not point two runs at one folder at the same time). With
    ``workers > 1`` frames are made in ``spawn``-ed processes: call this from the command
    line or from a script guarded by ``if __name__ == "__main__"``.

    Args:
        opts: what to make.
        n: number of frames.
        workers: processes (1: in this process).
        on_frame: called after every frame with its stats dict (progress bars).
        start: first frame index.
    """
    out = Path(opts.out)
    for sub in ("images", "rgb", "depth", "labels", "labelTxt") + (("frames",) if opts.write_frames else ()):
        for split in SPLITS:
            (out / sub / split).mkdir(parents=True, exist_ok=True)
    _remove_temporaries(out)
    write_data_yaml(out, opts)
    summary = SynthSummary()
    t0 = time.perf_counter()
    jobs = [(i, opts) for i in range(start, start + n)]

    def take(st: dict) -> None:
        if st.get("skipped"):
            summary.skipped += 1
        else:
            summary.written += 1
            summary.kinds[st["kind"]] = summary.kinds.get(st["kind"], 0) + 1
            summary.labels += st["n_labels"]
            summary.hard_cases += int(st["hard_case"])
            if st["n_covered"]:
                summary.frames_with_covered += 1
                summary.covered_objects += st["n_covered"]
                summary.bump_heights.extend(st["bumps"])
        if on_frame is not None:
            on_frame(st)

    if workers <= 1 or n <= 1:
        for job in jobs:
            take(_work(job))
    elif os.environ.get("MGBT_SYNTH_THREADS"):
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers) as ex:
            for st in ex.map(_work, jobs):
                take(st)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        try:
            with ctx.Pool(processes=workers, initializer=_pool_init) as pool:
                for st in pool.imap(_work, jobs, chunksize=1):
                    take(st)
        finally:
            # Leaving the pool early (Ctrl-C, SIGTERM, an error) terminates the workers, which
            # can die between creating a frame file's temporary and renaming it; the pool has
            # joined them by now, so what is left is theirs.
            _remove_temporaries(out)
    summary.seconds = time.perf_counter() - t0
    write_data_yaml(
        out,
        opts,
        {
            "frames_written_last_run": summary.written,
            "covered_share": round(summary.covered_share, 4),
            "median_bump_height_m": None if summary.median_bump is None else round(summary.median_bump, 4),
        },
    )
    return summary
