"""dvc.yaml is written from stages/chains.py, with dependencies derived from the code."""

import subprocess
import sys
from pathlib import Path

import yaml

from stages.graph import CHAINS, ROOT, code_dependencies, main, render
from stages.profile import merged_params


def _params() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def test_dvc_yaml_is_what_the_graph_writes():
    # Fails when dvc.yaml was edited by hand, or when an import changed a stage's code
    # dependencies and `python -m stages.graph` was not run.
    assert (ROOT / "dvc.yaml").read_text() == render(_params())


def test_code_dependencies_follow_imports_inside_functions_too():
    deps = code_dependencies("stages.collect")
    assert "stages/collect.py" in deps and "sim_collect/scene.py" in deps
    # sim_collect/tasks/place/policies.py imports pipeline.tasks.place.controller only inside a
    # function
    assert "pipeline/tasks/place/controller.py" in code_dependencies(
        "sim_collect.tasks.place.policies"
    )
    # ... and the collection imports a task's own modules by name, when that task runs
    assert "sim_collect/tasks/place/policies.py" not in deps
    # convert never needs the simulator or the networks
    convert = code_dependencies("stages.convert")
    assert not [d for d in convert if d.startswith("sim_collect/")]
    assert "pipeline/networks.py" not in convert


def test_a_model_named_in_the_params_is_a_dependency_of_its_collection():
    stages = yaml.safe_load(render(_params()))["stages"]
    assert "data/models/grasp_shift_r1" in stages["collect_grasp_shift_r2"]["deps"]
    assert "data/models/grasp_r2" in stages["collect_r3"]["deps"]


def test_check_reports_an_out_of_date_file(tmp_path: Path, capsys):
    stale = tmp_path / "dvc.yaml"
    stale.write_text("stages: {}\n")
    assert main(["--out", str(stale), "--check"]) == 1
    assert "out of date" in capsys.readouterr().err
    assert main(["--out", str(stale)]) == 0
    assert main(["--out", str(stale), "--check"]) == 0


def test_every_profile_has_the_same_graph():
    # make repro PROFILE=... copies a profile over params.yaml and checks dvc.yaml first.
    for profile in sorted((ROOT / "profiles").glob("*.yaml")):
        assert render(merged_params(profile)) == render(_params()), profile.name


def test_the_documented_dag_is_the_pipelines():
    """docs/dag.md shows `dvc dag --md` of dvc.yaml as it is."""
    dvc = Path(sys.executable).with_name("dvc")
    run = subprocess.run([dvc, "dag", "--md"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    documented = (ROOT / "docs" / "dag.md").read_text()
    assert documented.endswith(run.stdout), "regenerate docs/dag.md with `dvc dag --md`"


TASK_MARKS = {
    "shift": ("shift",),
    "semantic": ("semantic", "contrastive"),
    "place": ("place", "hindsight"),
    "six_dof": ("6dof",),
    "actor_critic": ("actor_critic",),
}
"""A task's folder -> the words in its stages' names."""
SHARED = {
    "pipeline/tasks/semantic/__init__.py": "imported with the semantic controller",
    "pipeline/tasks/semantic/controller.py": "every export calibrates semantic models' int8",
    "pipeline/tasks/actor_critic/__init__.py": "imported with the actor-critic controller",
    "pipeline/tasks/actor_critic/controller.py": "every grasp collection's model policy runs it",
    "pipeline/tasks/actor_critic/losses.py": "the actor-critic controller's action noise",
    "pipeline/tasks/actor_critic/critic_probe.py": "a command of its own, in no stage",
}
"""Task modules that stages of other tasks import, and why."""


def _task_modules(task: str) -> list[str]:
    folders = [ROOT / "pipeline" / "tasks" / task, ROOT / "sim_collect" / "tasks" / task]
    found = [p.relative_to(ROOT).as_posix() for f in folders for p in sorted(f.glob("*.py"))]
    return [m for m in found if m not in SHARED]


def test_a_change_in_one_tasks_code_reruns_only_that_tasks_stages():
    """Every stage that depends on a module of a task's folder (``pipeline/tasks/<task>/``,
    ``sim_collect/tasks/<task>/``) is one of that task's stages, except the few modules
    :data:`SHARED` names: the collection stages import only their own task's loop and policies
    (sim_collect.tasks)."""
    deps = {s.name: set(s.deps(_params())) for make in CHAINS for s in make().stages}
    for task, marks in TASK_MARKS.items():
        modules = _task_modules(task)
        assert len(modules) >= 2, task
        for module in modules:
            users = {name for name, files in deps.items() if module in files}
            assert users, module
            foreign = sorted(name for name in users if not any(m in name for m in marks))
            assert not foreign, f"{module} reruns {foreign}"


def test_every_task_folder_is_registered():
    """A task's folders are the ones :mod:`pipeline.tasks` and :mod:`sim_collect.tasks` name."""
    from pipeline.tasks import TASKS
    from sim_collect.tasks import TASK_NAMES

    assert sorted(p.parent.name for p in (ROOT / "pipeline" / "tasks").glob("*/__init__.py")) == (
        sorted(TASKS)
    )
    simulated = sorted(
        p.parent.name for p in (ROOT / "sim_collect" / "tasks").glob("*/__init__.py")
    )
    assert set(simulated) <= set(TASK_NAMES) and set(simulated) <= set(TASKS)
