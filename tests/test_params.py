"""Every params file (the embedded defaults and each profile) has what dvc.yaml's stages read."""

from pathlib import Path

import pytest
import yaml

from pipeline.labels.contrastive import ContrastiveLabelConfig
from pipeline.labels.hindsight import HindsightLabelConfig
from pipeline.training.config import TrainGraspConfig, TrainSemanticConfig, TrainShiftConfig
from pipeline.training.place import TrainPlaceConfig
from sim_collect.config import CellConfig
from stages.evaluate_place import load_config as load_evaluate_place_config
from stages.evaluate_semantic import EvaluateSemanticConfig

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILES = [ROOT / "params.yaml", *sorted((ROOT / "profiles").glob("*.yaml"))]


def _stage_sections() -> set[str]:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    return {name for stage in stages.values() for name in stage.get("params", [])}


@pytest.mark.parametrize("path", PARAMS_FILES, ids=lambda p: p.name)
def test_every_stage_section_is_there_and_parses(path: Path) -> None:
    params = yaml.safe_load(path.read_text())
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
