"""The push's force limit and what a push may disturb: helpers of
:func:`~mgbt.sim.physics.execute.execute_plan`'s ``push``.

**The force limit.** The hand is a body welded to a mocap target that moves along straight
lines: left alone, the weld drives it wherever it is told with whatever force it takes, so a
push into a heavy or blocked object squeezes the target out at metres per second (measured:
a can 1 mm from a 100 kg block saw 1.2 kN over 50 ms and came out more than 2 cm up). A real arm
pushing under position control stops when its wrist force passes a threshold (a guarded move;
libfranka's examples set a Franka arm's Cartesian collision
thresholds at 20-25 N). So the push moves as a guarded move:
each step the normal forces of every contact between the hand (fingers, palm) and anything but
the table are summed (:func:`hand_contact_force`, what a wrist force sensor reads, less the
hand's own weight); when their mean over the last :attr:`PushLimits.window_s` exceeds
:attr:`PushLimits.force_limit_n`, the hand stops where it is (its mocap target is set to its
actual position, so the weld stops pulling) and the push ends there.

The mean over a window, not a single step, because the hand is position-driven: a free object
it meets is struck, flies ahead and is struck again, each strike one or two steps of 20-220 N
(a 1.5 kg box met at 0.15 m/s: 219 N for one 2 ms step); over 50 ms these average to 3 N (a
0.25 kg can) and 13 N (the 1.5 kg box, whose sliding friction alone is 7.4 N), while a blocked
push averages hundreds of newtons within 10 ms. 30 N over 50 ms passes every free push of the
outcome tests and stops the blocked one 6 mm after it first touched the can.

**What a push may disturb** (:func:`shoved`, :func:`in_camera_view`): a neighbour (any object
but the target) displaced more than :attr:`PushLimits.neighbour_m` (2 cm), and any object
the camera saw before the push and does not see after (its centre projected outside the image
or behind the camera), are failures: a push is to free its target, not to rearrange the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mgbt.sim.physics.hand_run import HandRun as _Run

__all__ = ["PushLimits", "hand_contact_force", "force_limited_move", "in_camera_view", "shoved"]


@dataclass(frozen=True)
class PushLimits:
    """The pusher's limits (the simulator's, never the planner's).

    Attributes:
        force_limit_n: the hand stops when the mean contact force over ``window_s`` exceeds this.
        window_s: the window of that mean (s).
        neighbour_m: an object other than the target displaced more than this was shoved.
    """

    force_limit_n: float = 30.0
    window_s: float = 0.05
    neighbour_m: float = 0.02


def hand_contact_force(run: "_Run") -> float:
    """Sum of the normal forces (N) of every contact between a hand geom and anything but the
    table (objects, cloth, the floor) now: what a wrist force sensor would read."""
    import mujoco

    d, m, w = run.d, run.m, run.w
    n = d.ncon
    if not n:
        return 0.0
    g = np.asarray(d.contact.geom[:n])
    hand = np.isin(g, w.hand_geoms)
    one = hand[:, 0] ^ hand[:, 1]  # the fingers touching each other or the palm are the hand's own
    other = np.where(hand[:, 0], g[:, 1], g[:, 0])
    rows = np.nonzero(one & (other != w.table_geom))[0]
    f6 = np.zeros(6)
    total = 0.0
    for i in rows:
        mujoco.mj_contactForce(m, d, int(i), f6)
        total += abs(float(f6[0]))
    return total


def force_limited_move(run: "_Run", to: np.ndarray, speed: float, limits: PushLimits = PushLimits()) -> dict:
    """Move the hand in a straight line to ``to`` (3,) at ``speed`` (m/s), stopping where the
    mean hand contact force over ``limits.window_s`` exceeds ``limits.force_limit_n``.

    Returns:
        ``stopped`` (bool), ``travel_m`` (how far the hand's target went), ``peak_force_n``
        (largest single-step force), ``max_mean_force_n`` (largest window mean).
    """
    start = run.hand_pos()
    to = np.asarray(to, float).reshape(3)
    dist = float(np.linalg.norm(to - start))
    n = max(1, int(math.ceil(dist / (speed * run.dt))))
    k = max(1, int(round(limits.window_s / run.dt)))
    window = np.zeros(k)
    peak = top = 0.0
    stopped = False
    i = 0
    for i in range(1, n + 1):
        run.d.mocap_pos[run.w.hand_mocap] = start + (to - start) * (i / n)
        run._advance(None)
        f = hand_contact_force(run)
        window[i % k] = f
        peak = max(peak, f)
        mean = float(window.mean())
        top = max(top, mean)
        if mean > limits.force_limit_n:
            # the controller stops: its target becomes where the hand is, so the weld lets go
            a = run.w.hand_qpos
            run.d.mocap_pos[run.w.hand_mocap] = run.d.qpos[a : a + 3]
            stopped = True
            break
    return {
        "stopped": stopped,
        "travel_m": round(dist * i / n, 4),
        "peak_force_n": round(peak, 1),
        "max_mean_force_n": round(top, 1),
    }


def in_camera_view(camera: Mapping[str, Any], points: np.ndarray) -> np.ndarray | None:
    """(n,) bool: which (n, 3) base-frame points the camera sees (in front of it, projected
    inside its ``width`` × ``height`` image); None when the camera dict lacks ``K``, ``width``
    or ``height`` (the view is unknown)."""
    try:
        K = np.asarray(camera["K"], float).reshape(3, 3)
        W, H = float(camera["width"]), float(camera["height"])
        T = np.asarray(camera.get("T_base_camera", np.eye(4)), float).reshape(4, 4)
    except (KeyError, TypeError, ValueError):
        return None
    p = np.asarray(points, float).reshape(-1, 3)
    c = (p - T[:3, 3]) @ T[:3, :3]  # base -> camera: R^T (p - t)
    z = c[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * c[:, 0] / z + K[0, 1] * c[:, 1] / z + K[0, 2]
        v = K[1, 1] * c[:, 1] / z + K[1, 2]
    return (z > 1e-6) & (u >= -0.5) & (u <= W - 0.5) & (v >= -0.5) & (v <= H - 0.5)


def shoved(
    before: Mapping[int, np.ndarray], now: Mapping[int, np.ndarray], target: int | None, limits: PushLimits = PushLimits()
) -> dict[int, float]:
    """{object id: displacement (m)} of every object but ``target`` that moved more than
    ``limits.neighbour_m`` between ``before`` and ``now`` (id -> (3,) centre)."""
    out = {}
    for oid, p in before.items():
        if oid == target or oid not in now:
            continue
        dist = float(np.linalg.norm(np.asarray(now[oid]) - np.asarray(p)))
        if dist > limits.neighbour_m:
            out[oid] = round(dist, 4)
    return out
