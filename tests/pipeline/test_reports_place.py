"""The pick-and-place report (section 6.7): metrics from hand-made trials, NaN and empty
handling, the files, the thesis targets kept apart, and the ``evaluate_place`` stage."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import stages.evaluate_place as stage
from pipeline.artifacts import save_artifact
from pipeline.geometry import BinGeometry, OrthographicCamera, Pose
from pipeline.inference.plan import heatmap_grid_xy
from pipeline.networks import PickPlaceNet
from pipeline.tasks.place.controller import PickPlaceDecision, Proposals
from pipeline.tasks.place.evaluation import (
    InsertionTrial,
    MultiStepTrial,
    OracleTrial,
    PlaceEvaluation,
    PlaceTrial,
    SelectionTrial,
)
from pipeline.tasks.place.report import (
    comparison_lines,
    headline_lines,
    render_markdown,
    wilson_interval,
    write_report,
)
from pipeline.tasks.place.report_metrics import (
    FIG_6_6,
    FIG_6_8,
    FIG_6_10,
    THESIS_PLACEMENT_ERROR,
    error_summary,
    place_metrics,
)
from pipeline.windows import canvas_size_px, output_poses
from sim_collect.policies import Observation
from sim_collect.tasks.place.trials import EvaluatePlaceConfig
from tests.models import grasp_manifest, write_model_folder

PIXEL_M = 0.003125
CAMERA = OrthographicCamera(96, 64, PIXEL_M, 0.4)
BIN = BinGeometry()
CONFIG = EvaluatePlaceConfig(trials=3, selection_trials=4, multi_step_trials=2)
PNG = b"\x89PNG\r\n\x1a\n"
TRAINED, UNKNOWN = "place_blocks/isolated", "unknown_shapes/clutter_5"


def observation(scene: str, seed: int) -> Observation:
    """A flat bin (depth 0.4 m) with a box or two, some pixels without depth."""
    rng = np.random.default_rng(seed)
    depth = np.full((CAMERA.height_px, CAMERA.width_px), 0.4, np.float32)
    for _ in range(2):
        v, u = rng.integers(10, 50), rng.integers(10, 80)
        depth[v : v + 8, u : u + 12] = 0.37
    depth[0, :5] = np.nan
    return Observation(scene, depth, None, CAMERA, BIN, 0)


def decision() -> PickPlaceDecision:
    """A decision with small heatmaps on the grid of a 0.25 x 0.15 m bin at PIXEL_M."""
    n = (canvas_size_px(BIN, PIXEL_M) - 32) // 2 + 1
    rng = np.random.default_rng(1)
    heat = np.zeros((n, n), np.float32)
    heat[5:-5, 5:-5] = rng.uniform(0.1, 0.9, (n - 10, n - 10))
    proposals = Proposals(
        grasp_index=np.arange(100),
        place_index=np.arange(100),
        grasp_xy=rng.uniform(-0.1, 0.1, (100, 2)),
        place_xy=rng.uniform(-0.1, 0.1, (100, 2)),
        psi_p=rng.uniform(0, 1, (100, 100)).astype(np.float32),
        reward=rng.uniform(0, 1, (100, 100)).astype(np.float32),
    )
    return PickPlaceDecision(
        grasp_primitive_index=1,
        grasp_primitive="grasp_1",
        gripper_width_m=0.04,
        grasp_pose=Pose(0.02, -0.01, 0.03, 0.5),
        grasp_rotation_index=3,
        grasp_output_index=(10, 12),
        place_pose=Pose(-0.03, 0.02, 0.0, -0.2),
        place_rotation_index=7,
        place_output_index=(9, 8),
        psi_g=0.93,
        psi_p1=0.6,
        psi_p=0.81,
        reward=0.75,
        strategy="top",
        separated=False,
        proposals=proposals,
        grasp_heatmap=heat,
        place_heatmap=heat.T.copy(),
        timings_ms={"preprocess": 1.5, "grasp_network": 4.0, "merge": 2.0, "total": 12.25},
    )


def evaluation() -> PlaceEvaluation:
    """Trials of every kind; placements deliberately out of the report's order."""
    nan = math.nan
    placements = [
        PlaceTrial(
            UNKNOWN, "default", 3, False, wrong_object_grasps=2, controller_ms=[90, 100, 110]
        ),
        PlaceTrial(TRAINED, "separated", 1, True, 12.0, 8.0, controller_ms=[50]),
        PlaceTrial(TRAINED, "default", 1, True, 2.0, 1.0, controller_ms=[10]),
        PlaceTrial(
            TRAINED, "default", 2, True, 4.0, 3.0, wrong_object_grasps=1, controller_ms=[20, 30]
        ),
        PlaceTrial(TRAINED, "default", 1, True, 3.0, nan, controller_ms=[40]),
        PlaceTrial(TRAINED, "separated", 3, False, controller_ms=[60, 70, 80]),
    ]
    selections = [
        SelectionTrial("default", True, 1),
        SelectionTrial("template_matching", True),
        SelectionTrial("default", True, 2),
        SelectionTrial("template_matching", False),
        SelectionTrial("default", False, 1),
        SelectionTrial("template_matching", False),
        SelectionTrial("default", True, 1),
        SelectionTrial("template_matching", False),
    ]
    multi_step = [
        MultiStepTrial(3, 5, 2, [1.0, 2.0, nan], [1.0, nan, nan]),
        MultiStepTrial(2, 2, 2, [3.0, 4.0], [5.0, 7.0]),
    ]
    insertions = [
        InsertionTrial("square", "default", 0, True, 1, 0.5),
        InsertionTrial("square", "default", 0, False, 1, 2.0),
        InsertionTrial("circle", "default", 0, True, 2, 1.0),
        InsertionTrial("square", "separated", 0, False, 3),
        InsertionTrial("circle", "default", 5, True, 1, 0.8),
    ]
    example = {
        "grasp": observation("grasp", 0),
        "place": observation("place", 1),
        "goal": observation("place", 2),
        "decision": decision(),
    }
    return PlaceEvaluation(placements, selections, multi_step, insertions, example)


TRAINING = {"val_rp_accuracy": 0.91, "best_epoch": 7, "val_rp_bce": math.nan, "curves": [1, 2]}


def test_error_summary_skips_none_and_nan():
    assert error_summary([2.0, None, 4.0, math.nan, 3.0]) == {
        "count": 3,
        "undefined": 2,
        "mean": 3.0,
        "se": pytest.approx(1 / math.sqrt(3)),
        "median": 3.0,
    }
    assert error_summary([5.0]) == {
        "count": 1,
        "undefined": 0,
        "mean": 5.0,
        "se": None,
        "median": 5.0,
    }
    assert error_summary([math.nan]) == {
        "count": 0,
        "undefined": 1,
        "mean": None,
        "se": None,
        "median": None,
    }


def test_metrics_from_hand_made_trials():
    m = place_metrics(evaluation(), TRAINING, CONFIG, {"model_id": "abc"})
    assert m["model_id"] == "abc"
    assert list(m["placement"]) == [TRAINED, UNKNOWN]
    d = m["placement"][TRAINED]["default"]
    assert {
        k: d[k] for k in ("trials", "placed", "grasp_attempts", "grasps", "wrong_object_grasps")
    } == {
        "trials": 3,
        "placed": 3,
        "grasp_attempts": 4,
        "grasps": 4,
        "wrong_object_grasps": 1,
    }
    assert d["place_rate"] == 1.0 and d["grasp_rate"] == 1.0
    assert d["translation_error_mm"] == {
        "count": 3,
        "undefined": 0,
        "mean": 3.0,
        "se": pytest.approx(1 / math.sqrt(3)),
        "median": 3.0,
    }
    # The NaN rotation (no orientation) is skipped, not averaged.
    assert d["rotation_error_deg"] == {
        "count": 2,
        "undefined": 1,
        "mean": 2.0,
        "se": pytest.approx(1.0),
        "median": 2.0,
    }
    s = m["placement"][TRAINED]["separated"]
    assert (s["trials"], s["placed"], s["grasp_attempts"], s["grasps"]) == (2, 1, 4, 1)
    assert s["place_rate"] == 0.5 and s["grasp_rate"] == 0.25
    assert s["translation_error_mm"]["mean"] == 12.0 and s["translation_error_mm"]["se"] is None
    assert m["separated_to_default"][TRAINED] == {"translation": 4.0, "rotation": 4.0}

    u = m["placement"][UNKNOWN]
    assert u["default"]["grasp_rate"] == pytest.approx(2 / 3)
    assert u["default"]["placed"] == 0 and u["default"]["translation_error_mm"]["mean"] is None
    assert u["separated"]["trials"] == 0 and u["separated"]["grasp_rate"] is None
    assert m["separated_to_default"][UNKNOWN] == {"translation": None, "rotation": None}

    sel = m["selection"]
    assert sel["default"] == {
        "trials": 4,
        "correct": 3,
        "success_rate": 0.75,
        "success_rate_se": pytest.approx(math.sqrt(0.75 * 0.25 / 4)),
        "grasp_attempts": 5,
    }
    assert sel["template_matching"]["success_rate"] == 0.25
    assert sel["random_success_rate"] == 0.2

    multi = m["multi_step"]
    assert {
        k: multi[k] for k in ("trials", "objects", "attempts", "placed", "complete_trials")
    } == {
        "trials": 2,
        "objects": 5,
        "attempts": 7,
        "placed": 4,
        "complete_trials": 1,
    }
    assert multi["place_rate"] == 0.8
    assert multi["translation_error_mm"]["mean"] == 2.5
    assert multi["translation_error_mm"]["undefined"] == 1
    assert multi["rotation_error_deg"]["mean"] == pytest.approx(13 / 3)
    assert multi["rotation_error_deg"]["undefined"] == 2

    ins = m["insertion"]
    assert list(ins) == ["default/isolated", "default/clutter", "separated/isolated"]
    assert ins["default/isolated"] == {
        "trials": 3,
        "inserted": 2,
        "success_rate": pytest.approx(2 / 3),
        "success_rate_se": pytest.approx(math.sqrt(2 / 9 / 3)),
        "grasp_attempts": 4,
        "translation_error_mm": {
            "count": 3,
            "undefined": 0,
            "mean": pytest.approx(3.5 / 3),
            "se": pytest.approx(np.std([0.5, 2.0, 1.0], ddof=1) / math.sqrt(3)),
            "median": 1.0,
        },
        "per_shape": {
            "circle": {"trials": 1, "inserted": 1},
            "square": {"trials": 2, "inserted": 1},
        },
    }
    assert ins["separated/isolated"]["translation_error_mm"]["undefined"] == 1
    assert ins["separated/isolated"]["success_rate"] == 0.0

    assert m["controller_ms"] == {"count": 11, "mean": 60.0, "median": 60.0, "p90": 100.0}
    assert m["example_decision_ms"]["total"] == 12.25
    assert m["training"] == {"val_rp_accuracy": 0.91, "best_epoch": 7, "val_rp_bce": None}
    assert m["run"]["trials"] == 3 and m["run"]["object_sets"] == ["place_blocks", "unknown_shapes"]


def test_report_files_and_no_nan_in_json(tmp_path):
    metrics = write_report(evaluation(), TRAINING, CONFIG, tmp_path, model_pixel_size_m=PIXEL_M)
    assert metrics["figures"] == [FIG_6_8, FIG_6_6, FIG_6_10]
    for name in metrics["figures"]:
        assert (tmp_path / name).read_bytes()[:8] == PNG
    text = (tmp_path / "metrics.json").read_text()

    def no_constant(name):
        raise AssertionError(f"metrics.json holds {name}")

    assert json.loads(text, parse_constant=no_constant) == json.loads(json.dumps(metrics))
    report = (tmp_path / "report.md").read_text()
    for name in metrics["figures"]:
        assert f"]({name})" in report
    assert (
        "| place_blocks/isolated | default | 3 | 3 | 4 | 100.0 | 1 | 3.00 ± 0.58 | 3.00 " in report
    )
    assert "| unknown_shapes/clutter_5 | separated | 0 | 0 | 0 | — |" in report
    assert "| default | 4 | 3 | 75.0 ± 21.7 | 5 |" in report
    assert "| object | default/isolated | default/clutter | separated/isolated |" in report
    assert "| square | 1 / 2 | — | 0 / 1 |" in report
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_thesis_targets_stay_out_of_the_measured_numbers(tmp_path):
    metrics = write_report(evaluation(), TRAINING, CONFIG, tmp_path, model_pixel_size_m=PIXEL_M)
    assert "thesis" not in (tmp_path / "metrics.json").read_text().lower()
    report = (tmp_path / "report.md").read_text()
    measured = report[report.index("## Measured") : report.index("## Thesis targets")]
    targets = report[report.index("## Thesis targets") :]
    for text in ("thesis", "2.7 ± 0.2", "2.6 ± 0.8", "86 ± 5", "72 %", "4–5"):
        assert text not in measured.lower()
    for text in ("2.7 ± 0.2 mm", "2.6 ± 0.8 °", "86 ± 5 %", "60 ± 7 %", "default/isolated 72 %"):
        assert text in targets
    assert metrics == json.loads((tmp_path / "metrics.json").read_text())


def test_comparison_is_generated_from_the_numbers():
    lines = comparison_lines(place_metrics(evaluation(), TRAINING, CONFIG))
    assert lines[0] == (
        "- place_blocks/isolated, default, translation: 3.00 ± 0.58 mm over 3 places, 1.11× the "
        "thesis' 2.7 ± 0.2 mm (section 6.8, trained objects): within two standard errors of the "
        "target."
    )
    assert (
        "- unknown_shapes/clutter_5, default, translation: nothing placed; thesis around 6 mm "
        "(section 6.7.2, unknown objects)."
    ) in lines
    assert (
        "- unknown_shapes/clutter_5, default, grasp rate: 66.7 % (2 / 3 attempts); thesis "
        "typically 85 % in clutter (section 6.7.2): consistent with the target (95 % interval "
        "21–94 %)."
    ) in lines
    assert any("rotation error is 4.00× the default's, within the thesis' 4–5×" in x for x in lines)
    assert any(
        x.startswith("- Selection, 1 out of 5: 75.0 % (3 / 4); thesis 86 ± 5 %")
        and "3.8× random (20 %); above template matching, 25.0 % (1 / 4)." in x
        for x in lines
    )
    # One insertion in one trial is no evidence against 52 %: the interval says so.
    assert any(
        x.startswith("- Insertion, default/clutter: 100.0 % (1 / 1)")
        and "consistent with the target (95 % interval 21–100 %)" in x
        for x in lines
    )
    assert any("inserts +67 percentage points" in x and "(thesis +52)" in x for x in lines)

    far = evaluation()
    far.placements = [PlaceTrial(TRAINED, "default", 1, True, e, 1.0) for e in (30.0, 31.0, 29.0)]
    far.placements += [PlaceTrial(TRAINED, "separated", 1, True, 45.0, 1.0)]
    far.selections = [SelectionTrial("default", False)] * 20
    far.insertions = []
    lines = comparison_lines(place_metrics(far, {}, CONFIG))
    assert lines[0].endswith(
        "11.11× the thesis' 2.7 ± 0.2 mm (section 6.8, trained objects): above the target."
    )
    assert any("1.50× the default's, below the thesis' 4–5×" in x for x in lines)
    assert any("(section 6.7.4): below the target (95 % interval 0–16 %)" in x for x in lines)
    assert lines[-1].startswith("- Insertion (Table 6.1) was not run; thesis default/isolated 72 %")
    assert THESIS_PLACEMENT_ERROR["place_blocks"][0] == (2.7, 0.2)


def test_wilson_interval():
    assert wilson_interval(2, 3) == pytest.approx((0.20765, 0.93851), abs=1e-5)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(1, 1)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_empty_evaluation_gives_dashes_and_no_figures(tmp_path):
    empty = PlaceEvaluation([], [], [], [], {})
    metrics = write_report(empty, {}, CONFIG, tmp_path, model_pixel_size_m=PIXEL_M)
    assert metrics["placement"] == {} and metrics["figures"] == []
    assert metrics["selection"]["default"]["success_rate"] is None
    assert metrics["multi_step"]["translation_error_mm"]["mean"] is None
    assert metrics["controller_ms"] == {"count": 0, "mean": None, "median": None, "p90": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "report.md"]
    report = (tmp_path / "report.md").read_text()
    assert "| default | 0 | 0 | — | 0 |" in report and "No placement trials were run." in report
    assert "Insertion (Table 6.1) was not run;" in report and "## Measured: insertion" not in report
    assert headline_lines(metrics)[0].startswith("selection 1 of 5: default — % (0/0)")


def test_heatmap_grid_is_the_unrotated_output_grid():
    side = canvas_size_px(BIN, PIXEL_M)
    n = (side - 32) // 2 + 1
    x, y = heatmap_grid_xy((n, n), PIXEL_M)
    ex, ey = output_poses(CAMERA, np.zeros(1), side)
    np.testing.assert_allclose(x, ex[0])
    np.testing.assert_allclose(y, ey[0])
    np.testing.assert_allclose(x[0, 1] - x[0, 0], 2 * PIXEL_M)
    with pytest.raises(ValueError, match="square"):
        heatmap_grid_xy((3, 4), PIXEL_M)


def test_markdown_renders_from_the_json_content(tmp_path):
    metrics = write_report(evaluation(), TRAINING, CONFIG, tmp_path, model_pixel_size_m=PIXEL_M)
    assert (
        render_markdown(json.loads((tmp_path / "metrics.json").read_text()))
        == (tmp_path / "report.md").read_text()
    )
    with pytest.raises(ValueError, match="meta may not set"):
        place_metrics(evaluation(), {}, CONFIG, {"placement": 1})
    assert metrics["placement"][TRAINED]["default"]["trials"] == 3


def test_the_oracle_s_ceiling_is_reported_beside_the_controller(tmp_path):
    with_oracle = evaluation()
    trials = [t for t in with_oracle.placements if t.scenario == TRAINED and t.mode == "default"]
    trials[0].oracle = OracleTrial(1, True, 0.2, 0.5, True, 0.5)
    trials[1].oracle = OracleTrial(2, True, 0.4, 1.5, True, 1.5, wrong_object_grasps=1)
    trials[2].oracle = OracleTrial(3, False)
    metrics = write_report(with_oracle, TRAINING, CONFIG, tmp_path, model_pixel_size_m=PIXEL_M)
    d = metrics["placement"][TRAINED]["default"]
    assert (d["oracle_trials"], d["oracle_placed"], d["oracle_grasp_attempts"]) == (3, 2, 6)
    assert d["oracle_translation_error_mm"]["mean"] == pytest.approx(0.3)
    assert d["oracle_rotation_error_deg"]["median"] == pytest.approx(1.0)
    assert d["oracle_same_face"] == 2
    # Where no trial ran the oracle there are no oracle keys.
    assert "oracle_trials" not in metrics["placement"][TRAINED]["separated"]
    report = (tmp_path / "report.md").read_text()
    assert "| place_blocks/isolated | default | 3 | 2 | 6 | 0.30 ± 0.10 | 0.30 |" in report
    assert any("oracle" in line and "0.30 ± 0.10 mm" in line for line in comparison_lines(metrics))
    assert render_markdown(json.loads((tmp_path / "metrics.json").read_text())) == report


# --- the stage -------------------------------------------------------------------------


def _params(tmp_path: Path, section: dict) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"evaluate_place": section}))
    return path


def _grasp_folder(tmp_path: Path) -> Path:
    """A planar grasp model folder: not a pick-and-place one."""
    write_model_folder(tmp_path / "grasp", in_channels=1)
    return tmp_path / "grasp"


def _model_folder(tmp_path: Path) -> Path:
    args = {"image_channels": 1, "num_grasp_primitives": 4, "embedding_dim": 48}
    manifest = replace(
        grasp_manifest(1),
        network="pick_and_place",
        network_args=args,
        metrics={"val_rp_accuracy": 0.9, "val_rp_accuracy_goal": 0.8, "onnx_parity": {"grasp": 0}},
    )
    torch.manual_seed(0)
    folder = tmp_path / "model"
    save_artifact(folder, PickPlaceNet(**args), manifest)
    return folder


def test_stage_loads_the_params_section_with_its_cell():
    config, cell = stage.load_config({"trials": 2, "cell": {"object_set": "place_blocks"}})
    assert config.trials == 2 and cell.object_set == "place_blocks"
    section = yaml.safe_load((Path(__file__).parents[2] / "params.yaml").read_text())
    config, _ = stage.load_config(section["evaluate_place"])
    assert isinstance(config, EvaluatePlaceConfig)
    with pytest.raises(ValueError, match="mapping"):
        stage.load_config({"cell": [1]})


def test_the_report_shows_the_training_metrics_that_chose_the_model():
    manifest = {
        "val_rp_rank": 0.84,
        "val_place_error_mm_median": 14.6,
        "val_place_error_within_10mm": 0.35,
        "val_rp_accuracy_goal": 0.9,
        "train_loss": 1.2,
    }
    shown = stage.training_metrics(manifest)
    assert list(shown) == [
        "val_rp_rank",
        "val_place_error_mm_median",
        "val_place_error_within_10mm",
        "val_rp_accuracy_goal",
    ]


def test_stage_writes_the_report(tmp_path, monkeypatch, capsys):
    folder = _model_folder(tmp_path)
    calls = []

    def fake_evaluate(model_dir, config, cell_config, progress=True):
        calls.append((model_dir, config.trials, cell_config.object_set))
        return evaluation()

    monkeypatch.setattr(stage, "evaluate_place", fake_evaluate)
    params = _params(tmp_path, {"trials": 3, "cell": {"object_set": "place_blocks"}})
    stage.main(["--params", str(params), "--model", str(folder), "--out", str(tmp_path / "out")])
    assert calls == [(folder, 3, "place_blocks")]
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["training"] == {"val_rp_accuracy": 0.9, "val_rp_accuracy_goal": 0.8}
    assert metrics["model_id"] and metrics["evaluation_wall_s"] >= 0
    out = capsys.readouterr().out
    assert "place_blocks/isolated" in out and "selection 1 of 5: default 75.0 % (3/4)" in out


@pytest.mark.parametrize(
    ("section", "model", "message"),
    [
        ({"trails": 3}, "ok", "trails"),
        ({"trials": 0}, "ok", "trials must be >= 1"),
        ({"cell": {"objects": 3}}, "ok", "objects"),
        ({"backend": "tpu"}, "ok", "unknown backend"),
        ({}, "missing", "no model folder"),
        ({}, "grasp", "pick-and-place needs"),
    ],
)
def test_stage_rejects_bad_params_and_models(tmp_path, capsys, section, model, message):
    folder = {
        "ok": lambda: _model_folder(tmp_path),
        "missing": lambda: tmp_path / "nothing",
        "grasp": lambda: _grasp_folder(tmp_path),
    }[model]()
    params = _params(tmp_path, section)
    with pytest.raises(SystemExit) as exit_info:
        stage.main(["--params", str(params), "--model", str(folder), "--out", str(tmp_path / "o")])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
