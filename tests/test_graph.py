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
    # sim_collect/place_policies.py imports pipeline.place only inside a function
    assert "pipeline/place.py" in code_dependencies("sim_collect.place_policies")
    # ... and the collection imports a task's own modules by name, when that task runs
    assert "sim_collect/place_policies.py" not in deps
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


TASK_MODULES = {
    ("shift",): [
        "sim_collect/shift_loop.py",
        "sim_collect/shift_policies.py",
        "sim_collect/evaluate_shift.py",
        "sim_collect/oracle_shift.py",
        "pipeline/shifting.py",
        "pipeline/labels/shift.py",
        "pipeline/training/shift.py",
        "pipeline/reports/shift.py",
    ],
    ("semantic", "contrastive"): [
        "sim_collect/semantic_loop.py",
        "sim_collect/evaluate_semantic.py",
        "pipeline/labels/contrastive.py",
        "pipeline/training/semantic.py",
        "pipeline/training/object_pretraining.py",
        "pipeline/reports/semantic.py",
        "pipeline/evaluation/semantic.py",
    ],
    ("place", "hindsight"): [
        "sim_collect/place_loop.py",
        "sim_collect/place_policies.py",
        "sim_collect/evaluate_place.py",
        "sim_collect/place_errors.py",
        "pipeline/place.py",
        "pipeline/labels/hindsight.py",
        "pipeline/training/place.py",
        "pipeline/training/place_samples.py",
        "pipeline/reports/place.py",
        "pipeline/reports/place_metrics.py",
        "pipeline/reports/place_figures.py",
        "pipeline/evaluation/place.py",
    ],
    ("6dof",): ["pipeline/reports/six_dof.py", "stages/evaluate_6dof.py"],
}
"""A task's own modules, by the words in its stages' names."""


def test_a_change_in_one_tasks_code_reruns_only_that_tasks_stages():
    """Every stage that depends on a task's own module is one of that task's stages: the
    collection stages import only their own task's loop and policies (sim_collect.tasks)."""
    deps = {s.name: set(s.deps(_params())) for make in CHAINS for s in make().stages}
    for marks, modules in TASK_MODULES.items():
        for module in modules:
            assert (ROOT / module).is_file(), module
            users = {name for name, files in deps.items() if module in files}
            assert users, module
            foreign = sorted(name for name in users if not any(m in name for m in marks))
            assert not foreign, f"{module} reruns {foreign}"
