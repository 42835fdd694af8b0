"""The grasp-outcome judge: did a plan succeed on the ground truth of a synthetic scene?

Pure geometry on the **ground-truth shapes** of the frame's ``scene`` JSON (object boxes and
cylinders, towel rectangles), independent of the planner's code paths: nothing here imports
``mgbt.grasping`` or ``mgbt.executive``, and no point cloud is looked at. The finger volumes,
the rules and the grasp search are the judge's own; it shares with the rest of the package only
plain geometry (``mgbt.geometry``: polygons, the gripper frame) and the scene reader
(:mod:`mgbt.sim.scene_format`, which the simulator reads scenes with too).

The package, by job:

==================== =====================================================================
:mod:`.params`        tolerances (:class:`JudgeMargins`), the gripper, the judge's grasp family
:mod:`.shapes`        prisms, solids, towels; the gripper's volumes (:func:`grasp_volumes`)
:mod:`.truth`         the scene in the table frame (:class:`GroundTruth`)
:mod:`.rules`         a grasp's outcome by the rules below (:func:`judge_rigid`, :func:`judge_towel`)
:mod:`.search`        the judge's own searches (:func:`feasible_rigid_grasps`, :func:`towel_graspable`)
:mod:`.plans`         a whole plan judged (:func:`judge_plan`)
==================== =====================================================================

Frames
------
Everything is judged in the **table frame**: z up along the table normal, the table top at
z = 0, metres. The scene gives the table plane (``table.normal``, ``table.offset``, camera
frame) or the camera pose ``camera.T_base_camera`` of a base frame whose z = 0 is the table;
the plan's grasp (camera frame, docs/formats.md#plan) and the objects are moved into the table frame.

Shapes (2.5D)
-------------
A solid is a convex polygon in the table plane times a height interval (a vertical prism).
Upright boxes are exact prisms. A cylinder lying on its side is exact too: for a height slab
``[z0, z1]`` its footprint is the rectangle of its axis' length and the chord width of the
circle at the slab height nearest the axis (full diameter when the slab spans the axis).
Anything tilted is bounded by the convex hull of its box corners (conservative).
Two prisms meet when their height intervals overlap by more than ``height_tol_m`` and their
polygons overlap by more than ``contact_tol_m`` (the separating-axis penetration depth: the
least overlap of the two projections over every edge normal of both polygons).

Finger volumes (:func:`grasp_volumes`)
--------------------------------------
From the plan's ``position`` p (the point between the fingertips), ``closing_axis``,
``approach_axis`` a and ``opening`` o, and the gripper of the config (thickness t, width w,
depth d). The gripper frame is the plan's (:func:`mgbt.geometry.gripper_frame.gripper_frame`,
docs/conventions.md#gripper-frame): x the closing axis made orthogonal to a, z = a (toward
the table), y = z × x. Then, as 3D boxes made into prisms (hull of the corners in the table
plane, the corners' height range):

* **left / right finger**: centre p ∓ (o/2 + t/2) x - (d/2) z, extents (t, w, d) along
  (x, y, z): the fingers, from the fingertips up to the palm;
* **closing region**: centre p - (d/2) z, extents (o, w, d): what the closing fingers sweep;
* **palm**: centre p - (d + H/2) z, extents (B_w, B_d, H): the hand's body above the
  fingers, ``gripper.body_width_m`` by ``body_depth_m`` whatever the opening (the planner's
  V(P) and the physics referee's body), H = ``palm_height_m`` (the body and the wrist).

Rules (first failing rule in this order names the outcome; every failing rule is recorded)
----------------------------------------------------------------------------------------------
``grasp_rigid`` succeeds when none of these holds:

1. ``over_limit``   the opening exceeds ``gripper.max_opening_m`` (+ ``opening_tol_m``);
2. ``miss``         no object lies under the grasp point (its footprint, grown by
   ``target_tol_m``, contains p's xy, and the fingertips are below its top by more than
   ``height_tol_m``): the fingers close on air. That object is the *target*;
3. ``under_towel``  a towel lies over the target (the scene's ``under_towel`` or a towel's
   ``covers``): the grasp brings cloth along;
4. ``too_narrow``   the opening does not exceed the target's extent across the closing axis
   (its footprint at the fingers' heights projected on x) by ``width_clearance_m``;
5. ``collision``    a finger or the palm meets an object (visible or covered, the target
   included: a finger landing on it), or the fingertips are more than ``table_tol_m``
   below the table: the grasp fails on the way down;
6. ``multi_object`` another object meets the closing region: the fingers came down clear
   and close on more than one object. (A neighbour that a finger lands on usually also
   pokes into the closing region; that grasp is a ``collision`` first, and the record
   lists both.)

``grasp_towel`` succeeds when none of these holds:

1. ``hit_covered``  a finger or the closing region comes within ``towel_margin_m`` (in the
   table plane, whatever the heights: the cloth is pressed down onto what lies beneath) of
   an object hidden by a towel (``covered`` or ``under_towel`` or in a towel's ``covers``),
   or the palm meets it (in 3D: an object tall enough to reach the hand's body);
2. ``hit_visible``  the same for an object no towel lies over;
3. ``not_on_towel`` the grasp point is not on a towel (inside its rectangle by at least
   ``towel_edge_m``). The flat rectangle is the towel's shape here: a folded-back corner
   (``folded``) and the few millimetres of edge waviness are not modelled.

``push`` succeeds when neither holds:

1. ``needless_push`` the judge's own search (:func:`feasible_rigid_grasps`) finds a rigid
   grasp that succeeds by the rules above, or every rigid object on the table lies (partly)
   under a towel, or there is none (nothing to push that is free of cloth: a towel grasp or
   ``none`` was due);
2. ``push_miss``    the push does not end on a rigid object (its footprint grown by
   ``push_tol_m``).

(The second half of rule 1 and ``push_miss`` go beyond "a grasp was feasible": a push of an
object that lies partly under a towel drags the cloth, and the towel itself was there to
grasp.)

``none`` succeeds when neither holds:

1. ``missed_grasp`` the search finds a feasible rigid grasp, or a towel has a free patch
   (:func:`towel_graspable`);
2. ``missed_push``  nothing is graspable but an uncovered rigid object lies on the table:
   the paper's policy pushes it (a stricter reading than "``none`` whenever nothing is
   graspable"; it has its own name so that a reader can discount it).

A plan with an unknown action or a malformed grasp / push is ``bad_plan``.

The search (:func:`feasible_rigid_grasps`) is the paper's grasp family on the true shapes:
every uncovered object, closing across it (opening 1.5 × width, the grasp point at the
centre and shifted by ``offsets`` (0, ±0.3) × length along the main axis) or along it
(opening 1.2 × length, shifted by ``offsets`` × width across), approaching along the table
normal, the fingertips half the height below the top (at most the finger depth, at least
5 mm above the table). An opening of the family beyond the gripper's limit is clamped to
the limit (``GraspFamily.clamp_opening``, always on): the search asks whether the object
*can* be grasped, and a 60 mm can fits an 85 mm gripper even though 1.5 × 60 mm does not.

The judge's parameters are its own and fixed (:class:`GraspFamily`, :class:`JudgeMargins`):
none of them is read from the planner's configuration, so that changing the planner's
tuning (``--set rigid.opening_factor=2``, ``rigid.clamp_opening=false``) changes the plans
and never the referee. Only the gripper's physical size and opening limit
(:class:`GripperModel`, from ``gripper.*``) come from the config: the hand the plans are
for is the hand they are judged with.
"""

from mgbt.geometry.polygon import points_polygon_distance, polygon_distance, sat_penetration
from mgbt.sim.judge.params import GraspFamily, GripperModel, JudgeMargins
from mgbt.sim.judge.plans import judge_plan
from mgbt.sim.judge.rules import (
    FAILURE_NAMES,
    NONE_FAILURES,
    PUSH_FAILURES,
    RIGID_FAILURES,
    TOWEL_FAILURES,
    Outcome,
    judge_rigid,
    judge_towel,
)
from mgbt.sim.judge.search import feasible_rigid_grasps, towel_graspable
from mgbt.sim.judge.shapes import Prism, Solid, TowelShape, grasp_volumes
from mgbt.sim.judge.truth import GroundTruth
from mgbt.sim.scene_format import MAX_SCENE_VALUE, SceneFormatError

__all__ = [
    "RIGID_FAILURES",
    "TOWEL_FAILURES",
    "PUSH_FAILURES",
    "NONE_FAILURES",
    "FAILURE_NAMES",
    "MAX_SCENE_VALUE",
    "JudgeMargins",
    "GripperModel",
    "GraspFamily",
    "Prism",
    "Solid",
    "TowelShape",
    "GroundTruth",
    "SceneFormatError",
    "Outcome",
    "grasp_volumes",
    "judge_plan",
    "judge_rigid",
    "judge_towel",
    "feasible_rigid_grasps",
    "towel_graspable",
    "sat_penetration",
    "polygon_distance",
    "points_polygon_distance",
]
