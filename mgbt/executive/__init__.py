"""The behaviour-tree executive: the policy as a py_trees tree loaded from a tree file.

* :mod:`~mgbt.executive.loader` — BehaviorTree.CPP v4 XML -> py_trees tree (checked).
* :mod:`~mgbt.executive.behaviours` — the thin leaves and their registry.
* :mod:`~mgbt.executive.blackboard` — the ``/mgbt`` keys and value summaries.
* :mod:`~mgbt.executive.runner` — :class:`Planner`: tick a frame to a plan.
* :mod:`~mgbt.executive.trace` — tick-by-tick records, ``--trace`` text, replay.

The commands that drive it (``mgbt plan``, ``tree show``, ``trace show``) are above it, in
:mod:`mgbt.app` (:mod:`~mgbt.app.plan`, :mod:`~mgbt.app.tree`, :mod:`~mgbt.app.trace`).

Nothing here is imported by ``mgbt --help``; py_trees is loaded when a tree is.
"""
