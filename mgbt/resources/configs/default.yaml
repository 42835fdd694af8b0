# mgbt default configuration. Every key is validated (mgbt/config/schema.py): an unknown key,
# a wrong type or an out-of-range value fails with the file and the key path.
# Override any key from the command line: mgbt plan f.npz --set rigid.collision_threshold=80
# Section numbers refer to the paper (Wang et al., arXiv 1909.09536); docs/paper.md maps them to these keys.

classes:                       # docs/conventions.md#classes; index = class id in labels and detector output
  - {name: toothpaste, covered: false, shape: box}
  - {name: box, covered: false, shape: box}
  - {name: can, covered: false, shape: cylinder}
  - {name: covered_rectangle, covered: true, shape: box}       # paper's "specific objects" (sob)
  - {name: covered_cylinder, covered: true, shape: cylinder}
  - {name: towel, cloth: true, shape: box}                      # not in the paper: a towel's visible part, evidence
                               # of cloth (towel.cloth.detected_share), never a target; weights without it run as they are

table:                         # table plane found by RANSAC, never assumed (cameras tilt 0-40 deg)
  ransac_distance_m: 0.004     # inlier distance to the plane
  ransac_iterations: 200
  sample_points: 5000          # RANSAC scores triplets on a seeded subsample (same plane as 20000 to 1e-7, 5x faster)
  above_table_m: 0.006         # a point this high above the plane is on something
  above_table_noise_sigmas: 3.5   # ... or this many sigmas of the table's depth noise (measured below the plane), if more
  seed: 0
  min_inlier_fraction: 0.1      # a fitted plane holding fewer of the readings is no table (a wall, noise): plan `none`
  nearer_plane_gap_m: 0.2       # a plane parallel to the dominant one this much nearer the camera ...
  nearer_plane_share: 0.3       # ... holding this share of its inliers is the table (the floor outsizing a tilted view's table); null gap: off
  reference_px_per_m: [660, 1040]  # the point counts below (C_T, lift/wrinkle min_points) hold at this density: the
                               # training camera, fx 600 at 0.6-0.8 m, tilt 0-25; other cameras scale them by
                               # (px/m / nearest end)^2. null: the counts as written (the paper's one camera)

lift:                          # §III-C: "2D position information is mapped to the 3D point cloud"
  trim_quantile: 0.02          # drop this share at each end (stray points of neighbours, depth edges)
  min_points: 30               # fewer points in a box: the detection cannot be lifted
  box_shrink: 1.0              # scale of the 2D box used to select points
  min_box_coverage: 0.3        # fewer of the box's pixels above the table (stereo holes on a dark or shiny
                               # object): its footprint is the 2D box cast onto the table. null: the points'
  box_centre_tolerance_m: 0.003 # cylinder classes: the 2D box's centre cast at half the object's height further than this from
                               # the points' (a lying can's points lean to the side the camera sees): centre
                               # on the box's, extent grown to hold every point. null: the points'
  box_cast_tolerance_m: null   # e.g. 0.002: points whose (u, v) lie outside the 2D box cast onto the table and the
                               # top plane (a cylinder: its axis height), grown by this + 1 px, are a touching
                               # neighbour's; truer footprints, no better grasps yet (README). null: every point

gripper:                       # the two-finger hand: a real model; the planner's finger boxes and the referee's hand
  model: robotiq_2f85          # one of models: robotiq_2f85 (default) | franka_hand
  # Each hand key below left null takes the model's number; a number set there overrides it
  # (a 2F-85 held to 70 mm: max_opening_m: 0.07). Where each number comes from and what is
  # approximated: docs/configuration.md, "The hand".
  max_opening_m: null          # the opening limit (stroke) tested in the rotate-90 fallback (§IV-C)
  finger_thickness_m: null     # along the closing axis
  finger_width_m: null         # across the closing axis (the pad's width)
  pad_length_m: null           # the rubber pad at the fingertip, along the approach
  finger_depth_m: null         # how far the fingers reach below the body
  body_width_m: null           # the body (palm) along the closing axis: a fixed box, whatever the opening
  body_depth_m: null           # ... across the closing axis
  body_height_m: null          # ... along the approach, above the fingers
  grip_force_n: null           # per finger: the referee's servo force limit (within the model's range)
  finger_mass_kg: null         # one finger's moving mass
  finger_box_above_top_m: 0.02 # not in the paper: finger boxes V(L), V(R) reach this far above the object's top
  clearance_m: 0.003           # 3 mm safety clearance: V(L), V(R) and the body's box grown by this on every side but
                               # the fingertips' (padded collision geometry; not in the paper: C_T = 60 alone let 3-60
                               # point finger/neighbour overlaps through; mgbt bench --scenes 60: 51 -> 55 of 60, README)
  models:
    robotiq_2f85:              # Robotiq 2F-85 (datasheet; geometry from MuJoCo Menagerie's robotiq_2f85, after Robotiq's CAD)
      max_opening_m: 0.085     # datasheet stroke 85 mm (Menagerie, fully open: inner pad faces 85.4 mm apart)
      finger_thickness_m: 0.014 # approx.: the 8 mm pad box on its metal fingertip (Menagerie: pad face 42.7 mm, pad body 49.3 mm
                               # off the axis, open); the follower link above the pad slants out ~10 mm further
      finger_width_m: 0.022    # Menagerie's pad boxes: 22 mm wide
      pad_length_m: 0.0375     # ... two of 18.75 mm along the finger
      finger_depth_m: 0.090    # Menagerie: pads end 149.5 mm below the base, the linkage's pivots 55-61 mm: the fingers
                               # (pad, follower, links) reach ~90 mm below the housing
      body_width_m: 0.130      # approx.: the housing, spanning the drivers' far joints (+-62 mm) at full opening
      body_depth_m: 0.075      # approx.: across the closing axis, the size of the coupling (not in Menagerie's joints)
      body_height_m: 0.060     # the housing: base to the linkage's pivots (Menagerie 55-61 mm)
      grip_force_n: 20.0       # the datasheet's lowest setting: holds 4 kg at pad friction 1.0, crushes no carton, and
                               # a towel snagged under an object slips at 40 N before it drags the object (docs)
      grip_force_range_n: [20.0, 235.0] # datasheet grip force 20-235 N
      finger_mass_kg: 0.06     # Menagerie: driver, coupler, spring link, follower and pad of one finger (61 g)
    franka_hand:               # Franka Emika hand (datasheet; geometry from franka_ros franka_description, Menagerie's panda hand)
      max_opening_m: 0.080     # datasheet stroke 80 mm (each finger 0-40 mm)
      finger_thickness_m: 0.016 # franka_description's rubber tip box: 15.2 mm along the closing axis
      finger_width_m: 0.0175   # ... 17.5 mm across
      pad_length_m: 0.0185     # ... 18.5 mm long
      finger_depth_m: 0.0545   # fingertips 112.9 mm below the flange, the fingers' carriage 58.4 mm
      body_width_m: 0.180      # franka_description's hand capsule: 0.1 m long + 2 x 0.04 m radius along the closing axis
      body_depth_m: 0.080      # ... its diameter across
      body_height_m: 0.0584    # flange to the fingers' carriage
      grip_force_n: 40.0       # within the 70 N it holds continuously; at 70 N MuJoCo's solver (30 CG iterations) let a
                               # 0.15 kg box squeezed between its small pads shoot out (100 iterations held it; docs)
      grip_force_range_n: [1.0, 140.0] # datasheet: 70 N continuous, 140 N maximum; the low end approx. (set by software)
      finger_mass_kg: 0.015    # Menagerie's panda hand: 15 g a finger

rigid:                         # §III-C "Grasping pose of rigid objects", §IV-C
  collision_threshold: 60      # C_T: a finger box holding <= C_T points is free (§III-C)
  hole_weight: 0.5             # N(.) also counts this per pixel without a depth reading whose ray crosses the
                               # finger box (stereo holes along edges hide a neighbour); 0: points only
  hole_fade_deg: [40, 60]      # ... faded with the view: full within 40 deg of the table normal at the object, 0 from 60 on
                               # (seen that steeply, holes are the object's own shadow and the far table)
  opening_factor: 1.5          # opening = 1.5 w_r (§IV-C)
  sample_offset: 0.3           # samples at P_c and P_c +- 0.3 h_r along the main axis (§III-C)
  rotated_opening_factor: 1.2  # first solution: opening = 1.2 h_r, closing axis turned 90 deg (§IV-C)
  depth_fraction: 0.5          # not in the paper: fingertips this share of the height below the top
  table_clearance_m: 0.005     # not in the paper: fingertips stay this far above the table
  fixed_opening_m: null        # ablation: a fixed opening instead of 1.5 w_r
  collision_test: true         # ablation: false = the first sample is always taken
  rotated_samples: 1           # rotate-90 samples: 1 = P_c only (the paper) | 3 = also P_c -+ 0.3 w_r across
  clamp_opening: true          # not in the paper: an opening 1.5 w_r (rotated 1.2 h_r) over max_opening_m becomes max_opening_m
                               # when w_r (h_r) + 2 min_clearance_m fits (a 60 mm can in an 85 mm gripper); false = the paper
  min_clearance_m: 0.005       # clamp_opening: the object needs this much room on each side (in MuJoCo a 69 mm box
                               # is lifted at 85 mm with 8 mm a side; 10 mm left 65-70 mm boxes to no grasp and no push)
  min_grip_depth_m: 0.015      # not in the paper: a grasp whose hand body (gripper.body_*) would meet a taller neighbour
                               # rises until the body clears it, keeping at least this much of the object between the pads
  straddle_inside: 0.6         # beyond the paper: a candidate whose 2D box holds two other detections (this share of
                               # each one's area inside it) is two objects under one box (a detector's false positive
                               # laid across two side by side): not grasped | null: off

towel:                         # §III-C "Grasping pose of towels", §IV-B
  opening_m: 0.030             # g_w = 30 mm (§IV-B)
  rigid_expand: 1.5            # C'(rob): rigid boxes grown 1.5x in w_r and h_r (§IV-B)
  covered_expand: 1.0          # C(sob): the covered shapes' boxes as detected (§IV-B)
  exclusion_margin_m: 0.02     # not in the paper: no wrinkle this close to an excluded region
  press_depth_m: 0.010         # not in the paper: grasp point this far into the cloth
  exclusion: true              # ablation: false = no covered-object exclusion
  fallback: highest            # not in the paper: no ridge found -> highest free patch | none
  body_check: true             # not in the paper: a pinch whose hand body V(P) holds more than C_T points is rejected (a tall
                               # object beside the fold, under the body) | false: the paper (the towel adapts to the fingers)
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
    detected_share: null       # a thin region (median height as above) with this share of its points in towel-class boxes is cloth,
                               # whatever its shape | null: geometry only. The default weights' towel mask reads a white bowl as
                               # a towel on 3 of 6 real frames without one; at 0.5 one of them became a towel grasp (docs/results.md)
  pinch:                       # not in the paper: the pads land beyond the fold's feet (a pad on a fold's flank presses it flat)
    fit: false                 # true: size each pinch to its fold; false = the paper: opening_m at the crest, press_depth_m into it
                               # (200 scenes seed 9000, physics, settled frames: 47 of 76 towels up, 16 drags, against 45, 5 drags)
                               # (the same with closing_speed_mps 0.15 and max_pad_rest_m: 52 of 76, 14 drags, against 51, 5 drags)
    foot_share: 0.3            # a fold's foot: where the cloth across it has fallen to this share of its rise
    clearance_m: 0.006         # each pad lands this far beyond a foot (opening between opening_m and gripper.max_opening_m)
    press_m: 0.002             # fingertips this far below the lower foot, beside the fold: where the guarded descent begins
    guard_m: 0.03              # the plan's press_m: where the pads press no cloth yet, the guarded descent presses on at most
                               # this far below the planned fingertips (0: they stop where planned; better only while the fingers
                               # closed at 1 m/s: seed 9500, 40 towel scenes, 25 of 39 up at 0.03 and 0.15 m/s, 23 at 0: docs/results.md)
    peel_deg: 0.0              # the plan's lift_axis: the lift tilted this far from the table normal, away from the nearest
    peel_reach_m: 0.15         # ... excluded region within this (a peel: docs/planning.md); 0 = straight up
    max_pad_rest_m: 0.02       # no pinch whose pad would come down on cloth standing this high all under it: that cloth lies
                               # on something (a hidden object the exclusion missed), and lifting it drags that; null = off
    closing_speed_mps: 0.15    # the plan's closing_speed_mps: each finger closes at this speed (the 2F-85's top speed, 20-150
                               # mm/s); null: the referee's hand (1 m/s: on cloth, pads snapping shut whip the cloth: docs/simulator.md)
    near_reach_m: null         # fit: a pinch whose centre lies this close to an excluded region of near_kinds (null: off) ...
    near_max_opening_m: 0.04   # ... opens at most this (near_mode cap: the fitted centre and height) or is the paper's pinch
    near_mode: cap             # ... (near_mode paper: g_w at the crest) when its fold is wider: a wide pinch's towel slides off
    near_kinds: [covered]      # ... what it covered and drags it (covered | rigid regions; docs/planning.md#the-towel-pinch)
    prefer_far_m: null         # wrinkles whose pinch lies this far from every region of near_kinds are tried first (null: by score)
    free_closing_speed_mps: null # where no region of near_kinds is excluded at all (the towel-only branch), the fingers close
                               # at this speed instead (slower: the pads gather the fold); null: closing_speed_mps
                               # (200 scenes seed 9000, with fit, near_reach_m 0.15, near_mode paper, near_max_opening_m 0.001,
                               # prefer_far_m 0.15, free_closing_speed_mps 0.05: 52 of 76 towels up, 4 drags, against 51, 5: noise)

push:                          # §IV-C "The second solution"
  start_offset: 0.5            # placement paper: P_start = P_c + n 0.5 h_r, P_end = P_c
  direction: main_axis         # main_axis (the paper; executable placement then tries the other axis directions) | away_from_neighbour
  placement: executable        # not in the paper: the pusher (closed fingers) starts behind the object, clear of it, checked free | paper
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
  split_step_m: 0.01           # an unknown part wider than the hand on both axes is split at rising heights (this step)
                               # into the tops that stand apart (things side by side, a can in a bowl) | null: kept whole

detections:                    # what the planner asks of a detection before acting on it
  max_bare_table_share: 0.7    # a box whose pixels read the bare table this often holds nothing: ignored | null: off
  covered_without_towel: object  # a covered shape with no towel around it is a rigid object of its shape (the detector is
                               # wrong about the towel, not the object) | ignored (its points left to the unknown objects)

detector:                      # §III-B, §IV-A
  kind: yolo                   # yolo (learned, shipped weights) | labels (ground truth boxes of a synthetic frame)
  weights: null                # null: the weights shipped in the package
  input: gbd                   # gbd = Green-Blue-Depth (§IV-A) | rgb | rgbd
  angle_mode: regress          # regress: angle residual per anchor | paper: b_theta = p_theta (eq. 1)
  anchor_angles_deg: [10, 30, 50, 70, 90, 110, 130, 150, 170]   # §III-B
  image_size: 320
  score_threshold: 0.3
  class_score_thresholds: null # per class {name: score} (or a list in class order) instead of score_threshold; mgbt eval --choose-thresholds picks them
  nms_threshold: 0.45          # rotated NMS by ArIOU (eq. 2); 0.45 as YOLOv3 (best of 0.3-0.6 on seed 778; paper.yaml: 0.3)
  nms_metric: ariou
  num_threads: 2
  runtime: auto                # auto: ONNX Runtime with the .onnx export beside the weights (if it matches them), else torch | onnx | openvino | torch
  depth_range_m: 0.15          # height above the table mapped to 0..255 in the depth channel
  fill_holes_px: 0             # GBD depth channel: holes whose rim lies on objects (a stereo camera's dark or shiny faces)
                               # take the rim's heights, grown this many px; 0: off (holes read as table). 3: stereo mAP50 +0.03-0.07
  width_multiple: 0.25         # network size: x YOLOv3's channels (32 ... 1024)
  depth_multiple: 0.33         # x YOLOv3's residual blocks per stage (1, 2, 8, 8, 4)
  strides: [8, 16, 32]         # detection scales (YOLOv3: three, with upsampling and concatenation)
  anchors_per_scale: 3         # k-means "dimension clusters" per scale (9 sizes in all, as YOLOv3)
  cloth_anchors: 1             # + sizes from k-means of the cloth classes' boxes alone, at the coarsest stride (a towel
                               # is 2-4x the largest object, beyond what the objects' sizes regress to) | 0: none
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
  towel_mask_threshold: 0.5    # weights with a towel mask (mgbt weights towel-head): a pixel is towel at this probability,
  towel_min_area_share: 0.002  # ... a towel box each connected part of at least this share of the image (within the
                               # network's windows: a towel lying flat beyond them is left to towel.cloth's test)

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
  probiou_weight: 0.0          # beyond the paper: + 1 - ProbIoU(prediction, box) per positive, a rotated-box overlap loss; 0: off
  objectness_iou: 0.0          # beyond the paper: a positive's objectness target (1 - r) + r * ProbIoU (YOLOv5's IoU-aware score); 0: 1 (YOLOv3)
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
  towel_size_m: [0.25, 0.40]   # a towel's long side; napkins (real hand and bath towels: --set 'sim.towel_size_m=[0.3,0.8]')
  towel_aspect: [0.75, 1.0]    # its short side / long side (kept in towel_size_m; a bath towel is about 0.5)
  depth_noise: true            # structured-light noise, dropouts, 1 mm quantisation (--no-noise: off)
  val_fraction: 0.1            # share of frames in the val split
  towel_cell_m: 0.0025         # towel height-field grid spacing
  camera: null                 # a camera preset in place of image_width .. tilt_deg (mgbt synth --camera:
                               # d415_640, d435_848, hd_1280, wide_640_far, random); null: the keys above
  sensor: null                 # depth sensor: structured | stereo | ideal; null: the camera's own
                               # (structured for the keys above, stereo for a preset)

serve:                         # mgbt serve: plans over HTTP (docs/serving.md)
  host: 127.0.0.1              # listen on the loopback only, unless told otherwise (--host)
  port: 8765                   # 0: any free port, printed at start (--port)
  max_body_mb: 64.0            # a POST /plan body larger than this is refused with 413
  max_planners: 8              # planners kept for distinct per-request configs (?detector=, ?set=)
  max_requests: 32             # POST /plan requests at once (reading, queued, planning); more get 503
  max_queued_mb: 512           # request bodies held at once (read and waiting to be planned); more: 503
  upload_idle_s: 10            # an upload with no byte for this long gets 408 (a stalled client)
  plan_timeout_s: 120          # no answer within this (queue and planning): 503
