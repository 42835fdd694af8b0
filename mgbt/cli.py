"""The ``mgbt`` command line (typer): the options and help texts of every command.

Each command's body is a function of :mod:`mgbt.app` (one module per command), imported
when the command runs: heavy imports (torch, open3d, py_trees) happen only inside the
commands that need them, so that ``mgbt --help`` stays fast. What stays here is what every
command shares: logging, the signals and the exit codes. Every user error (a bad frame,
config, tree, weights file, data set, scene) is an :class:`~mgbt.errors.MgbtError`: one
line on stderr, exit code 2. Anything else is a bug and says so in one line (exit code
1); ``--debug`` or ``MGBT_DEBUG=1`` adds the traceback (:func:`main`).
"""

from __future__ import annotations

import logging
import os
import sys

# Planning does many small (N, 3) products; threaded OpenBLAS makes them 3-10x slower on a
# laptop CPU (measured: the table fit 6 ms -> 2.3 ms with one thread). Set before numpy loads;
# a user's own setting wins. torch keeps its own thread pool (detector.num_threads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path
from typing import List, Optional

import typer

from mgbt.errors import EXIT_BUG, EXIT_USAGE, MgbtError, one_line, printable

app = typer.Typer(
    name="mgbt",
    help="Grasp planning for tables where rigid objects and towels lie mixed.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
config_app = typer.Typer(help="Show and check configurations.", no_args_is_help=True)
tree_app = typer.Typer(help="Show the behaviour tree.", no_args_is_help=True)
trace_app = typer.Typer(help="Replay tick traces.", no_args_is_help=True)
data_app = typer.Typer(help="Check data sets (what mgbt train and mgbt eval read).", no_args_is_help=True)
app.add_typer(config_app, name="config")
app.add_typer(tree_app, name="tree")
app.add_typer(trace_app, name="trace")
app.add_typer(data_app, name="data")
frame_app = typer.Typer(help="Make frame files (mgbt.frame/v1) from loose images.", no_args_is_help=True)
app.add_typer(frame_app, name="frame")
weights_app = typer.Typer(help="Detector weights: export to ONNX, add a towel mask.", no_args_is_help=True)
app.add_typer(weights_app, name="weights")

log = logging.getLogger("mgbt")

ConfigOpt = typer.Option(None, "--config", "-c", readable=False, help="Config YAML (default: the packaged default.yaml).")
SetOpt = typer.Option(None, "--set", help="Override a config key: --set rigid.collision_threshold=80 (repeatable).")


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(message)s" if not verbose else "%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


#: ``--debug`` (or ``MGBT_DEBUG=1``): an error also prints its Python traceback.
_DEBUG = False


@app.callback()
def _root(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging on stderr."),
    debug: bool = typer.Option(False, "--debug", help="On an error, also print the Python traceback (or set MGBT_DEBUG=1)."),
) -> None:
    global _DEBUG
    _DEBUG = _DEBUG or debug
    _setup_logging(verbose)


# ---------------------------------------------------------------------------- config
@config_app.command("show")
def config_show(config: Optional[Path] = ConfigOpt, set_: Optional[List[str]] = SetOpt) -> None:
    """Print the resolved config (file + overrides) as YAML."""
    from mgbt.app.config import show

    show(config=config, overrides=list(set_ or []))


@config_app.command("check")
def config_check(config: Path = typer.Argument(..., readable=False, help="Config YAML to validate.")) -> None:
    """Validate a config file, and the tree and weights files it names; exit 2 with the key path on the first problem."""
    from mgbt.app.config import check

    check(config)


# ---------------------------------------------------------------------------- plan
@app.command()
def plan(
    frames: List[Path] = typer.Argument(..., readable=False, help="Frame files (mgbt.frame/v1 .npz), folders of them, or ROS bags (.bag, .db3, .mcap, a ROS 2 bag folder)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    detector: Optional[str] = typer.Option(None, "--detector", help="yolo | labels (default: from the config)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", readable=False, help="Write the plan JSON here (a folder for many frames)."),
    trace: bool = typer.Option(False, "--trace", help="Print the tree after every tick to stderr."),
    trace_out: Optional[Path] = typer.Option(None, "--trace-out", readable=False, help="Write one JSON record per tick."),
    viz: Optional[Path] = typer.Option(None, "--viz", readable=False, help="Draw the plan over the colour image (PNG)."),
    rerun: Optional[Path] = typer.Option(None, "--rerun", readable=False, help="Write a 3D log (.rrd) for the Rerun viewer: cloud, boxes, finger boxes, the grasp."),
    depth_topic: Optional[str] = typer.Option(None, "--depth-topic", help="ROS bags: the depth Image topic (default: found by encoding)."),
    color_topic: Optional[str] = typer.Option(None, "--color-topic", help="ROS bags: the colour Image topic (default: rgb8/bgr8 of depth's size)."),
    info_topic: Optional[str] = typer.Option(None, "--info-topic", help="ROS bags: the CameraInfo topic (default: the one matching depth)."),
    every: int = typer.Option(1, "--every", min=1, help="ROS bags: plan every Nth depth frame."),
    at: Optional[float] = typer.Option(None, "--at", min=0.0, help="ROS bags: plan only the depth frame nearest this many seconds from the start."),
    average: int = typer.Option(1, "--average", min=1, help="Plan the mean of N consecutive frames of a still camera (frame files in the order given; ROS bags: runs of N depth frames): less depth noise."),
    mask: Optional[Path] = typer.Option(None, "--mask", readable=False, help="The workspace of every frame and recording: a mask (.npy, or an image: nonzero = workspace) of the depth's size (workspace.mask)."),
    workspace: Optional[str] = typer.Option(None, "--workspace", help="The workspace of every frame and recording as a pixel polygon x0,y0,x1,y1,... (workspace.polygon_px)."),
) -> None:
    """Plan one grasp (or push) per frame and print the plan JSON (schema mgbt.plan/v1).

    One frame: the plan on stdout (or in --out). Several frames (or a folder): JSON lines
    on stdout, or one <stem>.plan.json per frame in the --out folder. A bad frame among
    several is reported and skipped; the exit code is then 2. A ROS bag gives one plan per
    picked depth frame (frame "rec.bag@12.345s", and "stamp"), like a folder. With --average N
    each plan is the mean of N consecutive frames (named after the first).
    """
    from mgbt.app.plan import run

    code = run(
        frames,
        config=config,
        overrides=list(set_ or []),
        tree=tree,
        detector=detector,
        out=out,
        trace=trace,
        trace_out=trace_out,
        viz=viz,
        rerun=rerun,
        depth_topic=depth_topic,
        color_topic=color_topic,
        info_topic=info_topic,
        every=every,
        at=at,
        average=average,
        mask=mask,
        workspace=workspace,
    )
    if code:
        raise typer.Exit(code)


# ---------------------------------------------------------------------------- serve
@app.command()
def serve(
    host: Optional[str] = typer.Option(None, "--host", help="Address to listen on (default: serve.host, 127.0.0.1)."),
    port: Optional[int] = typer.Option(None, "--port", min=0, max=65535, help="Port (default: serve.port, 8765; 0: any free port)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    rerun: Optional[Path] = typer.Option(None, "--rerun", readable=False, help="Write a 3D log (.rrd) for the Rerun viewer: one step per answered plan."),
) -> None:
    """Serve plans over HTTP: POST /plan (an mgbt.frame/v1 npz body) -> the plan JSON of mgbt plan.

    Loads the config, the tree and the weights once; also GET /health, /config, /tree; stops cleanly on SIGINT / SIGTERM.
    """
    from mgbt.app.serve import run

    code = run(host=host, port=port, config=config, overrides=list(set_ or []), tree=tree, rerun=rerun)
    if code:
        raise typer.Exit(code)


# ---------------------------------------------------------------------------- later issues
@app.command()
def synth(
    n: int = typer.Option(20, "--n", min=0, help="Number of frames."),
    seed: int = typer.Option(0, "--seed", help="Random seed: frame i is drawn from (seed, i), so runs are reproducible and resumable."),
    out: Optional[Path] = typer.Option(None, "--out", readable=False, help="Output folder (default data/synth; with --fixtures: fixtures/)."),
    val_fraction: Optional[float] = typer.Option(None, "--val-fraction", min=0.0, max=1.0, help="Share of frames in val (default: sim.val_fraction)."),
    kinds: Optional[str] = typer.Option(None, "--kinds", help="Comma-separated scene kinds: clear_rigid,crowded_rigid,covered,towel_only,empty (default: all, weighted by sim.kind_weights)."),
    preview: Optional[Path] = typer.Option(None, "--preview", readable=False, help="Write a PNG grid (colour | depth | GBD | labels) of the first frames. Without --out, only the preview is made."),
    preview_rows: int = typer.Option(6, "--preview-rows", min=1, max=50, help="Frames in the preview grid."),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, max=64, help="Worker processes (default: 2 on a machine with 2 or more cores)."),
    fixtures: bool = typer.Option(False, "--fixtures", help="Regenerate the committed fixtures (fixtures/*.npz and README.md) instead of a data set."),
    no_noise: bool = typer.Option(False, "--no-noise", help="No depth noise (exact depth)."),
    no_frames: bool = typer.Option(False, "--no-frames", help="Skip frames/*.npz (labels and PNGs only; smaller, faster)."),
    width: Optional[int] = typer.Option(None, "--width", help="Image width (default: sim.image_width)."),
    height: Optional[int] = typer.Option(None, "--height", help="Image height (default: sim.image_height)."),
    tilt_max: Optional[float] = typer.Option(None, "--tilt-max", min=0.0, max=50.0, help="Largest camera tilt from straight down, degrees, at most 50 (default: sim.tilt_deg, or the preset's)."),
    camera: Optional[str] = typer.Option(None, "--camera", help="Camera preset: d415_640 | d435_848 | hd_1280 | wide_640_far | random (default: sim.camera; none: the sim.* camera)."),
    sensor: Optional[str] = typer.Option(None, "--sensor", help="Depth sensor: structured | stereo | ideal (default: sim.sensor, else the camera's own: stereo for presets)."),
    settle: bool = typer.Option(False, "--settle", help="Let each scene settle in MuJoCo first (towels fall and drape as simulated cloth, objects come to rest), then draw it: the tables `mgbt episode` plans on."),
    appearance: Optional[str] = typer.Option(None, "--appearance", help="Looks beyond the plain scenes (colour only, seeded, recorded in data.yaml): real (all) | plain (none, the default) | some of objects,towels,tables,light. See docs/simulator.md#appearance."),
    preview_real: Optional[Path] = typer.Option(None, "--preview-real", readable=False, help="With --preview: also write PREVIEW_vs_real.png, the preview frames' colour beside the colour of the .npz frames in this folder (real cameras')."),
    distractors: int = typer.Option(0, "--distractors", min=0, max=12, help="Up to N objects of none of the classes a frame (bowls, mugs, bottles, fruit, tools, toys), never labelled (default 0: none)."),
    beyond_table: bool = typer.Option(False, "--beyond-table", help="A finite table with its edge, the floor below, walls, a robot's base or a box beside it (table_extent in the scene JSON)."),
    label_towels: bool = typer.Option(False, "--label-towels", help="Label each towel's visible part as a rotated box of class 'towel' (appended to the class list: 6 classes)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Generate synthetic mixed scenes with ground truth (frames, YOLO-OBB and DOTA labels)."""
    from mgbt.app.synth import run

    run(
        config=config,
        overrides=list(set_ or []),
        n=n,
        seed=seed,
        out=out,
        val_fraction=val_fraction,
        kinds=kinds,
        preview=preview,
        preview_rows=preview_rows,
        workers=workers,
        fixtures=fixtures,
        no_noise=no_noise,
        no_frames=no_frames,
        width=width,
        height=height,
        tilt_max=tilt_max,
        camera=camera,
        sensor=sensor,
        settle=settle,
        appearance=appearance,
        preview_real=preview_real,
        distractors=distractors,
        beyond_table=beyond_table,
        label_towels=label_towels,
    )


@app.command()
def train(
    data: List[Path] = typer.Option(..., "--data", readable=False, help="Data set folder: YOLO-OBB / DOTA labels with images + depth/ + K (or stored GBD, mgbt synth), or labelled .npz frames; mgbt data check DIR lists its problems. Repeat to train on several together."),
    out: Path = typer.Option(..., "--out", readable=False, help="Run folder: checkpoints, best.pt, metrics.jsonl, model_card.json."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: train.epochs of the config)."),
    minutes: Optional[float] = typer.Option(None, "--minutes", help="Time budget for the whole run (resumes included)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out (a finished run: only export)."),
    export: Optional[Path] = typer.Option(None, "--export", readable=False, help="Also write the best weights (+ model card) here."),
    init: Optional[Path] = typer.Option(None, "--init", readable=False, help="Start from these weights (fine-tune; e.g. the shipped detector on your own frames) instead of a random network."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    json_out: bool = typer.Option(False, "--json", help="Print the run summary as one JSON object."),
) -> None:
    """Train the rotated-box detector (torchrun --nproc_per_node N -m mgbt train ... for DDP)."""
    from mgbt.app.train import run

    run(
        data=data,
        out=out,
        epochs=epochs,
        minutes=minutes,
        resume=resume,
        export=export,
        init=init,
        config=config,
        overrides=list(set_ or []),
        json_out=json_out,
    )


@app.command("eval")
def eval_(
    data: Optional[Path] = typer.Option(None, "--data", readable=False, help="Data set folder (as for mgbt train; frames, or depth/ + K, run through detect(frame))."),
    split: Optional[str] = typer.Option(None, "--split", help="Split to score (train | val | ... | all; default val, with --cameras all)."),
    detector: Optional[str] = typer.Option(None, "--detector", help="yolo | labels (default: yolo)."),
    weights: Optional[Path] = typer.Option(None, "--weights", readable=False, help="Weights file (default: config / shipped)."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Score only the first N frames."),
    latency_frames: Optional[int] = typer.Option(None, "--latency-frames", min=0, help="Frames timed for the latency figure (default 50; with --cameras 20 per preset)."),
    card: bool = typer.Option(False, "--card", help="Store the metrics in the weights' model card (test_metrics)."),
    choose_thresholds: Optional[str] = typer.Option(None, "--choose-thresholds", help="Also pick each class's score threshold on these frames and print them: precision (the lowest score giving precision >= 0.9), precision=P, or f1 (max F1)."),
    speed: bool = typer.Option(False, "--speed", help="No data: time the detector and a training step (sizes a run)."),
    cameras: bool = typer.Option(False, "--cameras", help="Per camera preset: render --scenes held-out scenes of --seed (or read --data DIR/PRESET) and score each."),
    camera: Optional[str] = typer.Option(None, "--camera", help="With --cameras: only these presets, comma-separated (default: all)."),
    scenes: int = typer.Option(100, "--scenes", help="With --cameras: scenes per preset."),
    seed: int = typer.Option(777, "--seed", help="With --cameras: seed of the held-out scenes."),
    sensor: Optional[str] = typer.Option(None, "--sensor", help="With --cameras: depth sensor for every preset (default: the preset's, stereo)."),
    scale: float = typer.Option(1.0, "--camera-scale", min=0.05, max=1.0, help="With --cameras: shrink every preset's resolution and focal length (quick checks)."),
    settle: bool = typer.Option(False, "--settle", help="With --cameras: let each scene settle in MuJoCo first (towels as simulated cloth), as mgbt synth --settle draws it."),
    average: int = typer.Option(1, "--average", min=1, help="With --cameras: score the mean of N looks of each scene by the still camera (depth noise drawn anew each look), as mgbt plan --average N plans."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Evaluate a detector on a data set (or per camera preset): mAP50 by ArIOU and by rotated IoU, errors, latency."""
    from mgbt.app.eval import run

    run(
        config=config,
        overrides=list(set_ or []),
        data=data,
        split=split,
        detector=detector,
        weights=weights,
        max_frames=max_frames,
        latency_frames=latency_frames,
        card=card,
        choose_thresholds=choose_thresholds,
        speed=speed,
        cameras=cameras,
        camera=camera,
        scenes=scenes,
        seed=seed,
        sensor=sensor,
        scale=scale,
        settle=settle,
        average=average,
        json_out=json_out,
    )


@frame_app.command("pack")
def frame_pack(
    depth: Path = typer.Option(..., "--depth", readable=False, help="Depth image: 16-bit PNG/TIFF (with --depth-scale) or float TIFF/.npy in metres."),
    K: str = typer.Option(..., "--K", help="Intrinsics of the depth image: fx,fy,cx,cy (pixels)."),
    out: Path = typer.Option(..., "--out", "-o", readable=False, help="The frame file to write (.npz)."),
    rgb: Optional[Path] = typer.Option(None, "--rgb", readable=False, help="Colour image aligned to depth (same size)."),
    depth_scale: float = typer.Option(0.001, "--depth-scale", help="Metres per unit of an integer depth image."),
    mask: Optional[Path] = typer.Option(None, "--mask", readable=False, help="Workspace mask (.npy or image, depth's size; nonzero: the robot may act there)."),
) -> None:
    """Pack loose images into one frame file that mgbt plan reads."""
    from mgbt.app.frame import pack

    pack(depth=depth, K=K, out=out, rgb=rgb, depth_scale=depth_scale, mask=mask)


@weights_app.command("export")
def weights_export(
    weights: Path = typer.Argument(..., readable=False, help="A detector weights file (.pt) from mgbt train."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", readable=False, help="The .onnx to write (default: beside the weights, same stem, where detector.runtime auto finds it)."),
) -> None:
    """Export weights to ONNX, for ONNX Runtime (faster on a CPU than torch; needs the onnx package)."""
    from mgbt.app.weights import export

    export(weights, out=out)


@weights_app.command("towel-head")
def weights_towel_head(
    weights: Path = typer.Argument(..., readable=False, help="Detector weights (.pt) without a towel class."),
    data: List[Path] = typer.Option(..., "--data", readable=False, help="Synthetic data set with frames (mgbt synth, not --no-frames) to train on; repeatable."),
    val: List[Path] = typer.Option(..., "--val", readable=False, help="Held-out synthetic data set with frames; repeatable."),
    out: Path = typer.Option(..., "--out", "-o", readable=False, help="The weights to write (+ their .onnx beside them)."),
    epochs: int = typer.Option(12, "--epochs", min=1, help="Epochs over the training frames."),
    seed: int = typer.Option(0, "--seed", help="Seed of the head's init and the batches' order."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Add a towel mask to weights, trained with the network frozen (its boxes stay as they are)."""
    from mgbt.app.weights import towel_head

    towel_head(weights, data=list(data), val=list(val), out=out, epochs=epochs, seed=seed, config=config, overrides=list(set_ or []))


@data_app.command("check")
def data_check(
    data: Path = typer.Argument(..., readable=False, help="Data set folder (as for mgbt train --data)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """List every problem of a data set (one line each on stderr), its class counts, image sizes and depth; exit 2 on problems."""
    from mgbt.app.data import check

    code = check(data, config=config, overrides=list(set_ or []), json_out=json_out)
    if code:
        raise typer.Exit(code)


@app.command()
def bench(
    scenes: int = typer.Option(200, "--scenes", "-n", min=1, help="Number of scenes."),
    seed: int = typer.Option(9000, "--seed", help="Seed of the held-out scenes (frame i is drawn from (seed, i))."),
    detector: Optional[str] = typer.Option(None, "--detector", help="labels | yolo (default: from the config)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", readable=False, help="Write bench.json, bench.md, bench.png, scenes.jsonl here."),
    json_: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    ablations: str = typer.Option("all", "--ablations", help="all | none | a,b,... (axis_aligned, no_exclusion, ...)."),
    kinds: Optional[str] = typer.Option(None, "--kinds", help="Scene kinds, comma-separated (default: all)."),
    data: Optional[Path] = typer.Option(None, "--data", readable=False, help="Read frames (*.npz with scene JSON) instead of generating."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Generate scenes without depth noise."),
    judge: str = typer.Option("geometry", "--judge", help="geometry | physics (execute each plan in MuJoCo) | both."),
    physics_frames: str = typer.Option("settled", "--physics-frames", help="With --judge physics: plan on a frame of the world as the referee holds it (settled) | drawn (the generated frame, its towels unsettled)."),
    average: int = typer.Option(1, "--average", min=1, help="Each generated frame the mean of N looks by the still camera (depth noise drawn anew each look), as mgbt plan --average N plans."),
    camera: Optional[str] = typer.Option(None, "--camera", help="Camera preset of the generated scenes (d415_640 | d435_848 | hd_1280 | wide_640_far | random; its stereo sensor too); default: the training camera."),
) -> None:
    """Benchmark grasp outcomes on held-out synthetic scenes, with the paper's claims as ablations."""
    from mgbt.app.bench import run

    run(
        config=config,
        overrides=list(set_ or []),
        scenes=scenes,
        seed=seed,
        detector=detector,
        out=out,
        json_=json_,
        ablations=ablations,
        kinds=kinds,
        data=data,
        tree=tree,
        no_noise=no_noise,
        judge=judge,
        average=average,
        camera=camera,
        physics_frames=physics_frames,
    )


@app.command()
def episode(
    scenes: int = typer.Option(50, "--scenes", "-n", min=1, help="Number of episodes (scene i of the seed each)."),
    seed: int = typer.Option(9100, "--seed", help="Seed of the held-out scenes (scene i is drawn from (seed, i))."),
    detector: Optional[str] = typer.Option(None, "--detector", help="labels | yolo (default: from the config)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", readable=False, help="Keep each episode's frames, plans and outcomes here."),
    viz: bool = typer.Option(False, "--viz", help="Write a strip of overlays per episode (with --out)."),
    json_: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table."),
    kinds: Optional[str] = typer.Option(None, "--kinds", help="Scene kinds, comma-separated (default: all)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Render frames without depth noise."),
    rerun: Optional[Path] = typer.Option(None, "--rerun", readable=False, help="Write a 3D log (.rrd) of every attempt's plan for the Rerun viewer."),
) -> None:
    """Clear whole tables in closed loop in the MuJoCo simulator: render, plan, execute, take away, repeat."""
    from mgbt.app.episode import run

    run(
        config=config,
        overrides=list(set_ or []),
        scenes=scenes,
        seed=seed,
        detector=detector,
        out=out,
        viz=viz,
        json_=json_,
        kinds=kinds,
        tree=tree,
        no_noise=no_noise,
        rerun=rerun,
    )


@tree_app.command("show")
def tree_show(
    tree: Optional[str] = typer.Option(None, "--tree", help="Behaviour tree file (default: from the config)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    fmt: str = typer.Option("unicode", "--format", "-f", help="unicode | dot | svg | png"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", readable=False, help="Write here (svg/png default: <tree>.<format>)."),
) -> None:
    """Render the behaviour tree (text, graphviz dot, SVG or PNG)."""
    from mgbt.app.tree import show_tree

    show_tree(config, list(set_ or []), tree, fmt, out)


@trace_app.command("show")
def trace_show(
    trace_file: Path = typer.Argument(..., readable=False, help="A trace written by mgbt plan --trace-out."),
    tick: Optional[int] = typer.Option(None, "--tick", help="Only this tick."),
    frame: Optional[str] = typer.Option(None, "--frame", help="Only this frame (traces of several frames)."),
) -> None:
    """Replay a tick trace written by ``mgbt plan --trace-out`` (the same text as --trace)."""
    from mgbt.app.trace import show_trace

    show_trace(trace_file, tick, frame)


def _debug() -> bool:
    return _DEBUG or os.environ.get("MGBT_DEBUG", "").strip() not in ("", "0")


_TERMINATED = [False]  # a SIGTERM arrived (the exit says so: 143, not Ctrl-C's 130)


def _on_sigterm(signum, frame) -> None:
    """SIGTERM (a process manager, ``timeout``, a batch scheduler) is raised as Ctrl-C is, so
    every interrupt path runs -- a training run writes its checkpoint, ``mgbt synth`` stops its
    worker processes -- instead of the process dying mid-write and its workers printing
    broken-pipe tracebacks."""
    _TERMINATED[0] = True
    raise KeyboardInterrupt


def _interrupted() -> None:
    terminated = _TERMINATED[0]
    typer.echo("mgbt: terminated" if terminated else "mgbt: interrupted", err=True)
    sys.exit(143 if terminated else 130)  # 128 + the signal, as a shell reports it


def main() -> None:
    """Console entry point: every error is one line on stderr.

    click (inside typer) already turns usage errors into exit code 2 and handles
    ``typer.Exit``; what reaches us here is our own :class:`MgbtError` (a problem with
    the input: exit code 2), an ``OSError`` (the file system refused: a file named, exit
    code 2), or a bug: ``mgbt: internal error (a bug, please report): <type>: <message>``
    and exit code 1. With ``--debug`` or ``MGBT_DEBUG=1`` the traceback comes first.
    """
    import signal
    import traceback

    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError):  # not the main thread (an embedding program): its own handling stands
        pass
    try:
        app()
    except MgbtError as exc:
        if _debug():
            traceback.print_exc()
        typer.echo(f"mgbt: error: {printable(str(exc))}", err=True)
        sys.exit(EXIT_USAGE)
    except SystemExit as exc:
        if exc.code == 130:  # typer's answer to a KeyboardInterrupt (Ctrl-C, or SIGTERM above)
            _interrupted()
        raise
    except KeyboardInterrupt:
        _interrupted()
    except BrokenPipeError:  # `mgbt plan dir | head`: the reader left; nothing to report
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except OSError:
            pass
        sys.exit(141)  # 128 + SIGPIPE, as a shell reports it
    except (OSError, MemoryError) as exc:  # a file that cannot be read or written, a full disk
        if _debug():
            traceback.print_exc()
        if isinstance(exc, MemoryError):
            what = "out of memory"
        else:
            what = exc.strerror or one_line(exc, 400) or type(exc).__name__
            where = f"{printable(str(exc.filename))}" if exc.filename is not None else type(exc).__name__
            what = f"{where}: {what}"
        typer.echo(f"mgbt: error: {what}", err=True)
        sys.exit(EXIT_USAGE)
    except Exception as exc:  # noqa: BLE001 - a bug: one line that says so, the traceback on request
        debug = _debug()
        if debug:
            traceback.print_exc()
        hint = "" if debug else " — run with --debug for the traceback"
        typer.echo(f"mgbt: internal error (a bug, please report): {type(exc).__name__}: {one_line(exc, 400)}{hint}", err=True)
        sys.exit(EXIT_BUG)
