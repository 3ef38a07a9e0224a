"""Every params file (the embedded defaults and each profile) has what dvc.yaml's stages read."""

from pathlib import Path

import pytest
import yaml

from pipeline.tasks.place.labels import HindsightLabelConfig
from pipeline.tasks.place.training import TrainPlaceConfig
from pipeline.tasks.semantic.labels import ContrastiveLabelConfig
from pipeline.training.config import TrainGraspConfig, TrainSemanticConfig, TrainShiftConfig
from sim_collect.config import CellConfig
from stages.evaluate_place import load_config as load_evaluate_place_config
from stages.evaluate_semantic import EvaluateSemanticConfig
from stages.graph import params_data_paths
from stages.profile import merged_params

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILES = [ROOT / "params.yaml", *sorted((ROOT / "profiles").glob("*.yaml"))]


def _stage_sections() -> set[str]:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    return {name for stage in stages.values() for name in stage.get("params", [])}


def _params(path: Path) -> dict:
    """params.yaml, or a profile merged over it."""
    if path == ROOT / "params.yaml":
        return yaml.safe_load(path.read_text())
    return merged_params(path)


@pytest.mark.parametrize("path", PARAMS_FILES, ids=lambda p: p.name)
def test_every_stage_section_is_there_and_parses(path: Path) -> None:
    params = _params(path)
    assert _stage_sections() <= set(params), sorted(_stage_sections() - set(params))
    for name, section in params.items():
        if name.startswith("collect_"):
            CellConfig.from_dict(section.get("cell", {}))
        elif name.startswith("train_shift"):
            TrainShiftConfig.from_dict(section)
        elif name.startswith("train_grasp"):
            TrainGraspConfig.from_dict(section)
        elif name == "train_semantic":
            TrainSemanticConfig.from_dict(section)
        elif name == "label_contrastive":
            ContrastiveLabelConfig.from_dict(section)
        elif name == "evaluate_semantic":
            EvaluateSemanticConfig.from_dict(section)
        elif name == "label_hindsight":
            HindsightLabelConfig.from_dict(section)
        elif name == "train_place":
            TrainPlaceConfig.from_dict(section)
        elif name == "evaluate_place":
            load_evaluate_place_config(section)


def test_every_model_or_dataset_a_stage_reads_from_its_params_is_a_dependency() -> None:
    # collect_grasp_shift_r2 once collected with grasp_shift_r1 (params) while dvc.yaml
    # listed grasp_shift_r0: retraining r1 re-collected nothing.
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    missing = []
    for name, stage in stages.items():
        deps = [str(d) for d in stage.get("deps", [])]
        for section in stage.get("params", []):
            for path in params_data_paths(params[section]):
                if not any(path == d or path.startswith(f"{d}/") for d in deps):
                    missing.append(f"{name}: {path}")
    assert not missing, missing


def test_semantic_scenario_trials_override_only_named_scenarios() -> None:
    config = EvaluateSemanticConfig.from_dict(
        {
            "scenarios": ["semantic/1_of_6", "semantic/1_of_15"],
            "trials": 20,
            "scenario_trials": {"semantic/1_of_6": 50},
        }
    )
    assert config.trials_of("semantic/1_of_6") == 50
    assert config.trials_of("semantic/1_of_15") == 20
    with pytest.raises(ValueError, match="not one of the scenarios"):
        EvaluateSemanticConfig.from_dict({"scenario_trials": {"semantic/1_of_3": 50}})
    with pytest.raises(ValueError, match=">= 1"):
        EvaluateSemanticConfig.from_dict({"scenario_trials": {"semantic/1_of_6": 0}})
