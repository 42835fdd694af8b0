"""The colours of the overlay (:mod:`mgbt.viz`) and the 3D log (:mod:`mgbt.rerun_log`): one table.

RGB, 0-255. What each colour means is the same in both views: blue a free finger pair, red
one over C_T (or over the opening limit), green the chosen grasp or push, orange the covered
region C(sob), magenta the rigid region C'(rob), yellow a wrinkle; ``CLASS_COLOURS`` indexes
the config's classes (cycled). OpenCV draws in BGR: :func:`bgr` turns a colour around.
"""

from __future__ import annotations

__all__ = ["BLUE", "RED", "GREEN", "ORANGE", "MAGENTA", "WHITE", "BLACK", "YELLOW", "GREY", "CYAN", "CLASS_COLOURS", "bgr"]

Colour = tuple[int, int, int]

BLUE: Colour = (20, 120, 235)
RED: Colour = (230, 40, 40)
GREEN: Colour = (40, 200, 60)
ORANGE: Colour = (255, 140, 0)
MAGENTA: Colour = (200, 40, 200)
WHITE: Colour = (255, 255, 255)
BLACK: Colour = (0, 0, 0)
YELLOW: Colour = (255, 220, 0)
GREY: Colour = (190, 190, 190)  # unknown objects: no class, still objects
CYAN: Colour = (0, 230, 230)  # the workspace
CLASS_COLOURS: tuple[Colour, ...] = ((0, 200, 255), (255, 200, 0), (80, 255, 180), (255, 140, 0), (255, 160, 60))


def bgr(rgb: Colour) -> Colour:
    """An RGB colour as OpenCV's BGR."""
    r, g, b = rgb
    return (b, g, r)
