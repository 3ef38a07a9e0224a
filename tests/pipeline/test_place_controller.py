"""The pick-and-place controller (Fig. 6.7): FCN outputs = windowed network, proposal sampling,
Top / Prob / separated selection, poses, heatmaps, ONNX backend, input checks."""

from __future__ import annotations

import re
import shutil
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.artifacts import (
    MERGE_ONNX_FILE,
    PLACE_ONNX_FILES,
    WEIGHTS_FILE,
    ArtifactError,
    save_artifact,
)
from pipeline.export.graphs import export_merge_onnx, export_place_onnx
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.grasp_height import action_height, place_height
from pipeline.inference.plan import ControllerError
from pipeline.networks import PickPlaceNet
from pipeline.resample import resample_color, resample_depth
from pipeline.service.client import ControllerClient
from pipeline.service.server import create_app
from pipeline.tasks.place.controller import (
    PickPlaceController,
    PickPlaceInference,
    sample_proposals,
)
from pipeline.windows import crop_windows, network_input, output_poses
from tests.models import grasp_manifest, rehash, write_model_folder
from tests.serving import Served

pytestmark = pytest.mark.filterwarnings("ignore:the model was trained for a")

PIXEL_M = 0.003125
GRASP_BIN = BinGeometry()  # 0.25 x 0.15 m, the manifest's
GRASP_CAMERA = OrthographicCamera(96, 64, PIXEL_M, 0.4)
PLACE_BIN = BinGeometry(0.2, 0.2, 0.09)  # another bin: another output grid
PLACE_CAMERA = OrthographicCamera(80, 80, PIXEL_M, 0.4)


def scene(camera: OrthographicCamera, bin_geometry: BinGeometry, seed: int):
    """Depth (H, W) float32 and colour (H, W, 3) uint8 of a bin with a few boxes, some holes."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(camera.width_px), np.arange(camera.height_px))
    x, y = camera.pixel_to_xy(u, v)
    z = np.where(bin_geometry.contains_xy(x, y), 0.0, bin_geometry.depth_m)
    color = np.full((*z.shape, 3), 180, np.uint8)
    for _ in range(5):
        cx = rng.uniform(-0.4, 0.4) * bin_geometry.length_m
        cy = rng.uniform(-0.4, 0.4) * bin_geometry.width_m
        half = rng.uniform(0.01, 0.03, 2)
        box = (np.abs(x - cx) < half[0]) & (np.abs(y - cy) < half[1])
        z = np.where(box, rng.uniform(0.02, 0.06), z)
        color[box] = rng.integers(0, 255, 3)
    depth = camera.z_to_depth(z).astype(np.float32)
    depth[rng.random(depth.shape) < 0.02] = np.nan
    return depth, color


def pick_place_manifest(channels: int = 4):
    base = grasp_manifest(channels)
    args = {"image_channels": channels, "num_grasp_primitives": 4, "embedding_dim": 48}
    return replace(base, network="pick_and_place", network_args=args)


def network_images(images: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """(C, H, W) grasp image and (2C, H', W') place + goal image, at the network pixel size."""
    grasp = network_input(images["grasp_depth"], images["grasp_color"], GRASP_CAMERA)
    place = np.concatenate(
        [
            network_input(images["place_depth"], images["place_color"], PLACE_CAMERA),
            network_input(images["goal_depth"], images["goal_color"], PLACE_CAMERA),
        ]
    )
    return torch.from_numpy(grasp), torch.from_numpy(place)


def _standardise(head: torch.nn.Module, logits: torch.Tensor, std: float = 2.0) -> None:
    """Rescale a last layer so that its (B, K, ...) ``logits`` get mean 0, ``std`` per output."""
    dims = [d for d in range(logits.ndim) if d != 1] if logits.ndim > 1 else [0]
    mean, scale = logits.mean(dims), logits.std(dims) / std
    shape = (-1,) + (1,) * (head.weight.ndim - 1)
    head.weight.div_(scale.reshape(shape))
    head.bias.copy_((head.bias - mean) / scale)


@pytest.fixture(scope="module")
def model(images) -> PickPlaceNet:
    """An untrained network whose batch norms hold the test scenes' statistics and whose reward
    and merge logits spread over them like a trained one's (mean 0, std 2), so that the
    selections and the tolerances mean something."""
    torch.manual_seed(0)
    model = PickPlaceNet(4, 4)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.momentum = None  # the cumulative average over the calibration images
    grasp, place = network_images(images)
    with torch.no_grad():
        model.train()
        model.grasp(grasp[None])
        model.place(place[None])
        model.eval()
        g, p = model.grasp(grasp[None]), model.place(place[None])
        _standardise(model.grasp.reward[-1], g[:, :4])
        _standardise(model.place.reward[-1], p[:, :1])
        z_g = g[0, 4:].flatten(1).T  # (positions, E)
        z_p = p[0, 1:].flatten(1).T
        pairs = torch.Generator().manual_seed(0)
        a = torch.randint(len(z_g), (4000,), generator=pairs)
        b = torch.randint(len(z_p), (4000,), generator=pairs)
        differences = z_g[a] - z_p[b]
        hidden = model.merge.layers[:-1](differences)
        _standardise(model.merge.layers[-1], model.merge.layers[-1](hidden)[:, None])
    return model


@pytest.fixture(scope="module")
def controller(model) -> PickPlaceController:
    return PickPlaceController.from_model(model, pick_place_manifest())


@pytest.fixture(scope="module")
def images() -> dict[str, np.ndarray]:
    grasp_depth, grasp_color = scene(GRASP_CAMERA, GRASP_BIN, 0)
    place_depth, place_color = scene(PLACE_CAMERA, PLACE_BIN, 1)
    goal_depth, goal_color = scene(PLACE_CAMERA, PLACE_BIN, 2)
    return {
        "grasp_depth": grasp_depth,
        "grasp_color": grasp_color,
        "place_depth": place_depth,
        "place_color": place_color,
        "goal_depth": goal_depth,
        "goal_color": goal_color,
    }


def run_infer(controller: PickPlaceController, images: dict, **changes) -> PickPlaceInference:
    values = {**images, **changes}
    return controller.infer(
        values["grasp_depth"],
        values["grasp_color"],
        values.get("grasp_camera", GRASP_CAMERA),
        GRASP_BIN,
        values["place_depth"],
        values["place_color"],
        values["goal_depth"],
        values["goal_color"],
        values.get("place_camera", PLACE_CAMERA),
        PLACE_BIN,
    )


@pytest.fixture(scope="module")
def inference(controller, images) -> PickPlaceInference:
    return run_infer(controller, images)


def run_select(controller, inference, images, seed=0, **kwargs):
    return controller.select(
        inference,
        np.random.default_rng(seed),
        grasp_depth=images["grasp_depth"],
        grasp_camera=GRASP_CAMERA,
        place_depth=images["place_depth"],
        place_camera=PLACE_CAMERA,
        **kwargs,
    )


def test_inference_covers_every_grasp_and_place(inference):
    assert inference.psi_g.shape == (20, 4, 48, 48)
    assert inference.z_g.shape == (20, 48, 48, 48)
    assert inference.psi_p1.shape == (20, 47, 47)
    assert inference.z_p.shape == (20, 47, 47, 48)
    for psi in (inference.psi_g, inference.psi_p1):
        assert psi.dtype == np.float32 and psi.min() >= 0 and psi.max() <= 1
    mask = inference.place_plan.mask
    # the calibrated heads spread their rewards like a trained network's
    assert inference.psi_p1[mask].std() > 0.1
    assert inference.psi_g[inference.grasp_plan.valid].std() > 0.1
    assert inference.grasp_plan.valid.shape == inference.psi_g.shape
    assert set(inference.timings_ms) == {
        "preprocess",
        "rotate",
        "grasp_network",
        "place_network",
        "postprocess",
        "total",
    }


def test_estimates_equal_the_windowed_network_at_the_chosen_poses(
    controller, model, images, inference
):
    """PickPlaceNet.forward on 32 x 32 windows at the chosen grasp and place poses (training's
    path) gives the controller's psi_g, psi_p1 and the merged psi_p of the same pair."""
    decisions = [
        run_select(controller, inference, images, seed, strategy="prob") for seed in range(8)
    ]
    decisions += [run_select(controller, inference, images, strategy="top")]
    decisions += [run_select(controller, inference, images, separated=True)]
    grasp_image, place_image = network_images(images)
    b = len(decisions)
    grasp_poses = np.array([(d.grasp_pose.x, d.grasp_pose.y, d.grasp_pose.a) for d in decisions])
    place_poses = np.array([(d.place_pose.x, d.place_pose.y, d.place_pose.a) for d in decisions])
    grasp_windows = crop_windows(grasp_image.expand(b, -1, -1, -1), GRASP_CAMERA, grasp_poses)
    place_windows = crop_windows(place_image.expand(b, -1, -1, -1), PLACE_CAMERA, place_poses)
    with torch.no_grad():
        grasp_logits, place_logits, merge_logits = model(grasp_windows, place_windows)
    k = [d.grasp_primitive_index for d in decisions]
    np.testing.assert_allclose(
        [d.psi_g for d in decisions], torch.sigmoid(grasp_logits)[range(b), k], atol=1e-4
    )
    np.testing.assert_allclose(
        [d.psi_p1 for d in decisions], torch.sigmoid(place_logits), atol=1e-4
    )
    np.testing.assert_allclose([d.psi_p for d in decisions], torch.sigmoid(merge_logits), atol=1e-4)
    assert len({(d.grasp_pose, d.place_pose) for d in decisions}) > 5


def test_sampler_draws_without_replacement_in_proportion_to_the_weights():
    weights = np.array([0.0, 1.0, 2.0, 3.0, 0.0, 4.0])
    rng = np.random.default_rng(0)
    draws = 20000
    first = np.array([sample_proposals(weights, 1, rng)[0] for _ in range(draws)])
    frequencies = np.bincount(first, minlength=6) / draws
    np.testing.assert_allclose(frequencies, weights / weights.sum(), atol=0.012)
    # n = 2: P(k among the two) = p_k + sum_{j != k} p_j p_k / (1 - p_j), successive draws
    p = weights / weights.sum()
    inclusion = p + np.array(
        [sum(p[j] * p[k] / (1 - p[j]) for j in range(6) if j != k) for k in range(6)]
    )
    pairs = np.array([sample_proposals(weights, 2, rng) for _ in range(draws)])
    assert np.all(pairs[:, 0] != pairs[:, 1])
    np.testing.assert_allclose(
        np.bincount(pairs.ravel(), minlength=6) / draws, inclusion, atol=0.015
    )
    # fewer positive weights than n: all of them, each once, never a zero weight
    every = sample_proposals(weights, 10, rng)
    assert sorted(every) == [1, 2, 3, 5]
    large = rng.random(5000) * (rng.random(5000) < 0.5)
    drawn = sample_proposals(large, 200, rng)
    assert len(drawn) == len(set(drawn)) == 200 and np.all(large[drawn] > 0)
    assert sample_proposals(np.zeros(4), 3, rng).size == 0
    for bad, n in ((np.array([1.0, -1.0]), 1), (np.array([1.0, np.nan]), 1), (weights, 0)):
        with pytest.raises(ValueError):
            sample_proposals(bad, n, rng)


def test_top_picks_the_argmax_of_the_product_over_the_proposals(
    controller, model, images, inference
):
    decision = run_select(controller, inference, images, n=50)
    pairs = decision.proposals
    assert pairs.grasp_index.shape == (50,) and pairs.place_index.shape == (50,)
    assert len(set(pairs.grasp_index)) == 50 and len(set(pairs.place_index)) == 50
    assert inference.grasp_plan.valid.ravel()[pairs.grasp_index].all()
    assert inference.place_plan.mask.ravel()[pairs.place_index].all()
    # merge of every embedding difference, as the merge NN computes it
    r, _, i, j = np.unravel_index(pairs.grasp_index, inference.psi_g.shape)
    rp, ip, jp = np.unravel_index(pairs.place_index, inference.psi_p1.shape)
    z_g, z_p = inference.z_g[r, i, j], inference.z_p[rp, ip, jp]
    with torch.no_grad():
        expected = torch.sigmoid(model.merge(torch.from_numpy(z_g[:, None] - z_p[None]))).numpy()
    np.testing.assert_allclose(pairs.psi_p, expected, atol=1e-6)
    assert pairs.psi_p.std() > 0.05
    psi_g = inference.psi_g.ravel()[pairs.grasp_index]
    np.testing.assert_allclose(pairs.reward, psi_g[:, None] * pairs.psi_p, rtol=1e-6)
    np.testing.assert_allclose(pairs.grasp_xy[:, 0], inference.grasp_plan.x[r, i, j])
    a, b = np.unravel_index(np.argmax(pairs.reward), pairs.reward.shape)
    assert decision.reward == pytest.approx(float(pairs.reward.max()))
    assert decision.psi_g == inference.psi_g.ravel()[pairs.grasp_index[a]]
    assert decision.psi_p1 == inference.psi_p1.ravel()[pairs.place_index[b]]
    assert decision.reward == pytest.approx(decision.psi_g * decision.psi_p)
    assert (decision.grasp_pose.x, decision.place_pose.y) == (
        inference.grasp_plan.x[r[a], i[a], j[a]],
        inference.place_plan.y[rp[b], ip[b], jp[b]],
    )
    # psi^alpha favours high rewards: the proposals' mean psi exceeds the valid mean
    assert psi_g.mean() > inference.psi_g[inference.grasp_plan.valid].mean()
    assert {"sample", "merge", "select", "height", "heatmap", "total"} <= set(decision.timings_ms)
    assert decision.timings_ms["total"] >= inference.timings_ms["total"]


def test_prob_draws_one_of_the_proposed_pairs(controller, images, inference):
    decisions = [
        run_select(controller, inference, images, seed, n=20, strategy="prob") for seed in range(6)
    ]
    for d in decisions:
        rewards = d.proposals.reward
        assert d.reward in rewards and rewards.shape == (20, 20)
    assert len({d.reward for d in decisions}) > 1


def test_separated_picks_the_independent_argmaxes(controller, images, inference):
    decision = run_select(controller, inference, images, separated=True)
    valid, mask = inference.grasp_plan.valid, inference.place_plan.mask
    assert decision.psi_g == inference.psi_g[valid].max()
    assert decision.psi_p1 == inference.psi_p1[mask].max()
    assert decision.reward == pytest.approx(decision.psi_g * decision.psi_p1)
    assert decision.proposals is None and decision.separated
    assert 0 < decision.psi_p < 1
    r, (i, j) = decision.place_rotation_index, decision.place_output_index
    assert inference.psi_p1[r, i, j] == decision.psi_p1
    explore = run_select(controller, inference, images, separated=True, strategy="prob")
    assert explore.proposals is None and explore.psi_g in inference.psi_g[valid]


def test_poses_get_their_heights_from_the_depth_images(controller, images, inference):
    decision = run_select(controller, inference, images, seed=3, strategy="prob")
    g = decision.grasp_pose
    width = controller.manifest.primitives[decision.grasp_primitive_index].gripper_width_m
    assert decision.gripper_width_m == width
    assert decision.grasp_primitive == f"grasp_{decision.grasp_primitive_index}"
    assert g.z == action_height(images["grasp_depth"], GRASP_CAMERA, g.x, g.y, g.a, width)
    p = decision.place_pose
    assert p.z == place_height(images["place_depth"], PLACE_CAMERA, p.x, p.y, PLACE_BIN)
    assert p.a == inference.place_plan.angles[decision.place_rotation_index]
    assert GRASP_BIN.contains_xy(g.x, g.y) and PLACE_BIN.contains_xy(p.x, p.y)


def test_place_height_is_the_top_within_two_centimetres_inside_the_bin():
    camera = OrthographicCamera(80, 80, PIXEL_M, 0.4)
    u, v = np.meshgrid(np.arange(80), np.arange(80))
    x, y = camera.pixel_to_xy(u, v)
    z = np.where(PLACE_BIN.contains_xy(x, y), 0.0, PLACE_BIN.depth_m)
    z = np.where(np.hypot(x - 0.05, y) < 0.005, 0.04, z)  # a post at (0.05, 0)
    depth = camera.z_to_depth(z).astype(np.float32)
    assert place_height(depth, camera, 0.035, 0.0, PLACE_BIN) == pytest.approx(0.04)
    assert place_height(depth, camera, 0.02, 0.0, PLACE_BIN) == pytest.approx(0.0)
    assert place_height(depth, camera, 0.095, 0.0, PLACE_BIN) == pytest.approx(0.0)  # wall not
    holes = np.where(np.hypot(x - 0.05, y) < 0.005, np.nan, depth).astype(np.float32)
    assert place_height(holes, camera, 0.05, 0.0, PLACE_BIN) == pytest.approx(0.0)
    assert place_height(np.full_like(depth, np.nan), camera, 0.0, 0.0, PLACE_BIN) == 0.0


def test_heatmaps_average_the_rotations_back_onto_the_bin_frame(controller, inference):
    def f(x, y):
        return 0.5 + 1.5 * x - 2.0 * y

    plan = inference.place_plan
    psi_p1 = f(plan.x, plan.y).astype(np.float32)
    psi_g = np.repeat(f(inference.grasp_plan.x, inference.grasp_plan.y)[:, None], 4, 1)
    linear = replace(inference, psi_g=psi_g.astype(np.float32), psi_p1=psi_p1)
    grasp_heat, place_heat = controller.heatmaps(linear)
    for heat, current, bin_geometry in (
        (grasp_heat, inference.grasp_plan, GRASP_BIN),
        (place_heat, plan, PLACE_BIN),
    ):
        gx, gy = output_poses(current.camera, np.zeros(1), current.side_px)
        interior = bin_geometry.contains_xy(gx[0], gy[0], 0.02)
        np.testing.assert_allclose(heat[interior], f(gx[0], gy[0])[interior], atol=1e-5)
        assert np.all(heat[~bin_geometry.contains_xy(gx[0], gy[0])] == 0)
    assert grasp_heat.shape == (48, 48) and place_heat.shape == (47, 47)


def test_finer_cameras_are_downsampled_to_the_same_outputs(controller, images, inference):
    fine = OrthographicCamera(192, 128, PIXEL_M / 2, 0.4)
    depth, color = scene(fine, GRASP_BIN, 5)
    size = (GRASP_CAMERA.width_px, GRASP_CAMERA.height_px)
    coarse = run_infer(
        controller,
        images,
        grasp_depth=resample_depth(depth, size),
        grasp_color=resample_color(color, size),
    )
    resampled = run_infer(
        controller, images, grasp_depth=depth, grasp_color=color, grasp_camera=fine
    )
    np.testing.assert_array_equal(resampled.psi_g, coarse.psi_g)
    np.testing.assert_array_equal(resampled.z_g, coarse.z_g)
    np.testing.assert_array_equal(resampled.psi_p1, inference.psi_p1)


@pytest.fixture(scope="module")
def folder(model, tmp_path_factory) -> Path:
    """A model folder as the export writes it: weights, manifest and the three ONNX graphs."""
    folder = tmp_path_factory.mktemp("models") / "place"
    written = tmp_path_factory.mktemp("graphs")
    export_place_onnx(model, written)
    graphs = {
        name: lambda _model, path, source=written / name: shutil.copyfile(source, path)
        for name in PLACE_ONNX_FILES
    }
    save_artifact(folder, model, pick_place_manifest(), graphs=graphs)
    return folder


def test_folder_backends_match_the_in_memory_network(folder, images, inference):
    torch_controller = PickPlaceController.from_folder(folder, backend="torch")
    loaded = run_infer(torch_controller, images)
    np.testing.assert_array_equal(loaded.psi_g, inference.psi_g)
    np.testing.assert_array_equal(loaded.z_p, inference.z_p)
    onnx_controller = PickPlaceController.from_folder(folder, backend="onnx")
    onnx = run_infer(onnx_controller, images)
    # fp32 kernels differ by CPU: up to 1.3e-5 on an AVX2-only EPYC (2.6e-5 on trained raw outputs)
    for name in ("psi_g", "z_g", "psi_p1", "z_p"):
        np.testing.assert_allclose(getattr(onnx, name), getattr(inference, name), atol=5e-5)
    expected = run_select(torch_controller, loaded, images, seed=7)
    decision = run_select(onnx_controller, onnx, images, seed=7)
    assert decision.grasp_pose == expected.grasp_pose
    assert decision.place_pose == expected.place_pose
    assert decision.psi_p == pytest.approx(expected.psi_p, abs=1e-4)


def test_bad_models_are_rejected(model, folder, tmp_path):
    with pytest.raises(ArtifactError, match="needs a 'pick_and_place' network"):
        PickPlaceController.from_model(model, grasp_manifest())
    with pytest.raises(ArtifactError, match="the manifest says"):
        PickPlaceController.from_model(PickPlaceNet(1, 4), pick_place_manifest(4))
    with pytest.raises(ValueError, match="unknown backend 'tflite'"):
        PickPlaceController.from_folder(folder, backend="tflite")
    save_artifact(tmp_path / "no_onnx", model, pick_place_manifest())
    with pytest.raises(ArtifactError, match=r"has no grasp\.onnx"):
        PickPlaceController.from_folder(tmp_path / "no_onnx", backend="onnx")


@pytest.mark.parametrize("name", [WEIGHTS_FILE, MERGE_ONNX_FILE])
def test_a_garbage_model_file_is_refused_by_both_backends(folder, tmp_path, name):
    copy = Path(shutil.copytree(folder, tmp_path / "place"))
    (copy / name).write_bytes(b"\x00garbage")
    for backend in ("torch", "onnx"):
        with pytest.raises(ArtifactError, match=re.escape(f"{copy / name} is not the file")):
            PickPlaceController.from_folder(copy, backend=backend)


class _ColumnMerge(torch.nn.Module):
    """The merge NN giving (N, 1) logits instead of (N,)."""

    def __init__(self, merge: torch.nn.Module) -> None:
        super().__init__()
        self.merge = merge

    def forward(self, differences: torch.Tensor) -> torch.Tensor:
        return self.merge(differences)[:, None]


def test_a_graph_of_other_outputs_is_refused(model, folder, tmp_path):
    copy = Path(shutil.copytree(folder, tmp_path / "place"))
    merge = _ColumnMerge(model.merge).eval()
    export_merge_onnx(merge, copy / MERGE_ONNX_FILE, model.embedding_dim)
    rehash(copy)
    with pytest.raises(ArtifactError, match=r"merge\.onnx: output .* the manifest's \? float32"):
        PickPlaceController.from_folder(copy, backend="onnx")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"grasp_depth": "short"}, "does not match the camera"),
        ({"place_depth": "short", "goal_depth": "short"}, "does not match the camera"),
        ({"goal_depth": "short"}, "goal image .* differs in shape from the place image"),
        ({"goal_color": None}, "no colour was given"),
        ({"grasp_color": None}, "no colour was given"),
        ({"grasp_camera": OrthographicCamera(192, 128, 0.002, 0.4)}, "is not an integer"),
        ({"grasp_camera": OrthographicCamera(96, 64, 0.002, 0.4)}, "must see the whole bin"),
    ],
)
def test_bad_images_are_rejected(controller, images, change, message):
    short = {k: v[:-2] for k, v in images.items() if k.endswith("depth")}
    values = {k: short[k] if v == "short" else v for k, v in change.items()}
    with pytest.raises(ControllerError, match=message):
        run_infer(controller, images, **values)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n": 0}, "n must be an integer >= 1"),
        ({"alpha": 0.0}, "alpha must be > 0"),
        ({"alpha": -1.0}, "alpha must be > 0"),
        ({"strategy": "egreedy"}, "unknown strategy 'egreedy'"),
    ],
)
def test_bad_selection_arguments_are_rejected(controller, images, inference, kwargs, message):
    with pytest.raises(ControllerError, match=message):
        run_select(controller, inference, images, **kwargs)
    with pytest.raises(ControllerError, match="grasp depth image given to select is not the one"):
        controller.select(
            inference,
            np.random.default_rng(0),
            grasp_depth=images["grasp_depth"][:-1],
            grasp_camera=GRASP_CAMERA,
            place_depth=images["place_depth"],
            place_camera=PLACE_CAMERA,
        )
    with pytest.raises(ControllerError, match="place camera given to select"):
        controller.select(
            inference,
            np.random.default_rng(0),
            grasp_depth=images["grasp_depth"],
            grasp_camera=GRASP_CAMERA,
            place_depth=images["place_depth"],
            place_camera=OrthographicCamera(
                PLACE_CAMERA.width_px, PLACE_CAMERA.height_px, PLACE_CAMERA.pixel_size_m, 0.5
            ),
        )


def test_the_service_decides_pick_and_place_as_in_process(folder, images):
    """`python -m pipeline.serve` on a pick-and-place folder: POST /v1/place gives the
    in-process decision for the same seed; /v1/decide refuses it with a pointer."""
    served = Served(create_app(folder))  # auto: the exported graphs
    try:
        client = ControllerClient(served.url)
        assert client.health()["pick_and_place"] is True
        assert client.health()["backend"] == "onnx"
        grasp = (images["grasp_depth"], images["grasp_color"], GRASP_CAMERA, GRASP_BIN)
        place = (images["place_depth"], images["place_color"], PLACE_CAMERA, PLACE_BIN)
        goal = (images["goal_depth"], images["goal_color"])
        local = PickPlaceController.from_folder(folder, backend="onnx")
        expected = run_select(local, run_infer(local, images), images, seed=3, strategy="prob")
        remote = client.decide_place(grasp, place, goal, strategy="prob", seed=3)
        for name in ("grasp_pose", "place_pose"):
            got, want = asdict(getattr(remote, name)), asdict(getattr(expected, name))
            assert got == pytest.approx(want, abs=1e-9), name
        assert remote.reward == pytest.approx(expected.reward, abs=1e-6)
        with pytest.raises(ControllerError, match="decides at /v1/place"):
            client.decide(images["grasp_depth"], images["grasp_color"], GRASP_CAMERA, GRASP_BIN)
    finally:
        served.stop()


def test_the_sim_cells_place_policy_through_the_service_decides_as_in_process(
    folder, images, tmp_path
):
    """``--controller-url`` for the place task: the model policy's actions from POST /v1/place
    equal the in-process controller's with the generator seeded by the same draw."""
    from sim_collect.policies import Observation
    from sim_collect.tasks.place.policies import ModelPickPlacePolicy

    def observation(name: str, camera, bin_geometry) -> Observation:
        depth, color = images[f"{name}_depth"], images[f"{name}_color"]
        return Observation(name, depth, color, camera, bin_geometry, 0)

    grasp = observation("grasp", GRASP_CAMERA, GRASP_BIN)
    place = observation("place", PLACE_CAMERA, PLACE_BIN)
    goal = observation("goal", PLACE_CAMERA, PLACE_BIN)
    widths = tuple(p.gripper_width_m for p in pick_place_manifest().primitives)
    served = Served(create_app(folder, backend="onnx"))
    grasp_only = tmp_path / "grasp"
    write_model_folder(grasp_only)
    grasp_served = Served(create_app(grasp_only, backend="torch"))
    try:
        remote = ModelPickPlacePolicy(widths, controller_url=served.url, strategy="prob:50")
        local = ModelPickPlacePolicy(widths, folder, strategy="prob:50", backend="onnx")
        assert remote.model_id == local.model_id and remote.needs_color == local.needs_color
        seed = int(np.random.default_rng(2).integers(2**63))
        got = remote.select(grasp, place, goal, np.random.default_rng(2))
        want = local.select(grasp, place, goal, np.random.default_rng(seed))
        for a, b in zip(got, want, strict=True):
            assert (a.primitive, a.primitive_index, a.rotation_index) == (
                b.primitive,
                b.primitive_index,
                b.rotation_index,
            )
            assert asdict(a.pose) == pytest.approx(asdict(b.pose), abs=1e-9)
            assert a.estimated_reward == pytest.approx(b.estimated_reward, abs=1e-6)
            assert a.policy == "model:prob:50" and a.model_id == local.model_id
        with pytest.raises(ValueError, match="does not serve pick-and-place"):
            ModelPickPlacePolicy(widths, controller_url=grasp_served.url)
    finally:
        served.stop()
        grasp_served.stop()
