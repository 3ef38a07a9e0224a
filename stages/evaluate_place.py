"""DVC stage ``evaluate_place``: closed-loop evaluation of pick-and-place (section 6.7).

Runs the experiments of :mod:`sim_collect.tasks.place.trials` in the simulated cell with the
exported pick-and-place model -- placement error of trained and unknown objects, isolated and
in clutter, default and separated (Fig. 6.8), 1-out-of-5 selection against template matching
and random (Fig. 6.10), multi-step goals (Fig. 6.11), one decision's heatmaps (Fig. 6.6) --
and writes ``report.md``, the PNG figures and ``metrics.json`` to ``--out``
(:mod:`pipeline.tasks.place.report`).

Params section ``evaluate_place``: the fields of
:class:`sim_collect.tasks.place.trials.EvaluatePlaceConfig`, plus an optional ``cell`` mapping of
:class:`sim_collect.config.CellConfig` fields for the evaluation cell.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from pipeline.artifacts import ArtifactError, load_manifest
from pipeline.tasks.place.controller import PickPlaceController
from pipeline.tasks.place.report import headline_lines, write_report
from sim_collect.config import CellConfig
from sim_collect.tasks.place.trials import EvaluatePlaceConfig, evaluate_place
from stages.params import load_section

SECTION = "evaluate_place"
TRAINING_KEYS = (
    "val_grasp_accuracy",
    "val_rp_accuracy",
    "val_rp1_accuracy",
    "val_rp_bce",
    "val_place_bce",
    "val_rp_rank",
    "val_rp_rank_augmented",
    "val_rp_rank_other",
    "val_rp_rank_goal",
    "val_place_error_mm_median",
    "val_place_error_mm_mean",
    "val_place_error_within_10mm",
    "val_place_error_places",
    "best_epoch",
    "epochs_run",
    "confident_removed",
    "num_train_grasps",
    "num_val_grasps",
    "num_train_samples",
    "num_val_samples",
    "num_cross_split_samples",
    "onnx_parity_max_abs_diff",
)
"""Model manifest metrics shown in the report (pipeline.tasks.place.training, pipeline.export), with
every ``val_rp_accuracy_<kind>`` (the merge NN's validation accuracy per hindsight kind)."""
PER_KIND_PREFIX = "val_rp_accuracy_"


def load_config(section: dict) -> tuple[EvaluatePlaceConfig, CellConfig]:
    """The ``evaluate_place`` section as the evaluation config and the cell config (its
    ``cell`` mapping, defaults when absent); ``ValueError``/``KeyError`` on bad values."""
    values = dict(section)
    cell = values.pop("cell", None) or {}
    if not isinstance(cell, dict):
        raise ValueError(f"{SECTION}.cell must be a mapping of CellConfig fields, got {cell!r}")
    return EvaluatePlaceConfig.from_dict(values), CellConfig.from_dict(cell)


def training_metrics(metrics: dict) -> dict:
    """The manifest metrics of :data:`TRAINING_KEYS` and the per-kind accuracies present."""
    keys = [k for k in TRAINING_KEYS if k in metrics]
    keys += sorted(k for k in metrics if k.startswith(PER_KIND_PREFIX))
    return {k: metrics[k] for k in keys}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="exported pick-and-place model")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    args = parser.parse_args(argv)
    try:
        config, cell_config = load_config(load_section(args.params, SECTION))
        manifest = load_manifest(args.model)
        # Load the model once up front so a bad folder or backend fails before any trial.
        PickPlaceController.from_folder(args.model, backend=config.backend)
    except (ValueError, KeyError, TypeError, FileNotFoundError, ArtifactError) as error:
        parser.error(str(error))

    start = time.perf_counter()
    evaluation = evaluate_place(args.model, config, cell_config)
    metrics = write_report(
        evaluation,
        training_metrics(manifest.metrics),
        config,
        args.out,
        model_pixel_size_m=manifest.pixel_size_m,
        meta={"model_id": manifest.model_id, "evaluation_wall_s": time.perf_counter() - start},
    )
    print("\n".join(headline_lines(metrics)))


if __name__ == "__main__":
    main()
