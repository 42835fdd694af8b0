"""The depth-sensor models of the renderer (:func:`mgbt.sim.render.render_scene`'s ``sensor``,
one of :data:`mgbt.sim.cameras.SENSORS`):

==================================  =============================================================
:mod:`mgbt.sim.sensors.structured`  ``structured`` (the default): a structured-light sensor
                                    (RealSense D4xx / Kinect-1 class)
:mod:`mgbt.sim.sensors.stereo`      ``stereo``: an active stereo camera (RealSense D4xx class)
==================================  =============================================================

``ideal`` is the exact depth (as ``noise=False``) and needs no model.
"""
