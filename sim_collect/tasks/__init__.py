"""The tasks the cell collects, by name: the module of each task's shard runner and of its
policies, imported only when that task runs.

Each task but grasping has a folder of its own here (``shift/``, ``semantic/``, ``place/``:
its ``loop.py``, ``policies.py``, ``trials.py``); grasping is the skeleton's own task, its
loop, policies, oracle and trials the shared modules of :mod:`sim_collect` that the others
extend. Nothing here imports a task: a collection of one task loads (and a DVC collection
stage depends on, ``stages/graph.py`` reads :func:`task_modules`) that task's code and the
shared skeleton, not the other tasks'.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module

TASKS = {
    "grasp": ("sim_collect.loop:run_shard", "sim_collect.policies:GRASP_POLICIES"),
    "shift": (
        "sim_collect.tasks.shift.loop:run_shift_shard",
        "sim_collect.tasks.shift.policies:SHIFT_POLICIES",
    ),
    "semantic": (
        "sim_collect.tasks.semantic.loop:run_semantic_shard",
        "sim_collect.policies:SEMANTIC_POLICIES",
    ),
    "place": (
        "sim_collect.tasks.place.loop:run_place_shard",
        "sim_collect.tasks.place.policies:PLACE_POLICIES",
    ),
}
"""Task -> (``module:runner``, ``module:policies``): the loop that runs one of its shards and
its policy name -> constructor mapping."""
TASK_NAMES = tuple(TASKS)
MODEL_BACKENDS = {"place": "torch"}
"""Tasks whose ``model`` policy decides with a fixed backend rather than the model folder's
``auto`` one: the pick-and-place policy runs PyTorch (its graphs have no int8 variant)."""


def _check(task: str) -> tuple[str, str]:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(sorted(TASKS))}")
    return TASKS[task]


def _load(reference: str):
    module, name = reference.split(":")
    return getattr(import_module(module), name)


def task_modules(task: str) -> tuple[str, str]:
    """The modules a collection of ``task`` imports for it: its runner's and its policies'."""
    return tuple(reference.split(":")[0] for reference in _check(task))


def runner(task: str) -> Callable:
    """The loop that runs one shard of ``task``: ``(config, shard, progress) -> summary``."""
    return _load(_check(task)[0])


def policies(task: str) -> dict[str, Callable]:
    """Policy name -> constructor (widths, options) of ``task``."""
    return _load(_check(task)[1])
