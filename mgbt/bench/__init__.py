"""``mgbt bench``: plan held-out synthetic scenes, judge every plan, and measure the paper's claims.

For each scene (generated in memory by seed, or read from ``--data``) the normal pipeline
plans it (:class:`mgbt.executive.runner.Planner`), the judge (:mod:`mgbt.sim.judge`) decides
the outcome on the scene's ground truth, and then every ablation plans and is judged on
**the same scene in the same run**. Scenes are generated one at a time and dropped after
all variants have planned them, so memory stays flat for any N.

Held-out scenes: frame ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])``,
as ``mgbt synth`` draws its data sets; the detector is trained on other seeds, so the default
seed (9000) gives scenes no detector has seen.

The ablations (:data:`ABLATIONS`), each a change of config, tree or detector, listed as data
in one table (:data:`mgbt.bench.variants.VARIANTS`):

==================== ==================================================================
``axis_aligned``      detections replaced by their upright enclosing boxes (paper Fig. 2)
``no_exclusion``      ``towel.exclusion=false``: towel grasps ignore the covered shapes
``no_collision_test`` ``rigid.collision_test=false``: the first sample is always taken
``no_rotate90``       the tree without its ``rigid_rotated`` branch (first solution)
``no_push``           the tree without its ``push`` branch (second solution)
``fixed_opening``     ``rigid.fixed_opening_m`` = ``gripper.max_opening_m`` instead of 1.5 w_r
``learned_detector``  the learned rotated-box detector (``detector.kind=yolo``)
``rgb_input``         the learned detector on RGB instead of Green-Blue-Depth
``paper_angles``      the learned detector with the paper's fixed anchor angles (eq. 1)
==================== ==================================================================

A row that cannot run (no weights for the learned detector, a tree without the branch)
reports ``{"unavailable": "<reason>"}`` instead of figures.

The package, by job:

=========================== ==========================================================
:mod:`mgbt.bench.variants`   the table of rows, the tree surgery, the planners built from it
:mod:`mgbt.bench.scenes`     held-out scenes generated in memory, or read from ``--data``
:mod:`mgbt.bench.run`        every variant on every scene, judged; the report dict
:mod:`mgbt.bench.claims`     one variant's figures, and whether each ablation shows its claim
:mod:`mgbt.bench.report`     Markdown, rich tables, the chart, the files of ``--out``
:mod:`mgbt.bench.cameras`    detector scores per camera preset (``mgbt eval --cameras``)
=========================== ==========================================================

Latency per frame, from the plan's ``timing_ms``: ``detect`` (the detector), ``plan``
(everything else: table fit, lifting, the tree and the geometry = ``total - detect``) and
``total`` (the whole run, as the runner measured it, at least the wall time of
``Planner.run``).
"""

from mgbt.bench.claims import CLAIMS, KIND_ORDER, PHYSICS_METRICS, failure_names, summarise
from mgbt.bench.report import public_report, render_markdown, render_rich, write_chart, write_outputs
from mgbt.bench.run import JUDGES, SCHEMA, BenchOptions, Record, agreement, judge_models, parse_list, run_bench
from mgbt.bench.scenes import Scene, generate_scenes, read_scenes, synth_options
from mgbt.bench.variants import ABLATIONS, VARIANTS, Variant, VariantSpec, make_variants, tree_without

__all__ = [
    "ABLATIONS",
    "VARIANTS",
    "CLAIMS",
    "KIND_ORDER",
    "PHYSICS_METRICS",
    "SCHEMA",
    "JUDGES",
    "BenchOptions",
    "Record",
    "Scene",
    "Variant",
    "VariantSpec",
    "make_variants",
    "tree_without",
    "generate_scenes",
    "read_scenes",
    "synth_options",
    "judge_models",
    "run_bench",
    "agreement",
    "failure_names",
    "summarise",
    "render_markdown",
    "render_rich",
    "write_chart",
    "public_report",
    "write_outputs",
    "parse_list",
]
