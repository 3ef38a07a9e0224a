"""dvc.yaml is written from stages/graph.py, with dependencies derived from the code."""

import subprocess
import sys
from pathlib import Path

import yaml

from stages.graph import ROOT, code_dependencies, main, render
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
    assert "pipeline/place.py" in deps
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
