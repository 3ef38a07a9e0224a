"""One home per task: everything of a task the offline pipeline owns lives in its folder.

Each ``pipeline/tasks/<task>/`` holds what only that task uses, in modules of the same names:

* ``labels.py``: its label table (schema, labeller, reader) on :mod:`pipeline.labels`;
* ``training.py``: its network's training on the shared loop (:mod:`pipeline.training`);
* ``controller.py``: its closed-loop controller on the shared engine
  (:mod:`pipeline.controller`, :mod:`pipeline.inference`, :mod:`pipeline.selection`);
* ``evaluation.py``: the typed records its simulated trials write and its report reads;
* ``report.py``: its metrics JSON, Markdown and figures.

The tasks: ``grasp`` (planar grasping, chapter 4, the base the others extend), ``shift``
(grasping and shifting, 5.4), ``semantic`` (semantic grasping, 5.5), ``place``
(pick-and-place, 5.6), ``six_dof`` (the 6-DoF grasping report, 5.2; its lateral adapter and
collision check are part of the shared controller) and ``actor_critic`` (6-DoF grasping by
an actor-critic, 5.3). The simulator's side of each task (its collection loop, policies and
trials) lives in ``sim_collect/tasks/<task>/`` and is registered by name in
:mod:`sim_collect.tasks`; nothing here imports the simulator.
"""

TASKS = ("grasp", "shift", "semantic", "place", "six_dof", "actor_critic")
"""The task folders under ``pipeline/tasks/``."""
