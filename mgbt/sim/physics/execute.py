"""Execute one plan in a :class:`~mgbt.sim.physics.world.World` and name what happened.

The plan is the ``mgbt.plan/v1`` dict (camera frame); it is moved into the base frame with the
world's ``T_base_camera``. The hand moves kinematically along straight lines at fixed speeds.

``grasp_rigid``: the hand comes down along the plan's approach axis from 8 cm above
``position``, open to ``opening`` (at most the gripper's limit), closes under its force limit,
lifts 10 cm and holds. Outcomes, first that holds in this order:

* ``collision``     a finger or the palm touched an object on the way down (a neighbour, or the
  target itself: a finger landing on it), or the palm (the hand's body) did while the fingers
  closed;
* ``fell_off``      an object that was on the table is off it at the end (centre below the top
  or past its edge: :meth:`World.off_table`), dropped or knocked off;
* ``multi_object``  more than one object was lifted;
* ``slipped``       the fingers closed on an object but it was not held up at the end;
* ``miss``          nothing was lifted and nothing was between the fingers when they closed;
* success: exactly one object lifted 5 cm or more and still touching a finger: the *target*.

``grasp_towel``: open to ``opening``, come down to ``position`` (never below 1 mm above the
table: a real controller stops on it; where the pads press no cloth yet, a guarded move presses
on at most 3 cm), close, lift until the towel can hang free below the pinch (its
reach from the pinch plus 5 cm, 15-50 cm) and hold 0.3 s. A plan's ``press_m`` bounds the
guarded move instead of 3 cm (0: none), and its ``lift_axis`` (camera frame, at least 30° above
the table) is the lift's direction (a peel), lifting as far along it as the towel must rise;
its ``closing_speed_mps`` is the fingers' (no faster than the referee's hand). The fingers collide with the cloth
all along; the pads hold the cloth that both of them touch across the closing axis, by a
connect constraint per vertex switched on and off by contact and by friction's limit
(:mod:`mgbt.sim.physics.cloth_grasp`: why, and the rules). Rigid objects stay physical.
Outcomes, in this order:

* ``missed_cloth``  the pads never held any cloth (they closed beside it, over it, or pressed
  on flat cloth from above);
* ``dragged_object`` a rigid object moved more than 1 cm (``detail.dragged`` names them; one
  dragged off the table is also in ``detail.fell_off``);
* ``dropped_cloth`` the pads held cloth, but at the end less than
  ``PhysicsParams.towel_held_fraction`` (70%) of the towel's vertices hang free of the table and
  everything but the hand: the pinch slipped, the cloth was pulled out of it, or a corner came
  up and the rest stayed;
* success: a towel held up that way and nothing else moved. ``removed_towel`` is the towel held
  up (also when it dragged an object: it left the table); a towel that is not held up stays.

``push``: the closed fingers (closing axis ``push.closing_axis``, else the push direction) come
down at ``start`` from 8 cm above, move to ``end`` as a guarded move under a force limit (the
hand stops where the mean contact force over 50 ms exceeds 30 N: :mod:`mgbt.sim.physics.push`;
``detail.force`` says whether it stopped), and go up. Outcomes:

* ``landed``        a finger or the palm touched an object on the way down;
* ``fell_off``      an object was shoved (or knocked) off the table;
* ``lifted_object`` an object ended more than 2 cm higher than it started;
* ``out_of_view``   an object the camera saw before the push is out of its view after it
  (its centre projected outside the image; not judged where the camera has no ``K``);
* ``shoved_neighbour`` an object other than the target moved more than 2 cm
  (``detail.shoved`` names them);
* ``not_moved``     the target (the object whose footprint holds ``end``, else the nearest to
  it) moved less than 1 cm along the push direction (a push stopped by the force limit
  before it moved its target is this);
* success: otherwise. A push is for the grasp after it: where a planner is at hand (the
  bench, :mod:`mgbt.sim.physics.after_push`), a push that passes these rules is then
  ``no_grasp_after`` unless the planner's next plan, on a frame of the world at rest after
  the push, is a rigid grasp of the target.

``none``: nothing is executed; the outcome is ``none`` and not counted as an attempt.

``sim_unstable``: MuJoCo met NaN or huge accelerations and reset its state during the run; the
outcome is void (the simulator's failure, not the plan's) and counted apart.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from mgbt.geometry.gripper_frame import gripper_frame
from mgbt.sim.physics.cloth_grasp import Pinch, closing_at, held_fractions, lift_height, pads_press_cloth, pinch_plan
from mgbt.sim.physics.push import PushLimits, force_limited_move, in_camera_view, shoved
from mgbt.sim.physics.world import World, points_in_polygon

__all__ = [
    "RIGID_OUTCOMES",
    "TOWEL_OUTCOMES",
    "PUSH_OUTCOMES",
    "PhysicsOutcome",
    "execute_plan",
    "hand_rotation",
]

RIGID_OUTCOMES = ("collision", "fell_off", "multi_object", "slipped", "miss")
TOWEL_OUTCOMES = ("missed_cloth", "dragged_object", "dropped_cloth")
PUSH_OUTCOMES = ("landed", "fell_off", "lifted_object", "out_of_view", "shoved_neighbour", "not_moved")
SIM_FAILURES = ("sim_unstable",)

APPROACH_HEIGHT_M = 0.08
RIGID_LIFT_M = 0.10
TOWEL_LIFT_M = 0.15
DESCENT_SPEED = 0.25  # m/s
LIFT_SPEED = 0.25
TOWEL_LIFT_SPEED = 0.4  # a towel is lifted 15-50 cm (until it hangs free): an arm's usual speed
PUSH_SPEED = 0.15
CLOSE_S = 0.35
HOLD_S = 0.3
LIFTED_M = 0.05  # an object this much higher than it started is lifted
DRAG_M = 0.01  # an object that moved this far was dragged
GUARDED_M = 0.03  # a towel pinch presses on at most this far below its planned position
PUSH_MOVED_M = 0.01
PUSH_LIFTED_M = 0.02



@dataclass
class PhysicsOutcome:
    """What happened when a plan was executed.

    Attributes:
        action: the plan's action.
        success: the plan did what it meant to.
        failure: the first failing rule (None on success).
        failures: every failing rule, in rule order.
        target: the object id the grasp or push acted on (lifted, or pushed), if any.
        lifted: object ids lifted and held (a rigid grasp) or taken away with a towel.
        removed_towel: the towel id a successful towel grasp took away.
        detail: what the simulator saw.
        sim_s, wall_s: simulated and wall-clock seconds of the execution.
    """

    action: str
    success: bool
    failure: str | None = None
    failures: tuple[str, ...] = ()
    target: int | None = None
    lifted: tuple[int, ...] = ()
    removed_towel: int | None = None
    detail: dict = field(default_factory=dict)
    sim_s: float = 0.0
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return {
            "action": self.action,
            "success": self.success,
            "failure": self.failure,
            "failures": list(self.failures),
            "target": self.target,
            "lifted": list(self.lifted),
            "removed_towel": self.removed_towel,
            "detail": self.detail,
            "sim_s": round(self.sim_s, 3),
            "wall_s": round(self.wall_s, 4),
        }


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float).reshape(3)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError("zero or non-finite direction")
    return v / n


def hand_rotation(closing_axis: np.ndarray, approach_axis: np.ndarray) -> np.ndarray:
    """(3, 3) hand axes as columns: the plan's gripper frame (:func:`mgbt.geometry.gripper_frame.gripper_frame`:
    x = closing axis made orthogonal to z, z = approach, y = z × x); a closing axis along the
    approach gets any x across it."""
    z = _unit(approach_axis)
    x = np.asarray(closing_axis, float).reshape(3)
    if np.linalg.norm(x - (x @ z) * z) < 1e-9:  # closing along the approach: any x across it
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    return gripper_frame(x, approach_axis)


class _Run:
    """One execution: moves the hand, records contacts and time."""

    def __init__(self, world: World) -> None:
        self.w = world
        self.m, self.d = world.model, world.data
        self.dt = float(self.m.opt.timestep)
        self.pinch: Pinch | None = None  # a towel grasp's pins, updated after every step
        self.R = np.eye(3)
        self.steps = 0

    def place(self, pos: np.ndarray, R: np.ndarray, opening: float) -> None:
        """Put the hand at ``pos`` with axes ``R``, fingers at ``opening``, at rest."""
        import mujoco

        self.R = R
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
        self.d.mocap_quat[self.w.hand_mocap] = q
        self.d.mocap_pos[self.w.hand_mocap] = pos
        a, v = self.w.hand_qpos, self.w.hand_dof
        self.d.qpos[a : a + 3] = pos
        self.d.qpos[a + 3 : a + 7] = q
        self.d.qvel[v : v + 6] = 0.0
        self.set_opening(opening, now=True)
        # the body (palm) keeps the hand model's size whatever the opening, as a real hand's does
        mujoco.mj_forward(self.m, self.d)

    def set_opening(self, opening: float, now: bool = False, squeeze: bool = True) -> None:
        """Drive the fingers to ``opening``. Closing (opening 0) with ``squeeze``, the target lies
        past the closed position so that an object is squeezed with the hand's force; without,
        the target is the closed position (a towel pinch: the pins hold the cloth, and a full
        squeeze on pinned vertices reads as their load, :mod:`~mgbt.sim.physics.cloth_grasp`)."""
        half = 0.5 * self.w.gripper.max_opening_m
        q = float(np.clip(half - 0.5 * opening, 0.0, half))
        self.d.ctrl[:] = self.w.servo.close_q if opening <= 0.0 and squeeze else q
        if now:
            for a, v in zip(self.w.finger_qpos, self.w.finger_dof):
                self.d.qpos[a] = q
                self.d.qvel[v] = 0.0

    def opening(self) -> float:
        q = sum(float(self.d.qpos[a]) for a in self.w.finger_qpos)
        return self.w.gripper.max_opening_m - q

    def hand_pos(self) -> np.ndarray:
        return self.d.mocap_pos[self.w.hand_mocap].copy()

    def _advance(self, watch: set[int] | None, geoms: tuple[int, ...] | None = None) -> None:
        import mujoco

        mujoco.mj_step(self.m, self.d)
        self.steps += 1
        if self.pinch is not None:
            self.pinch.update()
        if watch is not None:
            watch |= self.objects_touching(self.w.hand_geoms if geoms is None else geoms)

    def contacts_of(self, geoms: tuple[int, ...]) -> np.ndarray:
        """(k, 2) ``(one of geoms, the other geom)`` of every contact now in which exactly one
        side is one of ``geoms``; the other is -1 for cloth (a flex)."""
        n = self.d.ncon
        if not n:
            return np.zeros((0, 2), np.int64)
        g = np.asarray(self.d.contact.geom[:n])
        mine = np.isin(g, geoms)
        one = mine[:, 0] ^ mine[:, 1]
        g, first = g[one], mine[one, 0]
        return np.stack([np.where(first, g[:, 0], g[:, 1]), np.where(first, g[:, 1], g[:, 0])], axis=1)

    def objects_touching(self, geoms: tuple[int, ...]) -> set[int]:
        """Object ids in contact with any of ``geoms`` now."""
        get = self.w.geom_object.get
        return {oid for oid in (get(int(o)) for o in self.contacts_of(geoms)[:, 1]) if oid is not None}

    def move(self, to: np.ndarray, speed: float, watch: set[int] | None = None) -> None:
        start = self.hand_pos()
        to = np.asarray(to, float)
        dist = float(np.linalg.norm(to - start))
        n = max(1, int(math.ceil(dist / (speed * self.dt))))
        for i in range(1, n + 1):
            self.d.mocap_pos[self.w.hand_mocap] = start + (to - start) * (i / n)
            self._advance(watch)

    def fingers_touch_solid(self) -> bool:
        """A finger (pad or link) touches the table or an object now (cloth does not count)."""
        other = self.contacts_of(self.w.finger_parts)[:, 1]
        return bool(np.any((other >= 0) & ~np.isin(other, self.w.hand_geoms)))

    def guarded_move(self, to: np.ndarray, speed: float, stop: Callable[[], bool]) -> bool:
        """Move toward ``to`` until ``stop()`` (True) or a finger meets the table or an object
        (False)."""
        start = self.hand_pos()
        to = np.asarray(to, float)
        n = max(1, int(math.ceil(float(np.linalg.norm(to - start)) / (speed * self.dt))))
        for i in range(1, n + 1):
            self.d.mocap_pos[self.w.hand_mocap] = start + (to - start) * (i / n)
            self._advance(None)
            if stop():
                return True
            if self.fingers_touch_solid():
                return False
        return False

    def wait(self, seconds: float, watch: set[int] | None = None, geoms: tuple[int, ...] | None = None) -> None:
        """Step for ``seconds``; ``watch`` collects the objects ``geoms`` (default: the whole
        hand) touch."""
        for _ in range(max(1, int(round(seconds / self.dt)))):
            self._advance(watch, geoms)

    def between_fingers(self) -> list[int]:
        """Object ids that touch both fingers now."""
        left, right = self.w.side_parts
        return sorted(self.objects_touching(left) & self.objects_touching(right))

    def touching_fingers(self) -> list[int]:
        """Object ids that touch either finger (pad or link) now."""
        return sorted(self.objects_touching(self.w.finger_parts))


def _camera_to_base(world: World) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(world.state.camera.get("T_base_camera", np.eye(4)), float).reshape(4, 4)
    return T[:3, :3], T[:3, 3]


def _point(R: np.ndarray, t: np.ndarray, p: Any) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(a)):
        raise ValueError("non-finite point")
    return R @ a + t


def _outcome(action: str, fails: list[str], order: tuple[str, ...], **kw: Any) -> PhysicsOutcome:
    ordered = tuple(f for f in order if f in fails)
    return PhysicsOutcome(action, not ordered, ordered[0] if ordered else None, ordered, **kw)


def execute_plan(world: World, plan: Mapping[str, Any]) -> PhysicsOutcome:
    """Execute ``plan`` (``mgbt.plan/v1`` dict, camera frame) in ``world``; the world is changed.

    A malformed plan is the outcome ``bad_plan``; ``none`` runs nothing.
    """
    t0 = time.perf_counter()
    action = str(plan.get("action"))
    run = _Run(world)
    try:
        R, t = _camera_to_base(world)
        if action == "grasp_rigid":
            out = _grasp_rigid(run, R, t, plan["grasp"])
        elif action == "grasp_towel":
            out = _grasp_towel(run, R, t, plan["grasp"])
        elif action == "push":
            out = _push(run, R, t, plan["push"])
        elif action == "none":
            out = PhysicsOutcome("none", False, "none", ("none",))
        else:
            out = PhysicsOutcome(action, False, "bad_plan", ("bad_plan",), detail={"error": f"unknown action {action!r}"})
    except (KeyError, TypeError, ValueError) as exc:
        out = PhysicsOutcome(action, False, "bad_plan", ("bad_plan",), detail={"error": f"{type(exc).__name__}: {exc}"})
    if world.unstable:  # MuJoCo reset the state mid-run: whatever it measured is void
        out = PhysicsOutcome(action, False, "sim_unstable", ("sim_unstable",), detail={"was": out.failure or "success", **out.detail})
    out.sim_s = run.steps * run.dt
    out.wall_s = time.perf_counter() - t0
    return out


def _grasp_frame(R: np.ndarray, t: np.ndarray, grasp: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    p = _point(R, t, grasp["position"])
    Rh = hand_rotation(R @ np.asarray(grasp["closing_axis"], float), R @ np.asarray(grasp["approach_axis"], float))
    o = float(grasp["opening"])
    if not math.isfinite(o) or o < 0:
        raise ValueError("bad opening")
    return p, Rh, o


def _rise(world: World, before: dict[int, np.ndarray]) -> dict[int, float]:
    now = world.object_positions()
    return {oid: float(now[oid][2] - before[oid][2]) for oid in before}


def _grasp_rigid(run: _Run, R: np.ndarray, t: np.ndarray, grasp: Mapping[str, Any]) -> PhysicsOutcome:
    w = run.w
    p, Rh, o = _grasp_frame(R, t, grasp)
    o = min(o, w.gripper.max_opening_m)
    up = -Rh[:, 2]
    before = w.object_positions()
    was_off = set(w.off_table())
    run.place(p + APPROACH_HEIGHT_M * up, Rh, o)
    touched: set[int] = set()
    run.move(p, DESCENT_SPEED, touched)
    run.set_opening(0.0)
    # the hand settles onto its target as the fingers close (the weld lags the descent by a few
    # mm): the body meeting anything then is a collision too
    run.wait(CLOSE_S, touched, (w.palm_geom,))
    held = run.between_fingers()
    run.move(p + RIGID_LIFT_M * up, LIFT_SPEED)
    run.wait(HOLD_S)
    rise = _rise(w, before)
    # lifted = up with the hand and still touching a finger (an object flung up is not held)
    touching = set(run.touching_fingers())
    lifted = sorted(oid for oid, dz in rise.items() if dz >= LIFTED_M and oid in touching)
    fell = sorted(set(w.off_table()) - was_off - set(lifted))  # a held object is above the table, not off it
    fails = []
    if touched:
        fails.append("collision")
    if fell:
        fails.append("fell_off")
    if len(lifted) > 1:
        fails.append("multi_object")
    if not lifted:
        fails.append("slipped" if held else "miss")
    detail = {
        "touched": sorted(touched),
        "between_fingers": held,
        "rise": {str(k): round(v, 4) for k, v in rise.items() if abs(v) > 1e-3},
        "closed_opening": round(run.opening(), 4),
        "fell_off": fell,
    }
    target = lifted[0] if len(lifted) == 1 else (held[0] if held else None)
    return _outcome("grasp_rigid", fails, RIGID_OUTCOMES, target=target, lifted=tuple(lifted), detail=detail)


def _grasp_towel(run: _Run, R: np.ndarray, t: np.ndarray, grasp: Mapping[str, Any]) -> PhysicsOutcome:
    w = run.w
    p, Rh, o = _grasp_frame(R, t, grasp)
    o = min(o, w.gripper.max_opening_m)
    up = -Rh[:, 2]
    # the plan's descent, lift and closing, checked before anything moves
    asked = pinch_plan(grasp, R, up, GUARDED_M, float(w.params.finger_speed_mps))
    reach, lift, speed = asked.press_m, asked.lift_axis, asked.closing_speed_mps
    # a real controller stops on the table: fingertips no lower than 1 mm above it
    lowest = 0.001
    if p[2] < lowest:
        p = p + (lowest - p[2]) / max(float(up[2]), 1e-6) * up
    before = w.object_positions()
    was_off = set(w.off_table())
    # the towel grasp's own step (PhysicsParams.towel_timestep): the cloth costs most per step
    run.m.opt.timestep = run.dt = float(w.params.towel_timestep)
    run.place(p + APPROACH_HEIGHT_M * up, Rh, o)
    run.move(p, DESCENT_SPEED)
    # A compliant pinch: where the cloth lies lower than planned, press on down until the
    # fingers press on it (1 N: cloth on the table or an object pushes back, a grazed crest
    # gives way), at most the plan's press_m further (GUARDED_M where it has none) and never
    # below 1 mm above the table, as a robot does with a force-guarded move. The fingers touch
    # the cloth all along (they push it).
    z0 = float(run.hand_pos()[2])
    if reach > 0.0 and not pads_press_cloth(run):
        down = -up
        room = (p[2] - lowest) / max(-float(down[2]), 1e-6)
        run.guarded_move(p + min(reach, max(room, 0.0)) * down, 0.5 * DESCENT_SPEED, lambda: pads_press_cloth(run))
    pressed = z0 - float(run.hand_pos()[2])
    # close: the pads hold what both touch (cloth_grasp.Pinch), from now until the end
    run.pinch = pinch = Pinch(run)
    with closing_at(run, speed):  # the plan's closing speed, held through the lift
        run.set_opening(0.0, squeeze=False)
        run.wait(CLOSE_S if speed is None else max(CLOSE_S, 0.5 * o / speed + 0.1))  # closed, then 0.1 s to settle
        closed = pinch.pinned()
        # lift until the pinched towel can hang free below the pinch (a towel lifted 15 cm by
        # its middle still lies half on the table), along the plan's lift axis (a peel), as far
        # as it takes to rise that high
        grip = max(closed, key=lambda k: closed[k]) if closed else None
        height = lift_height(pinch.reach(grip), TOWEL_LIFT_M) if grip is not None else TOWEL_LIFT_M
        run.move(run.hand_pos() + height / float(lift @ up) * lift, TOWEL_LIFT_SPEED)
        run.wait(HOLD_S)
    held = held_fractions(run)
    need = float(w.params.towel_held_fraction)
    up_towels = [tid for tid, f in held.items() if f >= need]
    towel = max(up_towels, key=lambda k: held[k]) if up_towels else None
    now = w.object_positions()
    moved = {oid: float(np.linalg.norm(now[oid] - before[oid])) for oid in before}
    dragged = sorted(oid for oid, dist in moved.items() if dist > DRAG_M)
    ever = pinch.ever_pinned()
    fails = []
    if not ever:
        fails.append("missed_cloth")
    if dragged:
        fails.append("dragged_object")
    if ever and towel is None:
        fails.append("dropped_cloth")
    detail = {
        "pinched_vertices": {str(k): v for k, v in ever.items()},
        "pinned_at_close": {str(k): v for k, v in closed.items()},
        "pinned_at_end": {str(k): v for k, v in pinch.pinned().items()},
        "held_fraction": {str(k): round(v, 3) for k, v in held.items()},
        "lift_m": round(height, 3),
        "lift_axis": [round(float(c), 3) for c in lift],
        "closing_speed_mps": None if speed is None else round(speed, 3),
        "guarded_m": round(pressed, 4),
        "slips": pinch.slips[:5],  # the first (each slip releases every pin: few follow)
        "dragged": dragged,
        "moved": {str(k): round(v, 4) for k, v in moved.items() if v > 1e-3},
        "fell_off": sorted(set(w.off_table()) - was_off),
    }
    lifted = tuple(oid for oid, dz in _rise(w, before).items() if dz >= LIFTED_M)
    pinch.release_all()
    run.pinch = None
    run.m.opt.timestep = w.params.timestep
    return _outcome(
        "grasp_towel", fails, TOWEL_OUTCOMES, target=None, lifted=lifted, removed_towel=towel, detail=detail
    )


def _edge_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance of the point ``p`` (2,) to the segment ``a``-``b`` (2,)."""
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def _push_target(world: World, end: np.ndarray) -> int | None:
    best, target = math.inf, None
    for o in world.snapshot().objects:
        fp = o.footprint()
        if points_in_polygon(end[None, :2], fp)[0]:
            return o.id
        # to its outline's edges: a long box's corners lie far from a push ending beside its middle
        d = min(float(_edge_distance(end[:2], fp[i], fp[(i + 1) % len(fp)])) for i in range(len(fp)))
        if d < best:
            best, target = d, o.id
    return target if best < 0.05 else None


def _push(run: _Run, R: np.ndarray, t: np.ndarray, push: Mapping[str, Any], limits: PushLimits = PushLimits()) -> PhysicsOutcome:
    w = run.w
    start = _point(R, t, push["start"])
    end = _point(R, t, push["end"])
    d = end - start
    d[2] = 0.0
    direction = _unit(d)
    closing = R @ np.asarray(push.get("closing_axis") or push.get("direction"), float)
    approach = R @ np.asarray(push["approach_axis"], float) if push.get("approach_axis") is not None else np.array([0.0, 0.0, -1.0])
    Rh = hand_rotation(closing, approach)
    up = -Rh[:, 2]
    target = _push_target(w, end)
    before = w.object_positions()
    was_off = set(w.off_table())
    ids = sorted(before)
    seen = in_camera_view(w.state.camera, np.array([before[k] for k in ids]).reshape(-1, 3))
    run.place(start + APPROACH_HEIGHT_M * up, Rh, 0.0)
    landed: set[int] = set()
    run.move(start, DESCENT_SPEED, landed)
    force = force_limited_move(run, end, PUSH_SPEED, limits)
    run.move(run.hand_pos() + APPROACH_HEIGHT_M * up, DESCENT_SPEED)
    run.wait(0.1)
    now = w.object_positions()
    rise = _rise(w, before)
    moved_along = float((now[target] - before[target]) @ direction) if target is not None else 0.0
    fell = sorted(set(w.off_table()) - was_off)
    left_view: list[int] = []
    if seen is not None:
        still = in_camera_view(w.state.camera, np.array([now[k] for k in ids]).reshape(-1, 3))
        left_view = [k for k, a, b in zip(ids, seen, still) if a and not b and k not in fell]
    pushed_aside = shoved({k: v for k, v in before.items() if k not in was_off}, now, target, limits)
    fails = []
    if landed:
        fails.append("landed")
    if fell:
        fails.append("fell_off")
    if any(dz > PUSH_LIFTED_M for dz in rise.values()):
        fails.append("lifted_object")
    if left_view:
        fails.append("out_of_view")
    if pushed_aside:
        fails.append("shoved_neighbour")
    if moved_along < PUSH_MOVED_M:
        fails.append("not_moved")
    detail = {
        "landed_on": sorted(landed),
        "moved_along": round(moved_along, 4),
        "fell_off": fell,
        "out_of_view": left_view,
        "shoved": {str(k): v for k, v in pushed_aside.items()},
        "force": force,
        "moved": {str(k): round(float(np.linalg.norm(now[k] - before[k])), 4) for k in before if np.linalg.norm(now[k] - before[k]) > 1e-3},
    }
    return _outcome("push", fails, PUSH_OUTCOMES, target=target, detail=detail)
