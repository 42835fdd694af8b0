# The paper exactly (Wang et al.): paper angle mode, the paper's push points (push.placement: paper), no extras beyond what planning needs:
# finger boxes without a safety clearance (gripper.clearance_m: 0.0), no opening clamp (rigid.clamp_opening: false).
# Every key is validated (mgbt/config/schema.py): an unknown key,
# a wrong type or an out-of-range value fails with the file and the key path.
# Override any key from the command line: mgbt plan f.npz --set rigid.collision_threshold=80
# Section numbers refer to the paper (Wang et al., arXiv 1909.09536); docs/paper.md maps them to these keys.

classes:                       # docs/conventions.md#classes; index = class id in labels and detector output
  - {name: toothpaste, covered: false, shape: box}
  - {name: box, covered: false, shape: box}
  - {name: can, covered: false, shape: cylinder}
  - {name: covered_rectangle, covered: true, shape: box}       # paper's "specific objects" (sob)
  - {name: covered_cylinder, covered: true, shape: cylinder}

table:                         # table plane found by RANSAC, never assumed (cameras tilt 0-40 deg)
  ransac_distance_m: 0.004     # inlier distance to the plane
  ransac_iterations: 200
  sample_points: 5000          # RANSAC scores triplets on a seeded subsample (same plane as 20000 to 1e-7, 5x faster)
  above_table_m: 0.006         # a point this high above the plane is on something
  above_table_noise_sigmas: null  # (default.yaml 3.5: or this many sigmas of the table's depth noise, if more; the paper: a fixed threshold)
  seed: 0
  min_inlier_fraction: 0.1      # not in the paper: a plane holding fewer of the readings is no table (plan `none`)
  nearer_plane_gap_m: 0.2       # a plane parallel to the dominant one this much nearer the camera ...
  nearer_plane_share: 0.3       # ... holding this share of its inliers is the table (the floor outsizing a tilted view's table); null gap: off
  reference_px_per_m: null    # the paper's fixed point counts (default.yaml scales them for other cameras)

lift:                          # §III-C: "2D position information is mapped to the 3D point cloud"
  trim_quantile: 0.02          # drop this share at each end (stray points of neighbours, depth edges)
  min_points: 30               # fewer points in a box: the detection cannot be lifted
  box_shrink: 1.0              # scale of the 2D box used to select points
  min_box_coverage: null       # (default.yaml 0.3: a box mostly holes takes its footprint from the 2D box; the paper: the points')
  box_centre_tolerance_m: null # (default.yaml 0.003: the centre from the 2D box where the points' lean away; the paper: the points')
  box_cast_tolerance_m: null   # (as default.yaml; set: points outside the box's casts onto the table and the top plane are a neighbour's; the paper: every point in the box)

gripper:                       # the hand: as default.yaml's (the Robotiq 2F-85 model, its numbers in default.yaml's gripper.models)
  model: robotiq_2f85
  finger_box_above_top_m: 0.02 # not in the paper: finger boxes V(L), V(R) reach this far above the object's top
  clearance_m: 0.0             # the paper: V(L), V(R) are the fingers themselves (default.yaml pads them by 3 mm)

rigid:                         # §III-C "Grasping pose of rigid objects", §IV-C
  collision_threshold: 60      # C_T: a finger box holding <= C_T points is free (§III-C)
  hole_weight: 0.0             # (default.yaml 0.5: pixels without a reading in a finger box's image count too; the paper: points only)
  hole_fade_deg: [40, 60]      # ... faded with the view: full within 40 deg of the table normal at the object, 0 from 60 on
  opening_factor: 1.5          # opening = 1.5 w_r (§IV-C)
  sample_offset: 0.3           # samples at P_c and P_c +- 0.3 h_r along the main axis (§III-C)
  rotated_opening_factor: 1.2  # first solution: opening = 1.2 h_r, closing axis turned 90 deg (§IV-C)
  depth_fraction: 0.5          # not in the paper: fingertips this share of the height below the top
  table_clearance_m: 0.005     # not in the paper: fingertips stay this far above the table
  fixed_opening_m: null        # ablation: a fixed opening instead of 1.5 w_r
  collision_test: true         # ablation: false = the first sample is always taken
  rotated_samples: 1           # rotate-90 samples: 1 = P_c only (the paper) | 3 = also P_c -+ 0.3 w_r across
  clamp_opening: false         # the paper: an opening 1.5 w_r (rotated 1.2 h_r) over max_opening_m is infeasible
                               # (true: open to max_opening_m when w_r (h_r) + 2 min_clearance_m fits)
  min_clearance_m: 0.01        # clamp_opening: the object needs this much room on each side
  straddle_inside: null        # beyond the paper: a candidate whose 2D box holds two other detections (this share of
                               # each one's area inside it) is two objects under one box (a detector's false positive
                               # laid across two side by side): not grasped | null: off (the paper)

towel:                         # §III-C "Grasping pose of towels", §IV-B
  opening_m: 0.030             # g_w = 30 mm (§IV-B)
  rigid_expand: 1.5            # C'(rob): rigid boxes grown 1.5x in w_r and h_r (§IV-B)
  covered_expand: 1.0          # C(sob): the covered shapes' boxes as detected (§IV-B)
  exclusion_margin_m: 0.02     # not in the paper: no wrinkle this close to an excluded region
  press_depth_m: 0.010         # not in the paper: grasp point this far into the cloth
  exclusion: true              # ablation: false = no covered-object exclusion
  fallback: highest            # not in the paper: no ridge found -> highest free patch | none
  body_check: true             # not in the paper: a pinch whose hand body V(P) holds more than C_T points is rejected (the hand is real)
  pinch:                       # not in the paper: the pads beyond the fold's feet
    fit: false                 # the paper: g_w at the wrinkle's crest, press_depth_m into it
  wrinkle:                     # ridges of the towel surface (ref. [wang2019picking])
    grid_m: 0.004              # height-map cell
    smooth_m: 0.025            # scale of the local surface that a ridge stands above
    min_prominence_m: 0.003    # a ridge stands at least this high above it
    min_points: 40             # a wrinkle needs this many points
    max_wrinkles: 10
  cloth:                       # towels are seen, not assumed: an above-table region is cloth when (outside covered shapes)
    cell_m: 0.005              # ... on a grid of this cell
    min_area_m2: 0.01          # it is wide,
    max_median_height_m: 0.03  # thin (median height),
    max_height_ratio: 0.3      # a sheet (95th-percentile height / sqrt(area); a bowl or mug is as high as wide),
    edge_rise_m: 0.008         # low at its rim (rim cells at most this above the above-table height,
    edge_top_fraction: 0.6     # ... or this share of the region's height: a folded towel's layers ...
    min_low_edge_share: 0.6    # ... this share of them),
    max_hole_share: 0.25       # and no ring around bare table (a bowl)
    flat_towel_ridges: true    # no region is cloth but all above the table are thin low-rimmed ridges: a towel lying flat,
    min_ridge_area_m2: 0.0005  # ... one ridge at least this wide (its body reads within the above-table height)
    on_towel_share: 0.5        # a covered shape needs this share of its points on cloth; a rigid class with it lies in the folds,
    object_rise_m: 0.03        # ... unless its top stands this far above the cloth's median height: an object lying on the towel
    detected_share: 0.5        # a thin region (median height as above) with this share of its points in towel-class boxes is cloth, whatever its shape

push:                          # §IV-C "The second solution"
  start_offset: 0.5            # placement paper: P_start = P_c + n 0.5 h_r, P_end = P_c
  direction: main_axis         # main_axis (the paper; executable placement then tries the other axis directions) | away_from_neighbour
  placement: paper             # the paper's points, unchecked: the fingers' centre on the end face, at mid-height | executable
  clearance_m: 0.01            # executable: gap between the pusher's leading face and the object at the start
  table_clearance_m: 0.005     # executable: fingertips at least this far above the table
  height_fraction: 0.5         # executable: fingertips at this share of the object's top (at most 5 mm below the top)

workspace:                     # where the planner acts; outside it nothing is a target, but points still block fingers
  table_extent: true           # the table top the plane fit finds: its inliers' largest region, hull in table coords
  margin_m: 0.02               # ... grown by this
  polygon_px: null             # [[x, y], ...] image polygon: only inside it
  mask: null                   # a mask image or .npy of the depth's size: only where nonzero
  box_base: null               # [[xmin, ymin, zmin], [xmax, ymax, zmax]] in the robot base frame (frames with T_base_camera)

unknown:                       # above-table regions no detection explains: obstacles and grasp candidates after the detected
  enabled: true
  min_height_m: 0.015          # stands this high (95th percentile) ...
  min_rise_m: 0.008            # ... and this far over the above-table height (noisy cameras)
  min_area_m2: 0.0006          # footprint at least this
  box_margin_px: 3             # a detection's 2D box grown by this explains the points in it
  wide_detections_explain: false  # false: a detection whose points span more than gripper.max_opening_m across both
                               # axes explains none of them (its box over a taller thing: an oblique view's bottle);
                               # they stay an unknown object, graspable where it fits the hand

detections:                    # what the planner asks of a detection before acting on it
  max_bare_table_share: 0.7    # a box whose pixels read the bare table this often holds nothing: ignored | null: off
  covered_without_towel: ignored  # a covered shape with no towel around it is left alone (as before; default.yaml: object)

detector:                      # §III-B, §IV-A
  kind: yolo                   # the shipped yolo_gbd_paper.pt (angle_mode paper, trained like the default)
  weights: null                # null: the weights shipped in the package
  input: gbd                   # gbd = Green-Blue-Depth (§IV-A) | rgb | rgbd
  angle_mode: paper            # b_theta = p_theta: 9 anchors, one angle each, not regressed (eq. 1)
  anchor_angles_deg: [10, 30, 50, 70, 90, 110, 130, 150, 170]   # §III-B
  image_size: 320
  score_threshold: 0.3
  class_score_thresholds: null # per class {name: score} (or a list in class order) instead of score_threshold; mgbt eval --choose-thresholds picks them
  nms_threshold: 0.3           # rotated NMS by ArIOU (eq. 2); for its 20-degree anchor angles 0.3 beat 0.45 on seed 778
  nms_metric: ariou
  num_threads: 2
  runtime: auto
  depth_range_m: 0.15          # height above the table mapped to 0..255 in the depth channel
  fill_holes_px: 0             # GBD depth channel: holes whose rim lies on objects (a stereo camera's dark or shiny faces)
                               # take the rim's heights, grown this many px; 0: off (holes read as table). 3: stereo mAP50 +0.03-0.07
  width_multiple: 0.25         # network size: x YOLOv3's channels (32 ... 1024)
  depth_multiple: 0.33         # x YOLOv3's residual blocks per stage (1, 2, 8, 8, 4)
  strides: [8, 16, 32]         # detection scales (YOLOv3: three, with upsampling and concatenation)
  anchors_per_scale: 3         # k-means "dimension clusters" per scale (9 sizes in all, as YOLOv3)
  cloth_anchors: 0             # the paper's five classes hold no cloth class
  angle_residual_deg: 15       # regress mode: the angle may move this far from its prior (tanh-bounded)
  cells: centre                # which grid cells predict a box: centre (eq. 1: sigma(t) + c) | neighbours (+ the 2 nearest, YOLOv5)
  max_detections: 100          # per frame, after NMS
  multi_label: false           # a candidate stands for its best class only (YOLOv3); true: for every class it scores
                               # score_threshold in (two boxes of two classes on one object can reach the policy)
  rect: true                   # inference: pad only to a multiple of 32 (640x480 -> 320x256), not a square
  scale_range_px_per_m: auto   # other cameras: letterbox so the table reaches the network at the px/m it was trained
                               # at; auto: the range the weights record (shipped: [414, 520], the range of their last
                               # 1,124 steps; before, [330, 520]) | [lo, hi] | null (off: image_size always)
  max_image_size: 1280         # ... but the long side never grows past this (network time grows with its square)
  scale_target: middle         # ... a frame outside the range goes to its middle (geometric mean), at most
                               # scale_max_resample x the image's own pixels, else the bottom end | nearest: the nearest end
  scale_max_resample: 0.8      # ... (the training frames were all downsampled; near its own pixels a frame did worse)
  scale_at: auto               # ... the table's px/m measured where the optical axis meets it (axis) or at the centre of
                               # the rectangle holding the objects (objects: a tilted wide view's far side is half the
                               # axis's); auto: what the weights record (weights that do not say: axis)
  crop_to_objects: true        # the network sees only the rectangle holding what stands above the table (and sizeable
                               # depth holes), grown by crop_margin_m; bare table holds nothing to find | false: the whole frame
  crop_min_height_m: 0.01      # ... above the table from this height (every class is taller; a towel lying flat is not)
  crop_min_size_m: 0.02        # ... connected regions smaller than this square are sensor noise
  crop_min_hole_m: 0.04        # ... holes in the depth count from this square (a dark or shiny object can be all hole)
  crop_margin_m: 0.05          # ... grown this far on every side
  crop_split_share: 0.8        # ... rectangles apart run one network window each, unless together they cover more
                               # than this share of their bounding window (then that one window) | 0: always one window
  crop_window_scale: false     # ... true: windows apart each letterboxed at the table's px/m at their own centre (a
                               # tilted wide view's far side at the scale the network learned; measured: +0.002 mAP50, ~5 ms)

train:                         # mgbt train (the detector); weights files record the config they were trained with
  epochs: 40
  batch_size: 8                # per process (torchrun: per rank)
  lr: 0.002                    # AdamW peak learning rate
  weight_decay: 0.05
  warmup_steps: 300
  final_lr_fraction: 0.05      # cosine decay to this share of lr (over epochs or the --minutes budget)
  ema_decay: 0.999             # exponential moving average of the weights: evaluated and shipped
  grad_clip: 10.0
  bn_momentum: 0.03            # BatchNorm running statistics (YOLOv5's value)
  seed: 0                      # torch, numpy and random; augmentation is seeded per sample and epoch
  num_threads: null            # null: detector.num_threads
  workers: 0                   # DataLoader worker processes (0: in the training process)
  cache: true                  # hold the letterboxed images in memory (about 0.3 MB a frame at 320)
  precision: auto              # forward pass in bfloat16 autocast where the CPU has AMX / AVX512-BF16 (1.7x faster here) | bf16 | fp32
  compile: false               # torch.compile the network (needs a C++ compiler; ~90 s on the first step; with bf16 2.0x faster)
  match_threshold: 0.5         # anchors whose shape ArIOU with a box reaches this are positives (+ the best one)
  ignore_threshold: 0.5        # YOLOv3: a non-positive prediction with this ArIOU to a box gets no objectness loss
  box_weight: 1.0              # sum-of-squared-error on t_x, t_y, t_w, t_h (YOLOv3, paper §III-B)
  angle_weight: 1.0            # squared error of the angle residual (regress mode)
  obj_weight: 1.0              # BCE objectness, positives
  noobj_weight: 1.0            # BCE objectness, negatives
  cls_weight: 1.0              # BCE per class
  probiou_weight: 0.0          # the paper's loss: squared errors only
  objectness_iou: 0.0          # the paper's (YOLOv3's) objectness: 1 at every positive
  flip: 0.5                    # augmentation: probability of each flip
  rot90: true                  # random quarter turns
  scale: 0.15                  # zoom 1 +- 0.15
  shift: 0.08                  # shift up to 8% of the image size
  depth_noise: 3.0             # std (up to) of noise on the depth channel, in 0..255 levels
  depth_shift: 4.0             # table-plane error: random offset and tilt of the depth channel (levels)
  colour_jitter: 0.2           # gain/offset on the colour channels
  scale_range_px_per_m: null   # [lo, hi]: hold frames of other cameras to this network px/m (as the detector does); null: as they come
  metric_zoom: false           # beyond the paper: with scale_range_px_per_m, zoom each frame to a px/m log-uniform over it (instead of 1 +- scale)
  magnify_blur: 0.0            # beyond the paper: this share of samples area-downsampled by up to magnify_blur_max and
  magnify_blur_max: 2.5        # ... upsampled back: how a far window looks magnified (detector.crop_window_scale)
  val_max_frames: 200          # held-out frames evaluated each epoch (mAP50 by ArIOU, EMA weights)
  eval_score_threshold: 0.01   # lowest score kept for the precision-recall curve
  eval_multi_label: true       # AP with every class a candidate reaches eval_score_threshold in (YOLOv5's and
                               # Ultralytics' validation, the peer's figures of issue 14); false: its best class only

planner:
  tree: mixed_grasp.xml        # a path, or a name in the package's trees/
  max_ticks: 500               # a runaway tree stops with an error after this many ticks, plus (3 + rigid.rotated_samples) per detection

sim:                           # synthetic scenes (mgbt synth, issue 3)
  covered_visible_fraction: 1.0   # an object under a towel showing at most this share of itself is labelled
                                  # covered_*; 1.0 = any object partly under a towel (grasping it drags the cloth)
  image_width: 640             # rendered image size, pixels
  image_height: 480
  focal_px: 600.0              # fx = fy about this (pinhole), jittered by focal_jitter
  focal_jitter: 0.03           # relative
  camera_height_m: [0.6, 0.8]  # camera height above the table [min, max]
  tilt_deg: [0.0, 25.0]        # camera tilt from straight down [min, max]; at most 40 (docs/conventions.md#table-plane)
  kind_weights: {clear_rigid: 0.30, crowded_rigid: 0.25, covered: 0.30, towel_only: 0.10, empty: 0.05}
  hard_case_fraction: 0.15     # frames with white objects on a white table under a white towel
  depth_noise: true            # structured-light noise, dropouts, 1 mm quantisation (--no-noise: off)
  val_fraction: 0.1            # share of frames in the val split
  towel_cell_m: 0.0025         # towel height-field grid spacing

serve:                         # mgbt serve: plans over HTTP (docs/serving.md)
  host: 127.0.0.1              # listen on the loopback only, unless told otherwise (--host)
  port: 8765                   # 0: any free port, printed at start (--port)
  max_body_mb: 64.0            # a POST /plan body larger than this is refused with 413
  max_planners: 8              # planners kept for distinct per-request configs (?detector=, ?set=)
  max_requests: 32             # POST /plan requests at once (reading, queued, planning); more get 503
  max_queued_mb: 512           # request bodies held at once (read and waiting to be planned); more: 503
  upload_idle_s: 10            # an upload with no byte for this long gets 408 (a stalled client)
  plan_timeout_s: 120          # no answer within this (queue and planning): 503
