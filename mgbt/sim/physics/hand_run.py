"""What the referee's helpers (:mod:`~mgbt.sim.physics.cloth_grasp`, :mod:`~mgbt.sim.physics.push`)
read of a plan's execution, :class:`mgbt.sim.physics.execute._Run`, which imports them: the
world, MuJoCo's model and data, the hand. A Protocol, so they need not import it back.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

__all__ = ["HandRun"]


class HandRun(Protocol):
    """The execution of one plan in a world."""

    w: Any  # the mgbt.sim.physics.world.World
    m: Any  # mujoco.MjModel
    d: Any  # mujoco.MjData
    R: np.ndarray  # (3, 3) the hand's rotation, base frame
    dt: float  # the step, seconds

    def hand_pos(self) -> np.ndarray: ...

    def _advance(self, watch: Any) -> None: ...
