"""The offline place error of pick-and-place models (pipeline.tasks.place.place_error)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pipeline.geometry import BinGeometry
from pipeline.schema import decode_depth_png, read_tuples
from pipeline.tasks.place.controller import PickPlaceController
from pipeline.tasks.place.place_error import (
    chosen_places,
    logged_places,
    offline_place_error,
    place_error_metrics,
)
from pipeline.tasks.place.samples import load_place_samples, read_hindsight_labels
from pipeline.tasks.place.training import TrainPlaceConfig
from tests.pipeline.test_train_place import CAMERA, TINY, dataset, trained  # noqa: F401

BIN = BinGeometry(*TINY.bin_size_m)


def test_metrics_measure_the_plane_distance_and_the_yaw_modulo_pi() -> None:
    executed = np.array([[0.0, 0.0, -1.4], [0.01, 0.02, 0.3], [0.0, 0.0, 0.0]])
    chosen = np.array([[0.003, 0.004, 1.4], [0.01, 0.02, 0.3], [0.0, 0.05, 0.5]])
    metrics = place_error_metrics(chosen, executed)
    assert metrics["place_error_places"] == 3
    assert metrics["place_error_mm_median"] == pytest.approx(5.0)
    assert metrics["place_error_mm_mean"] == pytest.approx((5.0 + 0.0 + 50.0) / 3)
    assert metrics["place_error_within_10mm"] == pytest.approx(2 / 3)
    # 2.8 rad apart is pi - 2.8 = 0.342 rad the other way round; then 0 and 0.5 rad
    assert metrics["place_yaw_error_deg_median"] == pytest.approx(math.degrees(math.pi - 2.8))


@pytest.fixture(scope="module")
def places(dataset):  # noqa: F811
    labels = read_hindsight_labels(dataset["labels"])
    samples = load_place_samples(dataset["tuples"], labels, "depth")
    return samples, logged_places(dataset["tuples"], samples, 5, color=False, seed=0)


def test_logged_places_read_the_place_rows_of_hindsight_samples(dataset, places) -> None:  # noqa: F811
    samples, logged = places
    assert len(logged) == 5
    assert logged.grasp_windows.shape == (5, 1, 32, 32)
    tuples = {r["index"]: r for r in read_tuples(dataset["tuples"]).to_pylist()}
    hindsight = np.flatnonzero(samples.kind == "hindsight")
    for k in range(len(logged)):
        # the k-th place is the place row of one hindsight sample, its images and pose
        matches = [
            i
            for i in samples.place_index[hindsight]
            if np.array_equal(decode_depth_png(tuples[i]["depth_after"]), logged.result_depth[k])
            and np.allclose(
                [tuples[i][c] for c in ("pose_x", "pose_y", "pose_a")], logged.place_pose[k]
            )
        ]
        assert matches
        row = tuples[matches[0]]
        np.testing.assert_array_equal(decode_depth_png(row["depth_before"]), logged.place_depth[k])
        assert logged.cameras[k] == CAMERA
    with pytest.raises(ValueError, match="no hindsight samples"):
        logged_places(dataset["tuples"], samples.subset(samples.kind != "hindsight"), 5, False, 0)


def test_the_chosen_place_is_the_merge_argmax_over_every_selectable_place(
    trained,  # noqa: F811
    places,
) -> None:
    controller = PickPlaceController.from_folder(trained[0])
    _, logged = places
    chosen = chosen_places(controller, logged, BIN)
    r = len(controller.manifest.primitives)
    for k in range(len(logged)):
        psi_p1, z_p, plan = controller.place_maps(
            logged.place_depth[k], None, logged.result_depth[k], None, logged.cameras[k], BIN
        )
        # the place half of infer is what infer computes
        inference = controller.infer(
            logged.place_depth[k], None, logged.cameras[k], BIN,
            logged.place_depth[k], None, logged.result_depth[k], None, logged.cameras[k], BIN,
        )  # fmt: skip
        np.testing.assert_array_equal(psi_p1, inference.psi_p1)
        np.testing.assert_array_equal(z_p, inference.z_p)
        # brute force: the merge NN on every masked pose, one at a time
        with torch.inference_mode():
            z_g = controller.backend.grasp(logged.grasp_windows[k : k + 1]).flatten(1)[0, r:]
        best, best_logit = None, -math.inf
        for rot, i, j in zip(*np.nonzero(plan.mask), strict=True):
            diff = (z_g - torch.from_numpy(z_p[rot, i, j]))[None]
            logit = float(controller.backend.merge(diff)[0])
            if logit > best_logit:
                best, best_logit = (plan.x[rot, i, j], plan.y[rot, i, j], plan.angles[rot]), logit
        np.testing.assert_allclose(chosen[k], best, atol=1e-9)
    metrics = offline_place_error(controller, logged, BIN)
    assert metrics == place_error_metrics(chosen, logged.place_pose)


def test_training_reports_the_offline_error_and_may_monitor_it(trained) -> None:  # noqa: F811
    _, metrics = trained
    assert metrics["val_place_error_places"] >= 1
    assert 0.0 <= metrics["val_place_error_within_10mm"] <= 1.0
    assert metrics["val_place_error_mm_median"] >= 0.0
    config = TrainPlaceConfig(monitor="val_place_error_mm_median")
    assert config.place_error_places == 100
    with pytest.raises(ValueError, match="needs place_error_places"):
        TrainPlaceConfig(monitor="val_place_error_mm_median", place_error_places=0)
    with pytest.raises(ValueError, match="place_error_places must be an integer"):
        TrainPlaceConfig(place_error_places=-1)
