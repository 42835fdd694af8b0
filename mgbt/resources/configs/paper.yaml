# The paper exactly (Wang et al.): paper angle mode, paper push, no extras beyond what planning needs.
# a wrong type or an out-of-range value fails with the file and the key path.
# Override any key from the command line: mgbt plan f.npz --set rigid.collision_threshold=80
# Section numbers refer to paper/mixed-soft-rigid-grasping.tex.

classes:                       # DESIGN §4; index = class id in labels and detector output
  - {name: toothpaste, covered: false, shape: box}
  - {name: box, covered: false, shape: box}
  - {name: can, covered: false, shape: cylinder}
  - {name: covered_rectangle, covered: true, shape: box}       # paper's "specific objects" (sob)
  - {name: covered_cylinder, covered: true, shape: cylinder}

table:                         # table plane found by RANSAC, never assumed (cameras tilt 0-40 deg)
  ransac_distance_m: 0.004     # inlier distance to the plane
  ransac_iterations: 200
  sample_points: 20000         # RANSAC runs on a seeded subsample
  above_table_m: 0.006         # a point this high above the plane is on something
  seed: 0

lift:                          # §III-C: "2D position information is mapped to the 3D point cloud"
  trim_quantile: 0.02          # drop this share at each end (stray points of neighbours, depth edges)
  min_points: 30               # fewer points in a box: the detection cannot be lifted
  box_shrink: 1.0              # scale of the 2D box used to select points

gripper:                       # two-finger parallel gripper
  max_opening_m: 0.085         # the opening limit tested in the rotate-90 fallback (§IV-C)
  finger_thickness_m: 0.010    # along the closing axis
  finger_width_m: 0.022        # across the closing axis
  finger_depth_m: 0.040        # how far the fingers reach below the palm

rigid:                         # §III-C "Grasping pose of rigid objects", §IV-C
  collision_threshold: 60      # C_T: a finger box holding <= C_T points is free (§III-C)
  opening_factor: 1.5          # opening = 1.5 w_r (§IV-C)
  sample_offset: 0.3           # samples at P_c and P_c +- 0.3 h_r along the main axis (§III-C)
  rotated_opening_factor: 1.2  # first solution: opening = 1.2 h_r, closing axis turned 90 deg (§IV-C)
  depth_fraction: 0.5          # not in the paper: fingertips this share of the height below the top
  table_clearance_m: 0.005     # not in the paper: fingertips stay this far above the table
  fixed_opening_m: null        # ablation: a fixed opening instead of 1.5 w_r
  collision_test: true         # ablation: false = the first sample is always taken

towel:                         # §III-C "Grasping pose of towels", §IV-B
  opening_m: 0.030             # g_w = 30 mm (§IV-B)
  rigid_expand: 1.5            # C'(rob): rigid boxes grown 1.5x in w_r and h_r (§IV-B)
  covered_expand: 1.0          # C(sob): the covered shapes' boxes as detected (§IV-B)
  exclusion_margin_m: 0.02     # not in the paper: no wrinkle this close to an excluded region
  press_depth_m: 0.010         # not in the paper: grasp point this far into the cloth
  exclusion: true              # ablation: false = no covered-object exclusion
  wrinkle:                     # ridges of the towel surface (ref. [wang2019picking])
    grid_m: 0.004              # height-map cell
    smooth_m: 0.025            # scale of the local surface that a ridge stands above
    min_prominence_m: 0.003    # a ridge stands at least this high above it
    min_points: 40             # a wrinkle needs this many points
    max_wrinkles: 10

push:                          # §IV-C "The second solution"
  start_offset: 0.5            # P_start = P_c + n 0.5 h_r, P_end = P_c
  direction: main_axis         # main_axis (the paper) | away_from_neighbour

detector:                      # §III-B, §IV-A
  kind: labels                 # yolo (learned) | labels (ground truth boxes of a synthetic frame)
  weights: null                # null: the weights shipped in the package
  input: gbd                   # gbd = Green-Blue-Depth (§IV-A) | rgb | rgbd
  angle_mode: paper            # b_theta = p_theta: 9 anchors, one angle each, not regressed (eq. 1)
  anchor_angles_deg: [10, 30, 50, 70, 90, 110, 130, 150, 170]   # §III-B
  image_size: 320
  score_threshold: 0.3
  nms_threshold: 0.3           # rotated NMS by ArIOU (eq. 2)
  nms_metric: ariou
  num_threads: 2
  depth_range_m: 0.15          # height above the table mapped to 0..255 in the depth channel

planner:
  tree: mixed_grasp.xml        # a path, or a name in the package's trees/
  max_ticks: 500               # a runaway tree stops with an error after this many ticks

sim:
  covered_visible_fraction: 0.3   # an object showing less than this share of its pixels is covered
