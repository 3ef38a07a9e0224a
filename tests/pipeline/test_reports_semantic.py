"""The semantic report: rates and the random baseline, sweep, timings, figures and files."""

import json
import math

import numpy as np
import pytest

from pipeline.geometry import OrthographicCamera
from pipeline.tasks.semantic.evaluation import (
    ObjectHeatmap,
    SemanticHeatmapSample,
    SemanticScenarioResult,
    SemanticSweep,
    TimingRow,
    random_selection_rate,
)
from pipeline.tasks.semantic.report import THESIS_TABLE_5_11, render_markdown, write_report
from sim_collect.objects import SEMANTIC_CLASSES

CAMERA = OrthographicCamera(96, 64, 0.003125, 0.4)
PNG = b"\x89PNG\r\n\x1a\n"


def test_random_selection_rate_is_the_mean_over_the_objects_left():
    assert random_selection_rate(1, 15) == pytest.approx(1 / 15)
    assert random_selection_rate(15, 15) == pytest.approx(0.221, abs=5e-4)  # the thesis' 22.1 %
    assert random_selection_rate(1, 6) == pytest.approx(1 / 6)
    assert random_selection_rate(2, 3) == pytest.approx((1 / 3 + 1 / 2) / 2)
    assert random_selection_rate(1, 1) == 1.0
    for n, m in ((0, 3), (4, 3)):
        with pytest.raises(ValueError, match="need 0 < n <= m"):
            random_selection_rate(n, m)


def test_scenario_rates():
    result = SemanticScenarioResult("semantic", 1, 6, attempts=50, grasps=40, correct=30)
    assert result.name == "semantic/1_of_6"
    assert result.grasp_rate == pytest.approx(0.8)
    assert result.selection_attempt_rate == pytest.approx(0.6)
    assert result.selection_grasp_rate == pytest.approx(0.75)
    # the selection attempt rate is the grasp rate times the selection grasp rate
    assert result.selection_attempt_rate == pytest.approx(
        result.grasp_rate * result.selection_grasp_rate
    )
    assert result.random_selection_attempt_rate == pytest.approx(1 / 6)
    entry = result.metrics()
    assert entry["object_weight"] == 0.5 and entry["picks_per_hour"] is None

    empty = SemanticScenarioResult("semantic", 15, 15, attempts=0, grasps=0, correct=0)
    assert math.isnan(empty.grasp_rate) and math.isnan(empty.selection_grasp_rate)
    assert empty.metrics()["selection_attempt_rate"] is None
    assert empty.metrics()["random_selection_attempt_rate"] == pytest.approx(0.2212, abs=1e-4)

    for counts in ((10, 11, 5), (10, 5, 6), (10, 5, -1)):
        with pytest.raises(ValueError, match="need 0 <= correct"):
            SemanticScenarioResult("semantic", 1, 6, *counts)
    with pytest.raises(ValueError, match="need 0 < n <= m"):
        SemanticScenarioResult("semantic", 7, 6, 1, 1, 1)
    with pytest.raises(ValueError, match=r"object_weight 1.5 not in \[0, 1\]"):
        SemanticScenarioResult("semantic", 1, 6, 1, 1, 1, object_weight=1.5)


def sweep(name: str = "semantic", correct=(10, 20, 30, 30, 15)) -> SemanticSweep:
    weights = (1.0, 0.0, 0.25, 0.5, 0.75)  # out of order on purpose
    rates = dict(zip((0.0, 0.25, 0.5, 0.75, 1.0), correct, strict=True))
    return SemanticSweep(
        tuple(
            SemanticScenarioResult(name, 1, 3, 40, 40 - int(10 * w), rates[w], w) for w in weights
        )
    )


def test_sweep_orders_points_and_finds_the_best_weight():
    result = sweep()
    assert result.name == "semantic/1_of_3"
    assert [p.object_weight for p in result.ordered] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert result.best_object_weight == 0.5  # ties with 0.75: the lower weight
    entry = result.metrics()
    assert entry["best_object_weight"] == 0.5
    assert [p["object_weight"] for p in entry["points"]] == [0.0, 0.25, 0.5, 0.75, 1.0]

    with pytest.raises(ValueError, match="a sweep is one scenario"):
        SemanticSweep(
            (
                SemanticScenarioResult("semantic", 1, 3, 1, 1, 1, 0.0),
                SemanticScenarioResult("semantic", 1, 6, 1, 1, 1, 0.5),
            )
        )
    with pytest.raises(ValueError, match="repeated object weights"):
        SemanticSweep((SemanticScenarioResult("semantic", 1, 3, 1, 1, 1),) * 2)
    with pytest.raises(ValueError, match="at least one point"):
        SemanticSweep(())


def test_timing_rows_are_mean_and_std_per_phase():
    samples = [
        {"embedding": 10.0, "preprocess": 1.0, "network": 5.0, "selection": 2.0, "total": 18.0},
        {"embedding": 30.0, "preprocess": 3.0, "network": 7.0, "selection": 2.0, "total": 42.0},
    ]
    row = TimingRow.from_samples("semantic grasping", samples)
    assert row.count == 2
    assert row.mean_ms["embedding"] == 20.0 and row.std_ms["embedding"] == pytest.approx(
        math.sqrt(200)
    )
    assert row.std_ms["selection"] == 0.0
    entry = row.metrics()
    assert list(entry) == ["count", "embedding", "preprocess", "network", "selection", "total"]
    assert entry["total"] == {"mean": 30.0, "std": pytest.approx(math.sqrt(288))}
    assert TimingRow.from_samples("one", samples[:1]).std_ms["total"] == 0.0

    with pytest.raises(ValueError, match="the same phases"):
        TimingRow.from_samples("mixed", [samples[0], {"total": 1.0}])
    with pytest.raises(ValueError, match="phases must be among"):
        TimingRow.from_samples("odd", [{"thinking": 1.0}])
    with pytest.raises(ValueError, match="no timing samples"):
        TimingRow.from_samples("none", [])


def heatmap_sample() -> SemanticHeatmapSample:
    rng = np.random.default_rng(0)
    x, y = np.meshgrid(np.linspace(-0.12, 0.12, 12), np.linspace(0.08, -0.08, 12))
    heat = rng.uniform(0, 1, (12, 12))
    heat[0, 0] = np.nan
    targets = tuple(
        ObjectHeatmap(name, rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), heat[::-1])
        for name in ("red_cube", "purple_bar")
    )
    color = rng.integers(0, 255, (64, 96, 3), dtype=np.uint8)
    return SemanticHeatmapSample("bin", color, CAMERA, heat, x, y, targets)


def test_heatmap_samples_check_their_shapes():
    good = heatmap_sample()
    with pytest.raises(ValueError, match="does not match the camera"):
        SemanticHeatmapSample("bin", good.color[:10], CAMERA, good.grasp_heat, good.x, good.y, ())
    with pytest.raises(ValueError, match="one 2-D shape"):
        SemanticHeatmapSample("bin", good.color, CAMERA, good.grasp_heat[:5], good.x, good.y, ())
    target = ObjectHeatmap("small", np.zeros((32, 32, 3), np.uint8), good.grasp_heat)
    with pytest.raises(ValueError, match=r"is not \(64, 64, 3\)"):
        SemanticHeatmapSample("bin", good.color, CAMERA, good.grasp_heat, good.x, good.y, (target,))


def scenarios() -> list[SemanticScenarioResult]:
    return [
        SemanticScenarioResult("semantic", 1, 6, 52, 51, 45, picks_per_hour=250.4),
        SemanticScenarioResult("semantic", 15, 15, 66, 60, 50),
        SemanticScenarioResult("colored_cubes", 1, 6, 52, 50, 20),
    ]


def test_report_files_are_written_from_hand_made_results(tmp_path):
    timings = [
        TimingRow(
            "planar grasping", {"network": 12.0, "total": 20.0}, {"network": 1.0, "total": 2.0}, 40
        ),
        TimingRow.from_samples(
            "semantic grasping, cached embedding",
            [{"rendering": 5.0, "embedding": 0.1, "network": 15.0, "total": 25.0}] * 3,
        ),
    ]
    meta = {
        "model_id": "sem123",
        "object_model_id": "obj456",
        "backend": "torch-bf16",
        "training": {"val_retrieval_accuracy": 0.54951, "num_val_pairs": 364},
    }
    metrics = write_report(
        tmp_path,
        scenarios(),
        [sweep(), sweep("semantic_unknown")],
        timings,
        [heatmap_sample()],
        meta,
    )

    assert {p.name for p in tmp_path.iterdir()} == {
        "metrics.json",
        "report.md",
        "heatmaps.png",
        "object_weight.png",
    }  # no temporary files left
    for figure in ("heatmaps.png", "object_weight.png"):
        assert (tmp_path / figure).read_bytes().startswith(PNG)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written == json.loads(json.dumps(metrics))
    assert set(written) == {"scenarios", "sweep", "timings", "figures", *meta}
    assert set(written["scenarios"]) == {
        "semantic/1_of_6",
        "semantic/15_of_15",
        "colored_cubes/1_of_6",
    }
    entry = written["scenarios"]["semantic/1_of_6"]
    assert entry["selection_attempt_rate"] == pytest.approx(45 / 52)
    assert entry["selection_grasp_rate"] == pytest.approx(45 / 51)
    assert entry["grasp_rate"] == pytest.approx(51 / 52)
    assert entry["random_selection_attempt_rate"] == pytest.approx(1 / 6)
    assert entry["picks_per_hour"] == 250.4
    assert set(written["sweep"]) == {"semantic/1_of_3", "semantic_unknown/1_of_3"}
    assert written["sweep"]["semantic/1_of_3"]["best_object_weight"] == 0.5
    assert written["timings"]["planar grasping"] == {
        "count": 40,
        "network": {"mean": 12.0, "std": 1.0},
        "total": {"mean": 20.0, "std": 2.0},
    }
    assert written["figures"] == ["heatmaps.png", "object_weight.png"]

    report = (tmp_path / "report.md").read_text()
    assert "model_id `sem123`" in report and "backend `torch-bf16`" in report
    assert "| training | |" in report  # a mapping of the meta gets a table of its own
    assert "| val_retrieval_accuracy | 0.5495 |" in report and "| num_val_pairs | 364 |" in report
    assert "## Selection rates (Table 5.11)" in report
    assert "| thesis (Table 5.11, target) |" in report
    assert "not results of this run" in report
    assert "| semantic/1_of_6 | 1 out of 6 | 0.50 | 86.5 | 88.2 | 98.1 | 52 | 16.7 | 250 " in report
    assert "| 88% / 90% / 98%, 52 attempts |" in report  # the thesis' row, as a target
    assert "| semantic/15_of_15 | 15 out of 15 | 0.50 | 75.8 |" in report
    assert "| 22.1 | – | 76% / 83% / 91%, 66 attempts |" in report
    assert "## Object reward weight (Fig. 5.35): semantic_unknown/1_of_3" in report
    assert "| 0.50 | 87.5 | 75.0 | 85.7 | 40 | best |" in report
    assert "## Calculation time (Table 5.12)" in report
    assert "| thesis: planar grasping (target) | thesis: semantic grasping (target) |" in report
    assert "| NN inference | 12.0 ± 1.0 | 15.0 ± 0.0 | 13.5 ± 0.9 | 133.0 ± 8.0 |" in report
    assert "| Rendering | – | 5.0 ± 0.0 | 23.9 ± 0.4 | 43.5 ± 0.6 |" in report
    assert "| Object embedding | – | 0.1 ± 0.0 | – | – |" in report
    assert "| decisions | 40 | 3 |  |  |" in report
    assert "![" in report and "(heatmaps.png)" in report and "(object_weight.png)" in report


def test_a_report_of_scenarios_alone_leaves_the_other_sections_out(tmp_path):
    metrics = write_report(tmp_path, scenarios())
    assert metrics["sweep"] == {} and metrics["timings"] == {} and metrics["figures"] == []
    report = render_markdown(metrics)
    assert "Table 5.11" in report
    for absent in ("Fig. 5.35", "Table 5.12", "## Figures"):
        assert absent not in report
    assert {p.name for p in tmp_path.iterdir()} == {"metrics.json", "report.md"}


def test_bad_report_inputs_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="repeated scenario names"):
        write_report(tmp_path, scenarios() * 2)
    with pytest.raises(ValueError, match=r"meta may not set \['scenarios'\]"):
        write_report(tmp_path, scenarios(), meta={"scenarios": 1})
    assert not list(tmp_path.iterdir())


def test_every_thesis_row_names_a_semantic_object_set():
    for name in THESIS_TABLE_5_11:
        object_set, counts = name.split("/")
        assert object_set in SEMANTIC_CLASSES
        n, m = (int(v) for v in counts.split("_of_"))
        assert 0 < n <= m


def test_the_report_puts_the_oracle_beside_the_model():
    oracle = SemanticScenarioResult("semantic", 1, 6, attempts=21, grasps=20, correct=20)
    row = SemanticScenarioResult("semantic", 1, 6, 40, 20, 12, oracle=oracle)
    metrics = {"scenarios": {row.name: row.metrics()}}
    assert metrics["scenarios"]["semantic/1_of_6"]["oracle_grasp_rate"] == pytest.approx(20 / 21)
    text = render_markdown(metrics)
    assert "Beside the oracle" in text
    assert "| semantic/1_of_6 | 60.0 | 100.0 | 50.0 | 95.2 | 40 | 21 |" in text
    plain = SemanticScenarioResult("semantic", 1, 6, 40, 20, 12)
    assert "Beside the oracle" not in render_markdown({"scenarios": {"s": plain.metrics()}})
