"""A towel pinch decided by contact: the pads collide with the cloth, hold what both of them
touch, and a lift that can lose it.

Why not friction alone: MuJoCo's soft contacts scale with the lighter side's mass. A cloth
vertex weighs ~0.1 g, a finger 0.3 kg, so a pad squeezing 15 N drives through a cloth layer
(measured: the fingers close to 0 mm on a 3 cm ridge with the default, a direct-stiffness
(negative solref) and a stiffer solimp contact; the stiffest blew the cloth up). The pads'
contacts therefore decide *which* vertices are caught, and a connect equality holds each caught
vertex to the hand:

* a vertex is **pinched** when both pads touch the same cloth across the closing axis: each pad
  touches a triangle of it on its inner half with a contact normal within 60° of the closing
  axis, and what the left pad touches is at most one mesh edge from what the right touches (the
  mesh is 2 cm: a fold between the pads is one or two triangles). The touched triangles'
  vertices are pinned, each anchored to the hand where it is;
* a pin is **released** when no pad has touched its vertex for ``RELEASE_STEPS`` steps (the
  pinch opened, or the cloth was pulled out of it), or when the pull of the towel on its pins
  exceeds what friction can hold, 2 x pad friction x the servo's grip force (the pinch
  **slips**: every pin of that towel goes — a towel snagged under a heavy object).

Fingertips pressed on flat cloth touch it from above (a vertical normal): no pinch, unless
closing drags the cloth into a fold that rises between the pads. A towel is **held up** when
at least ``PhysicsParams.towel_held_fraction`` of its vertices are 2 cm or more above the table
and touch nothing but the hand (no table, object or other towel under them).

What a towel plan asks of the hand (its ``press_m``, ``lift_axis``, ``closing_speed_mps``) is
read and checked by :func:`pinch_plan`; :func:`closing_at` closes the fingers at the plan's speed.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator, Mapping

import numpy as np

from mgbt.sim.physics.hand_run import HandRun as _Run


__all__ = ["PinchPlan", "pinch_plan", "closing_at", "Pinch", "held_fractions", "cloth_between", "pads_press_cloth", "pad_cloth_force", "pinch_masks", "lift_height", "RELEASE_STEPS", "OFF_TABLE_M"]

RELEASE_STEPS = 10  # 20 ms at the 2 ms step: a contact that flickers for a step does not let go
OFF_TABLE_M = 0.02  # a vertex this high above the table and touching nothing but the hand is up
SLIP_EVERY = 10  # read the pins' forces every 20 ms (reading MuJoCo's constraint rows costs ~1 ms)
SIDE_COS = 0.5  # a pad contact whose normal is within 60° of the closing axis is on its face
GUARD_FORCE_N = 1.0  # the guarded descent stops when the fingers press on cloth this hard


@dataclass
class _Towel:
    """One towel's flex: (E, 3) triangle vertex indices, (V,) pin equality ids, pin state."""

    tid: int
    flex: int
    elems: np.ndarray
    edges: np.ndarray  # (Ed, 2) vertex indices
    eq: np.ndarray
    pinned: np.ndarray  # (V,) bool
    untouched: np.ndarray  # (V,) int: steps since both fingers last touched a pinned vertex
    max_pinned: int = 0


def _flex_contacts(d, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Contacts in which one side is a flex: (k,) contact index, flex id, element id, the other
    side's geom (-1: another flex) and its flex (-1: a geom)."""
    if not n:
        e = np.zeros(0, np.int64)
        return e, e, e, e, e
    fl = np.asarray(d.contact.flex[:n])
    el = np.asarray(d.contact.elem[:n])
    g = np.asarray(d.contact.geom[:n])
    idx, side = [], []
    for k in (0, 1):  # a flex-flex contact is listed once per side
        s = np.nonzero(fl[:, k] >= 0)[0]
        idx.append(s)
        side.append(np.full(len(s), k))
    i, k = np.concatenate(idx), np.concatenate(side)
    return i, fl[i, k], el[i, k], g[i, 1 - k], fl[i, 1 - k]


class Pinch:
    """The pins of one towel grasp; :meth:`update` runs after every step."""

    def __init__(self, run: "_Run") -> None:
        w = run.w
        m = w.model
        self.run = run
        # what friction can carry: both pads squeeze with the servo's force limit
        self.hold_n = 2.0 * float(w.params.friction_finger) * float(w.servo.force)
        self.towels: dict[int, _Towel] = {}
        for tid in w.towel_ids:
            f = w.flex_of[tid]
            a, ne = int(m.flex_elemdataadr[f]), int(m.flex_elemnum[f])
            elems = np.asarray(m.flex_elem[a : a + 3 * ne]).reshape(ne, 3)
            ea, ed = int(m.flex_edgeadr[f]), int(m.flex_edgenum[f])
            edges = np.asarray(m.flex_edge[ea : ea + ed]).reshape(ed, 2)
            V = int(m.flex_vertnum[f])
            self.towels[tid] = _Towel(tid, f, elems, edges, w.pin_eq[tid], np.zeros(V, bool), np.zeros(V, np.int64))
        self.by_flex = {t.flex: t for t in self.towels.values()}
        self.slips: list[dict] = []
        self.steps = 0

    # ---- what touches what --------------------------------------------------------------
    def side_touch(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Per towel: ((V,) bool: vertices whose triangles the left pad touches on its inner half
        across the closing axis, the same for the right pad); also sets
        ``any_touch``: per towel (V,) bool, touched by a pad at all."""
        w, d = self.run.w, self.run.d
        i, fl, el, g, _ = _flex_contacts(d, d.ncon)
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.any_touch: dict[int, np.ndarray] = {}  # per towel (V,) bool: a pad touches it at all
        pads = np.isin(g, w.finger_geoms)
        if not pads.any():
            return out
        x = self.run.R[:, 0]  # closing axis: from the left finger toward the right
        i, fl, el, g = i[pads], fl[pads], el[pads], g[pads]
        pos = np.asarray(d.contact.pos)[i]  # (k, 3)
        nx = np.asarray(d.contact.frame)[i, :3] @ x  # (k,) normal along the closing axis
        sign = np.where(g == w.finger_geoms[0], 1.0, -1.0)  # the inner face looks toward the other pad
        inner = sign * np.einsum("kj,j->k", pos - d.geom_xpos[g], x) > 0.0  # not the pad's outer half
        face = inner & (np.abs(nx) >= SIDE_COS)  # a fingertip pressing cloth down squeezes nothing
        for f in np.unique(fl):
            t = self.by_flex.get(int(f))
            if t is None:
                continue
            mine = (fl == f) & (el >= 0)
            V = len(t.pinned)
            touched, left, right = np.zeros(V, bool), np.zeros(V, bool), np.zeros(V, bool)
            touched[t.elems[el[mine]].reshape(-1)] = True
            left[t.elems[el[mine & face & (sign > 0)]].reshape(-1)] = True
            right[t.elems[el[mine & face & (sign < 0)]].reshape(-1)] = True
            self.any_touch[t.tid] = touched
            out[t.tid] = (left, right)
        return out

    def pin_force(self, t: _Towel) -> float:
        """The load (N) that towel ``t``'s active pins carry now along the pad faces: their net
        force without its component along the closing axis (that one is the squeeze itself)."""
        d = self.run.d
        n = int(d.ne)  # equality rows come first in MuJoCo's constraint list
        if not n or not t.pinned.any():
            return 0.0
        ids = np.asarray(d.efc_id[:n])
        rows = np.nonzero(np.isin(ids, t.eq[t.pinned]))[0]
        if not len(rows):
            return 0.0
        # a connect's 3 rows are its world-frame force components, in order
        f = np.asarray(d.efc_force[:n])[rows].reshape(-1, 3).sum(axis=0)
        x = self.run.R[:, 0]
        return float(np.linalg.norm(f - (f @ x) * x))

    # ---- switching pins -----------------------------------------------------------------
    def _set(self, t: _Towel, verts: np.ndarray, on: bool) -> None:
        w, m, d = self.run.w, self.run.m, self.run.d
        if on:
            hb = w.hand_body
            Rh, ph = d.xmat[hb].reshape(3, 3), d.xpos[hb]
            pos = w.towel_vertices(t.tid)[verts]  # (k, 3)
            local = (pos - ph) @ Rh  # (k, 3) the vertex in the hand's frame: its anchor there
            for v, loc in zip(verts, local):
                e = int(t.eq[v])
                m.eq_data[e, 0:3] = 0.0  # on the vertex body's origin (the vertex itself)
                m.eq_data[e, 3:6] = loc
        for v in verts:
            d.eq_active[int(t.eq[v])] = 1 if on else 0
        t.pinned[verts] = on
        t.untouched[verts] = 0

    def _grown(self, t: _Towel, mask: np.ndarray) -> np.ndarray:
        """(V,) bool: ``mask`` and the vertices one mesh edge from it."""
        out = mask.copy()
        hit = mask[t.edges[:, 0]] | mask[t.edges[:, 1]]
        out[t.edges[hit].reshape(-1)] = True
        return out

    def update(self) -> None:
        self.steps += 1
        touch = self.side_touch()
        for t in self.towels.values():
            left, right = touch.get(t.tid, (None, None))
            # both pads on the same cloth: what one touches is at most one edge from what the
            # other touches (the mesh is 2 cm: a fold between the pads is one or two triangles)
            both = left is not None and bool((self._grown(t, left) & right).any())
            if both:
                new = np.nonzero((left | right) & ~t.pinned)[0]
                if len(new):
                    self._set(t, new, True)
            if t.pinned.any():
                # a pinned vertex sits between the pads until they open or it is pulled out
                held = self.any_touch.get(t.tid, np.zeros(len(t.pinned), bool))
                t.untouched[t.pinned & held] = 0
                t.untouched[t.pinned & ~held] += 1
                gone = np.nonzero(t.pinned & (t.untouched > RELEASE_STEPS))[0]
                if len(gone):
                    self._set(t, gone, False)
            t.max_pinned = max(t.max_pinned, int(t.pinned.sum()))
            if t.pinned.any() and self.steps % SLIP_EVERY == 0:
                pull, hold = self.pin_force(t), self.hold_n
                if pull > hold:  # friction cannot carry the towel's pull: it slips
                    self.slips.append({"towel": t.tid, "pull_n": round(pull, 3), "hold_n": round(hold, 3),
                                       "hand_z": round(float(self.run.hand_pos()[2]), 3)})
                    self._set(t, np.nonzero(t.pinned)[0], False)

    def release_all(self) -> None:
        for t in self.towels.values():
            if t.pinned.any():
                self._set(t, np.nonzero(t.pinned)[0], False)

    def pinned(self) -> dict[int, int]:
        """{towel id: vertices pinned now} for towels with any."""
        return {t.tid: int(t.pinned.sum()) for t in self.towels.values() if t.pinned.any()}

    def ever_pinned(self) -> dict[int, int]:
        """{towel id: most vertices pinned at once} for towels ever pinched."""
        return {t.tid: t.max_pinned for t in self.towels.values() if t.max_pinned}

    def reach(self, tid: int) -> float:
        """The farthest vertex of towel ``tid`` from its pinned vertices' centre (m): how far
        the towel can hang below the pinch."""
        v = self.run.w.towel_vertices(tid)
        t = self.towels[tid]
        c = v[t.pinned].mean(axis=0) if t.pinned.any() else v.mean(axis=0)
        return float(np.max(np.linalg.norm(v - c, axis=1)))


def held_fractions(run: "_Run") -> dict[int, float]:
    """Per towel: the share of its vertices held up (at least ``OFF_TABLE_M`` above the table
    and touching nothing but the hand)."""
    w, d = run.w, run.d
    _, fl, el, g, other_fl = _flex_contacts(d, d.ncon)
    hand = np.isin(g, w.hand_geoms) & (other_fl < 0)
    out = {}
    for tid in w.towel_ids:
        f = w.flex_of[tid]
        m = w.model
        a, ne = int(m.flex_elemdataadr[f]), int(m.flex_elemnum[f])
        elems = np.asarray(m.flex_elem[a : a + 3 * ne]).reshape(ne, 3)
        v = w.towel_vertices(tid)
        supported = np.zeros(len(v), bool)
        mine = (fl == f) & ~hand & (el >= 0)
        supported[elems[el[mine]].reshape(-1)] = True
        out[tid] = float(np.mean((v[:, 2] >= OFF_TABLE_M) & ~supported))
    return out


def pinch_masks(run: "_Run", opening: float) -> dict[int, np.ndarray]:
    """Per towel: (V,) bool, its vertices in the region between the open fingers (between their
    inner faces, across the finger width grown by half the vertex spacing, from a finger depth
    above the fingertips to just below them). Only the guarded descent uses it: where to stop."""
    w = run.w
    g = w.gripper
    hp = run.hand_pos()
    spacing, r = w.params.towel_spacing_m, w.params.towel_radius_m
    out = {}
    for tid in w.towel_ids:
        local = (w.towel_vertices(tid) - hp) @ run.R  # (V, 3) hand coordinates, z toward the table
        out[tid] = (
            (np.abs(local[:, 0]) <= 0.5 * opening + r)
            & (np.abs(local[:, 1]) <= 0.5 * g.finger_width_m + 0.5 * spacing)
            & (local[:, 2] <= r + 0.004)
            & (local[:, 2] >= -g.finger_depth_m)
        )
    return out


def pad_cloth_force(run: "_Run") -> float:
    """The summed normal force (N) of the fingers' contacts with cloth now."""
    import mujoco

    i, _, _, g, _ = _flex_contacts(run.d, run.d.ncon)
    f6, total = np.zeros(6), 0.0
    for ci in i[np.isin(g, run.w.finger_geoms)]:
        mujoco.mj_contactForce(run.m, run.d, int(ci), f6)
        total += abs(float(f6[0]))
    return total


def pads_press_cloth(run: "_Run") -> bool:
    """The fingers press on cloth with at least ``GUARD_FORCE_N``: the guarded descent stops
    (cloth hanging in the air gives way; cloth on the table or an object pushes back)."""
    return pad_cloth_force(run) >= GUARD_FORCE_N


def cloth_between(run: "_Run", opening: float) -> bool:
    """Any cloth vertex lies between the open fingers (:func:`pinch_masks`)."""
    return any(m.any() for m in pinch_masks(run, opening).values())


def lift_height(reach: float, minimum: float, cap: float = 0.5) -> float:
    """How far to lift a pinched towel: until it can hang free below the pinch (its reach plus
    5 cm), at least ``minimum``, at most ``cap`` (m)."""
    if not math.isfinite(reach):
        return minimum
    return float(min(max(minimum, reach + 0.05), cap))


@dataclass(frozen=True)
class PinchPlan:
    """What a towel pinch's plan asks of the hand: ``press_m`` (m) the guarded descent's reach,
    ``lift_axis`` (3,) the lift's unit direction (base frame), ``closing_speed_mps`` each
    finger's closing speed (None: the hand's own)."""

    press_m: float
    lift_axis: np.ndarray
    closing_speed_mps: float | None


def pinch_plan(grasp: Mapping[str, Any], R: np.ndarray, up: np.ndarray, press_m: float, top_speed: float) -> PinchPlan:
    """Read a ``grasp_towel`` plan's ``press_m`` (else ``press_m``), ``lift_axis`` (camera frame,
    turned by ``R`` (3, 3); else ``up`` (3,), straight up) and ``closing_speed_mps`` (never above
    ``top_speed``, the referee's hand). Raises ValueError (a bad plan) for a negative press, a
    lift less than 30 deg above the table or a speed that is not positive."""
    v = grasp.get("press_m")
    press = press_m if v is None else float(v)
    if not math.isfinite(press) or press < 0:
        raise ValueError("bad press_m")
    lift = np.asarray(up, float)
    if grasp.get("lift_axis") is not None:
        a = R @ np.asarray(grasp["lift_axis"], float).reshape(3)
        n = float(np.linalg.norm(a))
        if not math.isfinite(n) or n < 1e-9 or float(a @ up) / n < 0.5:
            raise ValueError("lift_axis less than 30 deg above the table")
        lift = a / n
    s = grasp.get("closing_speed_mps")
    speed = None if s is None else float(s)
    if speed is not None and (not math.isfinite(speed) or speed <= 0):
        raise ValueError("bad closing_speed_mps")
    return PinchPlan(press, lift, None if speed is None else min(speed, float(top_speed)))


@contextmanager
def closing_at(run: "_Run", speed: float | None) -> Iterator[None]:
    """Within it, the fingers close at ``speed`` (m/s; None: as they are): the joints' damping
    becomes the servo's force over it (the servo's top speed), restored after."""
    w, m = run.w, run.m
    before = [float(m.dof_damping[v]) for v in w.finger_dof]
    if speed is not None:
        for v in w.finger_dof:
            m.dof_damping[v] = float(w.servo.force) / speed
    try:
        yield
    finally:
        for v, c in zip(w.finger_dof, before):
            m.dof_damping[v] = c
