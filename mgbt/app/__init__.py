"""The commands: one module per ``mgbt`` command, above every domain package.

:mod:`mgbt.cli` only declares the command line (options, help texts), sets up logging and
turns errors into exit codes; each command's body is here, as plain functions of the
options, callable from tests. A command module may import any domain (geometry, frame,
perception, grasping, executive, sim, bench); no domain imports this package, so the
domains never depend on how they are driven (``tests/test_layers.py`` checks it).

===================== ================================== ====================================================
module                command                            entry
===================== ================================== ====================================================
:mod:`.plan`          ``mgbt plan``                      :func:`~.plan.run` (:func:`~.plan.run_plan`)
:mod:`.serve`         ``mgbt serve``                     :func:`~.serve.run`
:mod:`.bench`         ``mgbt bench``                     :func:`~.bench.run`
:mod:`.episode`       ``mgbt episode``                   :func:`~.episode.run` (:func:`~.episode.run_episodes`)
:mod:`.eval`          ``mgbt eval``                      :func:`~.eval.run`
:mod:`.train`         ``mgbt train``                     :func:`~.train.run`
:mod:`.synth`         ``mgbt synth``                     :func:`~.synth.run` (:func:`~.synth.run_synth`)
:mod:`.data`          ``mgbt data check``                :func:`~.data.check`
:mod:`.frame`         ``mgbt frame pack``                :func:`~.frame.pack`
:mod:`.weights`       ``mgbt weights export``            :func:`~.weights.export`
:mod:`.tree`          ``mgbt tree show``                 :func:`~.tree.show_tree`
:mod:`.config`        ``mgbt config show`` / ``check``   :func:`~.config.show`, :func:`~.config.check`
:mod:`.trace`         ``mgbt trace show``                :func:`~.trace.show_trace`
===================== ================================== ====================================================

Every entry takes the command's options by name (``overrides`` for ``--set``) and returns
an exit code where the command has one besides 0 (``plan``, ``serve``, ``data check``);
a user error is an :class:`~mgbt.errors.MgbtError`. Heavy imports (torch, open3d, py_trees,
mujoco, scipy, cv2) stay inside the functions, so importing a command module is cheap.
"""
