"""The configuration's schema: one pydantic model a section (the paper's thresholds, the gripper,
the detector, training, the simulator, the server), each frozen, with unknown keys, wrong types
and out-of-range values refused.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from mgbt.config.base import _Section
from mgbt.config.hand import GripperConfig, HandModel  # noqa: F401 (a section of the schema, re-exported)


class ClassSpec(_Section):
    """One detection class. ``covered`` marks the paper's "specific objects" (sob); ``cloth``
    a towel class: its detections are evidence of cloth where they lie, never a rigid target
    or an obstacle (towels are seen, not assumed: docs/cameras.md#towels-seen-not-assumed)."""

    name: str = Field(min_length=1)
    covered: bool = False
    shape: Literal["box", "cylinder"] = "box"
    cloth: bool = False

    @model_validator(mode="after")
    def _cloth_is_not_covered(self) -> "ClassSpec":
        if self.cloth and self.covered:
            raise ValueError(f"class {self.name!r}: a cloth class is the towel itself, not a shape it covers (covered: false)")
        return self


def _px_per_m_range(v, top: float, expected: str):
    """A ``[lo, hi]`` pixels-per-metre range key's check (None passes): 0 < lo <= hi < top."""
    if v is not None and not (0 < v[0] <= v[1] < top):
        raise ValueError(f"expected {expected}, 0 < lo <= hi")
    return v


def _default_classes() -> list[ClassSpec]:
    return [
        ClassSpec(name="toothpaste", covered=False, shape="box"),
        ClassSpec(name="box", covered=False, shape="box"),
        ClassSpec(name="can", covered=False, shape="cylinder"),
        ClassSpec(name="covered_rectangle", covered=True, shape="box"),
        ClassSpec(name="covered_cylinder", covered=True, shape="cylinder"),
    ]


class TableConfig(_Section):
    """Table plane by RANSAC (docs/conventions.md#table-plane: found in the data, never assumed)."""

    ransac_distance_m: float = Field(0.004, gt=0, le=0.1)
    ransac_iterations: int = Field(200, ge=10, le=100000)
    sample_points: int = Field(5000, ge=100)
    above_table_m: float = Field(0.006, ge=0, le=0.2)  # points higher than this are "above the table"
    # ... or higher than this many standard deviations of the table's own depth noise, when that
    # is more (measured per frame below the plane, where only noise lies): a stereo camera a
    # metre off reads the table +-2-3.5 mm, and 6 mm would let thousands of table points rise. None: off.
    above_table_noise_sigmas: float | None = Field(3.5, gt=0, le=20)
    seed: int = 0
    # a fitted plane holding fewer of the readings (within ransac_distance_m) is no table: depth of
    # something else (a wall, noise); the plan is then `none`. Synthetic tables of every preset, covered or settled: >= 0.59.
    min_inlier_fraction: float = Field(0.1, ge=0, le=1)
    # The table is the nearest of the parallel planes in view: a plane parallel to the dominant
    # one, this much nearer the camera and holding nearer_plane_share of its inliers, is the
    # table (a tilted view whose floor outsizes the table top). None: the dominant plane.
    nearer_plane_gap_m: float | None = Field(0.2, gt=0, le=10)
    nearer_plane_share: float = Field(0.3, gt=0, le=1)
    # The point counts (C_T, lift.min_points, towel.wrinkle.min_points) hold for a camera whose
    # table shows at this many image pixels per metre (where the optical axis meets it); a frame
    # outside the range scales them by (its px/m / the nearest end)^2. None: fixed counts.
    reference_px_per_m: tuple[float, float] | None = (660.0, 1040.0)

    @field_validator("reference_px_per_m")
    @classmethod
    def _reference_ok(cls, v):
        return _px_per_m_range(v, 1e6, "null or [lo, hi] pixels per metre")


class LiftConfig(_Section):
    """Mapping a 2D rotated box to its 3D points and 3D rotated box (paper §III-C)."""

    trim_quantile: float = Field(0.02, ge=0, lt=0.5)  # drop stray points of neighbours
    min_points: int = Field(30, ge=1)
    box_shrink: float = Field(1.0, gt=0, le=2.0)  # scale the 2D box before selecting points
    # (not in the paper) when fewer than this share of the box's pixels read above the table
    # (a dark or shiny object's stereo holes), the footprint is the 2D box cast onto the table,
    # not the few points'; None: always the points' (the paper)
    min_box_coverage: float | None = Field(0.3, ge=0, le=1)
    # (not in the paper) along the main or the minor axis, when the 2D box's centre cast onto
    # the plane at half the object's height lies further than this from the points' centre,
    # the box's is the centre there and the extent grows to keep every point inside (the points
    # of a lying can lean to the side the camera sees); None: always the points' (the paper)
    box_centre_tolerance_m: float | None = Field(0.003, ge=0, le=1)
    # (not in the paper) uncovered classes: points whose (u, v) lie outside the 2D box cast onto
    # the table and the object's top plane (a cylinder: its axis height), grown by this plus one
    # pixel at the object's depth, are a touching neighbour's (a slanted view's box holds a strip
    # of it); assumes the box outlines the whole object, as mgbt's labels and detector do.
    # None: keep every point in the box (the paper; the default: docs/results.md, *A touching
    # neighbour seen through a slanted box*)
    box_cast_tolerance_m: float | None = Field(None, ge=0, le=1)


class RigidConfig(_Section):
    """Rigid grasps by PCA with finger-box collision counting (paper §III-C, §IV-C)."""

    collision_threshold: int = Field(60, ge=0)  # C_T: a finger box with <= C_T points is free
    # (not in the paper) N(.) also counts this per pixel without a depth reading whose ray
    # crosses the finger box (a stereo camera's holes along objects' edges); 0: points only
    hole_weight: float = Field(0.5, ge=0, le=10)
    # ... faded with the view: full within [0] degrees of the table normal at the object, 0 from [1] on
    hole_fade_deg: tuple[float, float] | None = (40.0, 60.0)
    opening_factor: float = Field(1.5, gt=0)  # opening = 1.5 w_r
    sample_offset: float = Field(0.3, ge=0, le=0.5)  # samples at P_c and P_c +- 0.3 h_r
    rotated_opening_factor: float = Field(1.2, gt=0)  # rotate-90: opening = 1.2 h_r
    depth_fraction: float = Field(0.5, ge=0, le=1)  # grasp this fraction of the height below the top
    table_clearance_m: float = Field(0.005, ge=0, le=0.1)  # fingertips stay this far above the table
    fixed_opening_m: float | None = Field(None, ge=0.001)  # ablation: a fixed opening instead of 1.5 w_r
    collision_test: bool = True  # ablation: off = the first sample is always taken
    # (grasping issue) rotate-90 samples: 1 = P_c only (the paper); 3 = also P_c -+ offset * w_r
    # along the width axis
    rotated_samples: int = Field(1, ge=1, le=3)
    # (not in the paper) an opening over the gripper's limit becomes the limit when the object
    # (w_r, rotated h_r) plus min_clearance_m on each side fits; false = the paper: over the limit
    clamp_opening: bool = True
    min_clearance_m: float = Field(0.005, ge=0, le=0.1)  # per side, for clamp_opening (5 mm: a 75 mm box fits 85 mm)
    # (not in the paper) a grasp whose hand body would meet a taller neighbour rises until the
    # body clears it, keeping at least this much of the object's height between the pads
    min_grip_depth_m: float = Field(0.015, ge=0, le=0.2)
    # beyond the paper: a candidate whose 2D box holds two other detections (this share of
    # each one's area inside it) is two objects under one box, not grasped; null = off
    straddle_inside: float | None = Field(0.6, gt=0, le=1)


class WrinkleConfig(_Section):
    """Wrinkle (ridge) detection on the towel surface (paper §III-C, ref. [wang2019picking])."""

    grid_m: float = Field(0.004, gt=0, le=0.05)  # height-map cell size
    smooth_m: float = Field(0.025, gt=0, le=0.5)  # scale of the local surface a ridge stands above
    min_prominence_m: float = Field(0.003, ge=0, le=0.1)
    min_points: int = Field(40, ge=1)
    max_wrinkles: int = Field(10, ge=1)


class ClothConfig(_Section):
    """Towels seen, not assumed (mgbt/grasping/segments.py): when an above-table region is cloth."""

    cell_m: float = Field(0.005, gt=0, le=0.1)  # segment grid cell
    min_area_m2: float = Field(0.01, ge=0, le=100)  # wide: this much footprint outside covered shapes
    max_median_height_m: float = Field(0.03, gt=0, le=1)  # thin: median height at most this
    max_height_ratio: float = Field(0.3, gt=0, le=10)  # ... and its height at most this share of its width (a sheet)
    edge_rise_m: float = Field(0.008, ge=0, le=0.5)  # a low rim cell: at most this above the above-table height
    edge_top_fraction: float = Field(0.6, ge=0, le=1)  # ... or at most this share of the region's height
    min_low_edge_share: float = Field(0.6, ge=0, le=1)  # ... and this share of the rim by the bare table is low
    max_hole_share: float = Field(0.25, ge=0, le=1)  # no ring: enclosed bare table at most this share
    flat_towel_ridges: bool = True  # no cloth region, and only thin low-rimmed ridges above the table: a towel lying flat
    min_ridge_area_m2: float = Field(0.0005, ge=0, le=100)  # ... one of them at least this wide
    on_towel_share: float = Field(0.5, ge=0, le=1)  # a detection with this share of its points on cloth lies on the towel
    object_rise_m: float | None = Field(0.03, ge=0, le=1)  # ... and is an object on it when its top stands this far above the cloth (null: never)
    detected_share: float | None = Field(0.5, gt=0, le=1)  # a thin region with this share of its points in towel-class boxes is cloth (null: geometry only)


class PinchConfig(_Section):
    """Where a towel pinch's pads land (not in the paper; mgbt/grasping/pinch.py): beyond the fold's feet."""

    fit: bool = False  # size each pinch to its fold's feet; false = the paper: g_w at the crest, press_depth_m into it
    foot_share: float = Field(0.3, gt=0, lt=1)  # a foot: where the cloth has fallen to this share of the fold's rise
    clearance_m: float = Field(0.006, ge=0, le=0.05)  # each pad's inner face lands this far beyond a foot
    press_m: float = Field(0.002, ge=0, le=0.05)  # fingertips this far below the lower foot (where the guarded descent begins)
    guard_m: float = Field(0.03, ge=0, le=0.1)  # the plan's press_m: the guarded descent presses on at most this far below the fingertips
    peel_deg: float = Field(0.0, ge=-60, le=60)  # the plan's lift_axis: tilted this far from the table normal, away from the nearest
    peel_reach_m: float = Field(0.15, gt=0, le=1)  # ... excluded region within this (negative: toward it); 0 deg: straight up
    max_pad_rest_m: float | None = Field(None, gt=0, le=0.5)  # no pinch whose pad would come down on cloth this high (over a hidden object); None: off
    closing_speed_mps: float | None = Field(None, gt=0, le=2)  # the plan's closing_speed_mps: each finger closes at this speed; None: the hand's
    near_reach_m: float | None = Field(None, gt=0, le=10)  # fit: a pinch this close to a region of near_kinds (centre to footprint) is ...
    near_max_opening_m: float = Field(0.04, ge=0.001, le=0.5)  # ... opened at most this (near_mode cap) or made the paper's (near_mode paper)
    near_mode: Literal["cap", "paper"] = "cap"  # cap: the fitted centre and height, the opening capped; paper: g_w at the crest
    near_kinds: list[Literal["covered", "rigid"]] = Field(default_factory=lambda: ["covered"])  # which excluded regions count
    prefer_far_m: float | None = Field(None, gt=0, le=10)  # wrinkles whose pinch lies this far from every region of near_kinds are tried first; None: by score
    free_closing_speed_mps: float | None = Field(None, gt=0, le=2)  # closing speed where no region of near_kinds is excluded at all (towel-only); None: closing_speed_mps


class TowelConfig(_Section):
    """Towel grasps on wrinkles, covered objects excluded (paper §III-C, §IV-B)."""

    opening_m: float = Field(0.030, ge=0.001)  # g_w; under 1 mm is no grasp (and prints as 0)
    rigid_expand: float = Field(1.5, gt=0)  # C'(rob): rigid boxes grown 1.5x in w and h
    covered_expand: float = Field(1.0, gt=0)  # C(sob): covered boxes as detected
    exclusion_margin_m: float = Field(0.02, ge=0)  # never grasp a wrinkle this close to an excluded region
    press_depth_m: float = Field(0.01, ge=0, le=0.1)  # grasp point this far into the cloth
    exclusion: bool = True  # ablation: off = grasp wrinkles anywhere
    # (grasping issue) no ridge found: "highest" = grasp the highest free patch, "none" = no grasp
    fallback: Literal["highest", "none"] = "highest"
    # not in the paper: a pinch whose hand body V(P) holds more than C_T points (a tall object
    # beside the fold, under the body) is rejected, as a rigid grasp's is
    body_check: bool = True
    wrinkle: WrinkleConfig = WrinkleConfig()
    cloth: ClothConfig = ClothConfig()
    pinch: PinchConfig = PinchConfig()


class WorkspaceConfig(_Section):
    """Where the planner may act (mgbt/grasping/workspace.py): the table's extent and the user's region."""

    table_extent: bool = True  # bounded by the table top the plane fit finds (its inliers' hull)
    margin_m: float = Field(0.02, ge=0, le=1)  # ... grown by this
    polygon_px: list[tuple[float, float]] | None = None  # only inside this image polygon [[x, y], ...]
    mask: str | None = None  # only where this mask image (PNG / NPY, the depth's size) is nonzero
    box_base: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None  # [[lo], [hi]], base frame

    @field_validator("polygon_px")
    @classmethod
    def _polygon_ok(cls, v):
        if v is not None and len(v) < 3:
            raise ValueError("a polygon needs at least 3 points")
        return v

    @field_validator("box_base")
    @classmethod
    def _box_ok(cls, v):
        if v is not None and not all(a < b for a, b in zip(v[0], v[1])):
            raise ValueError("box_base: every lower corner coordinate must be below the upper one")
        return v


class UnknownConfig(_Section):
    """Objects no detection explains (mgbt/grasping/perceive.py): obstacles and candidates."""

    enabled: bool = True  # false: only detected objects are grasped (the paper)
    min_height_m: float = Field(0.015, ge=0, le=1)  # stands at least this high (95th percentile)
    min_area_m2: float = Field(0.0006, ge=0, le=100)  # footprint at least this
    box_margin_px: int = Field(3, ge=0, le=100)  # a detection explains the points this close to its 2D box
    min_rise_m: float = Field(0.008, ge=0, le=1)  # ... and stands this far above the height at which points count as above the table
    wide_detections_explain: bool = False  # a detection whose points span more than the hand opens across both axes explains none
    # an unknown part wider than the hand on both axes is split where its cells stand this
    # much higher step by step, into the tops that stand apart (things side by side, a can in
    # a bowl); null: kept whole
    split_step_m: float | None = Field(0.01, gt=0, le=0.5)


class DetectionCheckConfig(_Section):
    """What the planner asks of a detection before acting on it (mgbt/grasping/perceive.py)."""

    max_bare_table_share: float | None = Field(0.7, ge=0, le=1)  # a box whose pixels read the bare table this often holds nothing: ignored | null: off
    # a covered shape with no towel around it: "object" = the detector is wrong about the
    # towel, not about the object standing there (a rigid object of the class's shape);
    # "ignored" = left alone (its points still unexplained: an unknown object's, if any)
    covered_without_towel: Literal["object", "ignored"] = "object"


class PushConfig(_Section):
    """Push fallback (paper §IV-C, "the second solution")."""

    start_offset: float = Field(0.5, gt=0)  # placement paper: P_start = P_c + n 0.5 h_r, P_end = P_c
    direction: Literal["main_axis", "away_from_neighbour"] = "main_axis"
    # (not in the paper) where the pusher (the closed fingers) goes: "executable" = behind the
    # object, clear of it and of the table, checked free (mgbt/grasping/push.py); "paper" = the
    # paper's points, unchecked (the centre of the fingers on the end face: they land on the object)
    placement: Literal["executable", "paper"] = "executable"
    clearance_m: float = Field(0.01, ge=0, le=0.1)  # executable: gap pusher face - object face at the start
    table_clearance_m: float = Field(0.005, ge=0, le=0.1)  # executable: fingertips at least this far above the table
    height_fraction: float = Field(0.5, ge=0, le=1)  # executable: fingertip height = this share of the object's top


class DetectorConfig(_Section):
    """Rotated-box detector (paper §III-B, §IV-A)."""

    kind: Literal["yolo", "labels"] = "yolo"  # the weights shipped in resources/weights
    weights: str | None = None  # None: the weights shipped with the package
    input: Literal["gbd", "rgb", "rgbd"] = "gbd"  # Green-Blue-Depth, as the paper
    angle_mode: Literal["regress", "paper"] = "regress"
    anchor_angles_deg: list[float] = Field(default_factory=lambda: [10.0 + 20.0 * i for i in range(9)])
    image_size: int = Field(320, ge=32, le=2048)
    score_threshold: float = Field(0.3, ge=0, le=1)
    # per class: the score a detection of that class needs instead of score_threshold (a map
    # by class name, classes it omits keeping score_threshold, or one value per class in
    # order); null: score_threshold for all. `mgbt eval --choose-thresholds` picks them.
    class_score_thresholds: dict[str, float] | list[float] | None = None
    nms_threshold: float = Field(0.45, ge=0, le=1)  # rotated NMS by ArIOU (YOLOv3: 0.45)
    nms_metric: Literal["ariou", "iou"] = "ariou"
    num_threads: int = Field(2, ge=1, le=256)
    # Where the network runs (perception/runtime.py): auto = ONNX Runtime when an export that
    # matches the weights lies beside them (the shipped weights have one), else torch.
    runtime: Literal["auto", "openvino", "onnx", "torch"] = "auto"
    depth_range_m: float = Field(0.15, gt=0, le=2.0)  # height above the table mapped to the depth channel
    fill_holes_px: int = Field(0, ge=0, le=64)  # depth channel: holes inside objects filled from their rim, this many steps (0: off)
    # Network size and anchors (mgbt/perception/model.py, anchors.py). Weights files carry
    # their own architecture; these fields shape what ``mgbt train`` builds.
    width_multiple: float = Field(0.25, gt=0, le=2.0)  # x YOLOv3's channels (32 ... 1024)
    depth_multiple: float = Field(0.33, gt=0, le=2.0)  # x YOLOv3's residual blocks (1, 2, 8, 8, 4)
    strides: list[int] = Field(default_factory=lambda: [8, 16, 32])  # detection scales
    anchors_per_scale: int = Field(3, ge=1, le=9)  # k-means sizes per scale (paper: 9 in all)
    # k-means sizes of the cloth classes' boxes alone, appended at the coarsest stride (a towel
    # is 2-4x the largest object); 0 or no cloth class: none (anchors.py with_cloth_sizes)
    cloth_anchors: int = Field(0, ge=0, le=3)
    angle_residual_deg: float = Field(15.0, gt=0, le=90)  # regress mode: |b_theta - p_theta| bound
    # Which grid cells predict a box (encode.py): centre = the paper's eq. 1 (the cell holding
    # the centre); neighbours = also the two nearest neighbouring cells (YOLOv5's assignment).
    cells: Literal["centre", "neighbours"] = "centre"
    max_detections: int = Field(100, ge=1, le=10000)  # per frame, after NMS
    # a candidate may stand for every class it scores score_threshold in (encode.postprocess)
    multi_label: bool = False
    rect: bool = True  # inference: pad the short side only to a multiple of the largest stride
    # Cameras other than the training one: letterbox so that the table reaches the network at
    # this many pixels per metre (the training frames' range); frames in range keep image_size.
    # auto: the range the weights record (their metadata, else their model card); none: off.
    scale_range_px_per_m: Literal["auto"] | tuple[float, float] | None = "auto"
    max_image_size: int = Field(1280, ge=32, le=4096)  # the long side never grows past this
    # where in the range a frame outside it is brought: the nearest end, or the middle (at
    # most scale_max_resample x the image's own pixels, else the bottom end): encode.py metric_size
    scale_target: Literal["nearest", "middle"] = "middle"
    scale_max_resample: float = Field(0.8, gt=0, le=4.0)  # middle: at most this times the image's own pixels
    # Where a frame's table scale is measured: where the optical axis meets the table, or at
    # the centre of the rectangle holding the objects (crop_* thresholds; a tilted wide view's
    # objects can sit where the table is half the axis's px/m). auto: what the weights record
    # (mgbt train records it; weights that do not say: axis). Training sizes its frames the same way.
    scale_at: Literal["auto", "axis", "objects"] = "auto"
    # The network sees only the rectangle holding what stands above the table (and sizeable
    # depth holes), grown by a margin: perception/inputs.py ObjectCrop. Off: the whole frame.
    crop_to_objects: bool = True
    crop_min_height_m: float = Field(0.01, gt=0, le=0.5)  # above the table from this height
    crop_min_size_m: float = Field(0.02, ge=0, le=0.5)  # smaller connected regions are noise
    crop_min_hole_m: float = Field(0.04, ge=0, le=0.5)  # depth holes count from this size (a dark object)
    crop_margin_m: float = Field(0.05, ge=0, le=2.0)  # grown this far on every side
    # rectangles apart run the network one window each, unless together they cover more than
    # this share of their bounding window (then that window, one call); 0: always one window
    crop_split_share: float = Field(0.8, ge=0, le=1.0)
    # windows apart each letterboxed at the table's px/m at their own centre (a tilted wide view's
    # far objects reach the network at the scale it learned); false: the frame's one scale.
    # Measured (300 scenes a preset): mAP50 +0.002 on average for ~5 ms, so off.
    crop_window_scale: bool = False
    # Weights with a towel mask (mgbt weights towel-head): a pixel is towel at this probability,
    # a towel each connected part of at least this share of the image (within the windows the
    # network runs on: crop_to_objects).
    towel_mask_threshold: float = Field(0.5, gt=0, lt=1)
    towel_min_area_share: float = Field(0.002, ge=0, le=1)

    @field_validator("scale_range_px_per_m")
    @classmethod
    def _scale_range_ok(cls, v):
        return v if not isinstance(v, tuple) else _px_per_m_range(v, 1e5, "auto, null or [lo, hi] network pixels per metre")

    @field_validator("class_score_thresholds")
    @classmethod
    def _class_thresholds_ok(cls, v):
        vals = list(v.values()) if isinstance(v, dict) else (v or [])
        if any(not 0 <= float(t) <= 1 for t in vals):
            raise ValueError("scores lie in [0, 1]")
        return v

    @field_validator("strides")
    @classmethod
    def _strides_ok(cls, v: list[int]) -> list[int]:
        if not v or len(v) > 3 or any(s not in (8, 16, 32) for s in v) or sorted(set(v)) != list(v):
            raise ValueError("strides: 1 to 3 of 8, 16, 32, increasing")
        return v

    @field_validator("anchor_angles_deg")
    @classmethod
    def _angles_in_range(cls, v: list[float]) -> list[float]:
        if not v:
            raise ValueError("needs at least one angle")
        for a in v:
            if not 0 <= a < 180:
                raise ValueError(f"angle {a} is outside [0, 180)")
        return v


class TrainConfig(_Section):
    """Detector training (``mgbt train``, mgbt/perception/train.py)."""

    epochs: int = Field(40, ge=0, le=100000)
    batch_size: int = Field(8, ge=1, le=1024)  # per process (DDP: per rank)
    lr: float = Field(0.002, gt=0, le=1)  # AdamW peak learning rate
    weight_decay: float = Field(0.05, ge=0, le=1)  # conv/linear weights only
    warmup_steps: int = Field(300, ge=0)
    final_lr_fraction: float = Field(0.05, ge=0, le=1)  # cosine decay to this share of lr
    ema_decay: float = Field(0.999, ge=0, lt=1)  # weights EMA, ramped in; evaluated and shipped
    grad_clip: float = Field(10.0, gt=0)
    bn_momentum: float = Field(0.03, gt=0, le=1)  # BatchNorm running-statistics momentum
    seed: int = 0
    num_threads: int | None = Field(None, ge=1, le=256)  # None: detector.num_threads
    workers: int = Field(0, ge=0, le=64)  # DataLoader worker processes
    cache: bool = True  # hold the letterboxed images in memory
    # Forward pass in bfloat16 (torch autocast; weights, loss and optimiser stay float32) and
    # channels-last activations. auto: bf16 where the CPU has bf16 matrix units (AMX or
    # AVX512-BF16) or a CUDA device supports it, else fp32. 1.7x the steps a minute of the
    # float32 loop on the 2-core Xeon here; recorded in the weights' card.
    precision: Literal["auto", "bf16", "fp32"] = "auto"
    # torch.compile the network for training (needs a C++ compiler; about 90 s to compile
    # on the first step; with bf16, 2.0x the float32 loop's steps a minute here). Off in
    # tests and short runs.
    compile: bool = False
    # Matching ground truth to anchors by ArIOU of the centred shapes (paper eq. 2).
    match_threshold: float = Field(0.5, ge=0, le=1)  # + best anchor of each box
    ignore_threshold: float = Field(0.5, ge=0, le=1)  # YOLOv3: a non-positive prediction this good gets no objectness loss
    # Loss weights (YOLOv3: sum of squared errors on the box, BCE objectness and classes).
    box_weight: float = Field(1.0, ge=0)
    angle_weight: float = Field(1.0, ge=0)
    obj_weight: float = Field(1.0, ge=0)
    noobj_weight: float = Field(1.0, ge=0)
    cls_weight: float = Field(1.0, ge=0)
    probiou_weight: float = Field(0.0, ge=0)  # beyond the paper: 1 - ProbIoU per positive (loss.py); 0: off
    objectness_iou: float = Field(0.0, ge=0, le=1)  # beyond the paper: positives' objectness target (1 - r) + r ProbIoU (loss.py); 0: 1
    # Augmentation (boxes follow every transform exactly).
    flip: float = Field(0.5, ge=0, le=1)  # probability of each of the two flips
    rot90: bool = True  # random quarter turns
    scale: float = Field(0.15, ge=0, lt=1)  # zoom in 1 +- scale
    shift: float = Field(0.08, ge=0, lt=1)  # shift up to this share of the image size
    depth_noise: float = Field(3.0, ge=0, le=64)  # max std of Gaussian noise on the depth channel (levels)
    depth_shift: float = Field(4.0, ge=0, le=64)  # table-plane error: offset and tilt of the depth channel (levels)
    colour_jitter: float = Field(0.2, ge=0, lt=1)  # gain and offset on the colour channels
    # Hold the training frames to this many network pixels per metre of table (as the detector
    # holds other cameras: detector.scale_range_px_per_m), and record it in the weights; frames
    # with depth and K only. None: each frame's long side to detector.image_size, and the
    # weights record the range those frames span.
    scale_range_px_per_m: tuple[float, float] | None = None
    # Beyond the paper: with scale_range_px_per_m set, draw each frame's zoom so that its
    # table reaches the network at a px/m log-uniform over that range (every camera's frames at
    # every scale the detector holds frames to) instead of 1 +- scale around where it was held.
    metric_zoom: bool = False
    # share of training samples shown as the detector shows a magnified window apart
    # (detector.crop_window_scale): area-downsampled by up to magnify_blur_max, linearly upsampled back
    magnify_blur: float = Field(0.0, ge=0, le=1)
    magnify_blur_max: float = Field(2.5, ge=1, le=8)
    # Held-out evaluation each epoch.
    val_max_frames: int = Field(200, ge=0)  # 0: all of the val split
    eval_score_threshold: float = Field(0.01, ge=0, le=1)  # scores kept for the precision-recall curve
    # AP over every class a candidate reaches eval_score_threshold in, not only its best
    # (YOLOv5's and Ultralytics' validation); planning keeps detector.multi_label
    eval_multi_label: bool = True

    @field_validator("scale_range_px_per_m")
    @classmethod
    def _scale_range_ok(cls, v):
        return _px_per_m_range(v, 1e5, "null or [lo, hi] network pixels per metre")


class PlannerConfig(_Section):
    """The behaviour tree and its bounds."""

    tree: str = "mixed_grasp.xml"  # a path, or a name in the package's trees/
    max_ticks: int = Field(500, ge=1, le=100000)


class SimConfig(_Section):
    """Synthetic scenes (mgbt synth)."""

    # An object a towel lies over is labelled covered_* when it shows at most this share of itself;
    # 1.0 = any object partly under a towel (grasping it would drag the cloth along, paper §I).
    covered_visible_fraction: float = Field(1.0, ge=0, le=1)
    image_width: int = Field(640, ge=64, le=4096)  # rendered image size, pixels
    image_height: int = Field(480, ge=64, le=4096)
    focal_px: float = Field(600.0, gt=0)  # fx = fy about this, jittered by focal_jitter
    focal_jitter: float = Field(0.03, ge=0, le=0.3)  # relative
    camera_height_m: list[float] = Field(default_factory=lambda: [0.6, 0.8])  # camera above the table [min, max]
    tilt_deg: list[float] = Field(default_factory=lambda: [0.0, 25.0])  # from straight down [min, max], at most 50 (docs/conventions.md#table-plane)
    kind_weights: dict[str, float] = Field(
        default_factory=lambda: {
            "clear_rigid": 0.30,
            "crowded_rigid": 0.25,
            "covered": 0.30,
            "towel_only": 0.10,
            "empty": 0.05,
        }
    )  # how often each scene kind is drawn
    hard_case_fraction: float = Field(0.15, ge=0, le=1)  # white objects, white table, white towel
    # a towel's long side is drawn in this range (m), its short side that times towel_aspect
    # (kept in the range): napkins by default; real hand and bath towels reach 0.5-1.4 m
    towel_size_m: tuple[float, float] = (0.25, 0.40)
    towel_aspect: tuple[float, float] = (0.75, 1.0)

    @field_validator("towel_size_m", "towel_aspect")
    @classmethod
    def _range_ok(cls, v):
        if not 0 < v[0] <= v[1] or v[1] > 3.0:
            raise ValueError(f"expected [lo, hi] with 0 < lo <= hi <= 3, got {list(v)}")
        return v
    depth_noise: bool = True  # structured-light noise, dropouts, 1 mm quantisation
    val_fraction: float = Field(0.1, ge=0, le=1)  # share of frames in the val split
    towel_cell_m: float = Field(0.0025, ge=0.001, le=0.01)  # towel height-field grid
    # A camera preset (mgbt/sim/cameras.py: d415_640, d435_848, hd_1280, wide_640_far, random)
    # in place of image_width .. tilt_deg; null: the camera those keys describe.
    camera: str | None = None
    # Depth-sensor model: structured | stereo | ideal; null: the camera's own (structured for
    # the keys above, stereo for a preset).
    sensor: str | None = None

    @field_validator("camera")
    @classmethod
    def _camera(cls, v: str | None) -> str | None:
        if v is not None:
            from mgbt.sim.cameras import CAMERA_PRESETS  # numpy; only when a preset is named

            if v not in CAMERA_PRESETS:
                raise ValueError(f"unknown camera preset {v!r}; expected one of {', '.join(CAMERA_PRESETS)}")
        return v

    @field_validator("sensor")
    @classmethod
    def _sensor(cls, v: str | None) -> str | None:
        if v is not None and v not in ("structured", "stereo", "ideal"):
            raise ValueError(f"unknown sensor {v!r}; expected one of structured, stereo, ideal")
        return v

    @field_validator("camera_height_m", "tilt_deg")
    @classmethod
    def _range_pair(cls, v: list[float]) -> list[float]:
        if len(v) != 2 or v[0] > v[1] or v[0] < 0:
            raise ValueError(f"expected [min, max] with 0 <= min <= max, got {v}")
        return v

    @field_validator("tilt_deg")
    @classmethod
    def _tilt_limit(cls, v: list[float]) -> list[float]:
        if v[1] > 50.0:
            raise ValueError(f"tilt above 50 degrees is outside what the planner supports, got {v[1]}")
        return v

    @field_validator("kind_weights")
    @classmethod
    def _kinds(cls, v: dict[str, float]) -> dict[str, float]:
        known = ("clear_rigid", "crowded_rigid", "covered", "towel_only", "empty")
        for k, w in v.items():
            if k not in known:
                raise ValueError(f"unknown scene kind {k!r}; expected some of {', '.join(known)}")
            if w < 0:
                raise ValueError(f"weight of {k} must be >= 0")
        if sum(v.values()) <= 0:
            raise ValueError("at least one kind needs a positive weight")
        return v


class ServeConfig(_Section):
    """``mgbt serve``: plans over HTTP from one long-lived process (mgbt/serve/)."""

    host: str = Field("127.0.0.1", min_length=1)  # loopback only unless told otherwise
    port: int = Field(8765, ge=0, le=65535)  # 0: any free port (printed at start)
    max_body_mb: float = Field(64.0, gt=0, le=4096)  # a larger POST /plan body is refused (413)
    max_planners: int = Field(8, ge=1, le=256)  # planners kept for distinct per-request configs
    max_requests: int = Field(32, ge=1, le=10000)  # POST /plan requests at once (reading, queued, planning); more: 503
    max_queued_mb: float = Field(512.0, gt=0, le=65536)  # request bodies held at once (read and waiting); more: 503
    upload_idle_s: float = Field(10.0, gt=0, le=3600)  # an upload with no byte for this long: 408
    plan_timeout_s: float = Field(120.0, gt=0, le=86400)  # no answer within this (queue + planning): 503


class Config(_Section):
    classes: list[ClassSpec] = Field(default_factory=_default_classes, min_length=1)
    table: TableConfig = TableConfig()
    lift: LiftConfig = LiftConfig()
    gripper: GripperConfig = GripperConfig()
    rigid: RigidConfig = RigidConfig()
    towel: TowelConfig = TowelConfig()
    push: PushConfig = PushConfig()
    workspace: WorkspaceConfig = WorkspaceConfig()
    unknown: UnknownConfig = UnknownConfig()
    detections: DetectionCheckConfig = DetectionCheckConfig()
    detector: DetectorConfig = DetectorConfig()
    train: TrainConfig = TrainConfig()
    planner: PlannerConfig = PlannerConfig()
    sim: SimConfig = SimConfig()
    serve: ServeConfig = ServeConfig()

    @model_validator(mode="after")
    def _unique_class_names(self) -> "Config":
        names = [c.name for c in self.classes]
        if len(set(names)) != len(names):
            raise ValueError(f"classes: duplicate names in {names}")
        th = self.detector.class_score_thresholds
        if isinstance(th, dict) and set(th) - set(names):
            raise ValueError(f"detector.class_score_thresholds: {sorted(set(th) - set(names))} not among the classes {names}")
        if isinstance(th, list) and len(th) != len(names):
            raise ValueError(f"detector.class_score_thresholds: {len(th)} values for {len(names)} classes (one each, in order)")
        return self

    # ---- convenience -------------------------------------------------------------
    @property
    def class_names(self) -> list[str]:
        return [c.name for c in self.classes]

    def is_covered_class(self, index: int) -> bool:
        return 0 <= index < len(self.classes) and self.classes[index].covered

    def is_cloth_class(self, index: int) -> bool:
        return 0 <= index < len(self.classes) and self.classes[index].cloth

    @property
    def cloth_anchor_sizes(self) -> int:
        """The cloth sizes a new network gets: ``detector.cloth_anchors`` where a class is cloth."""
        return self.detector.cloth_anchors if any(c.cloth for c in self.classes) else 0

    def class_shape(self, index: int) -> str:
        """``classes[index].shape``; ``box`` for an index the config does not list."""
        return self.classes[index].shape if 0 <= index < len(self.classes) else "box"
