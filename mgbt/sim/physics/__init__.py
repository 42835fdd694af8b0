"""Physics: execute plans in MuJoCo on a scene's ground truth, and clear whole tables in closed loop.

``world``    the MuJoCo model of a scene (table, objects, cloth towels, a parallel-jaw hand);
``execute``  one plan executed and its outcome named;
``episode``  the clutter-removal loop (render, plan, execute, take away, repeat).
"""
