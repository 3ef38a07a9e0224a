"""The deployable controller: validation, shapes, FCN = cropped window, mask, selection, heatmap."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.adaptive import GripperModel, LateralAdapter
from pipeline.artifacts import ONNX_FILE, WEIGHTS_FILE, ArtifactError, load_torch_model
from pipeline.collision_check import clear_tilt, collides
from pipeline.controller import MAX_RESELECTIONS, GraspController, Inference
from pipeline.cpu import native_bf16
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.grasp_height import action_height, jaws_inside_bin
from pipeline.inference.backends import BACKEND_CHOICES, BACKENDS, fold_batch_norm
from pipeline.inference.plan import MASK_MARGIN_M, ControllerError, usable_depth
from pipeline.planar_first import PlanarFirstAdapter
from pipeline.resample import resample_color, resample_depth
from pipeline.windows import crop_windows, network_input, output_poses, rotated_canvases
from tests.models import edit_manifest, poison_weights, rehash, write_model_folder

BIN = BinGeometry()
CELL_CAMERA = OrthographicCamera(width_px=192, height_px=128, pixel_size_m=0.0015625, height_m=0.4)
"""The simulated cell's camera: the bin plus 2.5 cm, at half the network's pixel size."""
NETWORK_CAMERA = CELL_CAMERA.resized(0.003125)


def scene_images(camera: OrthographicCamera, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W) float32 and colour (H, W, 3) uint8 of a bin with a few boxes on its floor."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(camera.width_px), np.arange(camera.height_px))
    x, y = camera.pixel_to_xy(u, v)
    z = np.where(BIN.contains_xy(x, y), 0.0, BIN.depth_m)
    color = np.full((*z.shape, 3), 200, np.uint8)
    for _ in range(6):
        cx, cy = rng.uniform(-0.1, 0.1), rng.uniform(-0.06, 0.06)
        half = rng.uniform(0.01, 0.03, 2)
        box = (np.abs(x - cx) < half[0]) & (np.abs(y - cy) < half[1])
        z = np.where(box, rng.uniform(0.02, 0.06), z)
        color[box] = rng.integers(0, 255, 3)
    depth = camera.z_to_depth(z).astype(np.float32)
    depth[rng.random(depth.shape) < 0.02] = np.nan  # stereo-like holes
    return depth, color


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("models")
    write_model_folder(root / "rgbd", onnx=True)
    write_model_folder(root / "depth", in_channels=1, seed=3)
    return {"rgbd": root / "rgbd", "depth": root / "depth"}


@pytest.fixture(scope="module")
def controller(folders) -> GraspController:
    return GraspController.from_folder(folders["rgbd"], backend="torch")


@pytest.fixture(scope="module")
def images() -> tuple[np.ndarray, np.ndarray]:
    return scene_images(CELL_CAMERA)


@pytest.fixture(scope="module")
def inference(controller, images) -> Inference:
    depth, color = images
    return controller.infer(depth, color, CELL_CAMERA, BIN)


def network_image(depth: np.ndarray, color: np.ndarray | None) -> torch.Tensor:
    """(1, C, H, W) network input of cell images, downsampled as the tuples are."""
    size = (NETWORK_CAMERA.width_px, NETWORK_CAMERA.height_px)
    small_color = resample_color(color, size) if color is not None else None
    return torch.from_numpy(
        network_input(resample_depth(depth, size), small_color, NETWORK_CAMERA)
    )[None]


def test_rewards_cover_rotations_primitives_and_outputs(inference):
    assert inference.rewards.shape == (20, 4, 48, 48)
    assert inference.x.shape == inference.y.shape == inference.mask.shape == (20, 48, 48)
    assert inference.rewards.dtype == np.float32
    assert inference.rewards.min() >= 0 and inference.rewards.max() <= 1
    assert set(inference.timings_ms) == {"preprocess", "rotate", "network", "postprocess", "total"}


def test_reduced_evaluation_equals_the_full_canvases_inside_the_mask(controller, images, inference):
    model = controller.backend.model
    plan = inference.plan
    canvases = rotated_canvases(network_image(*images)[0], plan.camera, plan.angles, plan.side_px)
    with torch.no_grad():
        full = torch.sigmoid(model(canvases)).numpy()  # (R, P, 48, 48)
    valid = np.broadcast_to(inference.mask[:, None], full.shape)
    assert np.max(np.abs(full - inference.rewards)[valid]) < 1e-5


def test_output_equals_the_network_on_the_window_at_the_decision_pose(
    controller, images, inference
):
    depth, color = images
    model = controller.backend.model
    image = network_image(depth, color)
    rng = np.random.default_rng(0)
    decisions = [controller.select(inference, "random", rng, depth, CELL_CAMERA) for _ in range(40)]
    poses = np.array([(d.pose.x, d.pose.y, d.pose.a) for d in decisions])
    windows = crop_windows(image.expand(len(poses), -1, -1, -1), NETWORK_CAMERA, poses)
    with torch.no_grad():
        expected = torch.sigmoid(model(windows))[:, :, 0, 0].numpy()  # (B, P)
    for k, decision in enumerate(decisions):
        assert decision.estimated_reward == pytest.approx(
            expected[k, decision.primitive_index], abs=1e-5
        )
        assert decision.pose.a == inference.angles[decision.rotation_index]
    assert len({d.rotation_index for d in decisions}) > 5


def test_mask_is_the_bin_with_a_margin(inference):
    inside = BIN.contains_xy(inference.x, inference.y, MASK_MARGIN_M)
    np.testing.assert_array_equal(inference.mask, inside)
    assert inference.mask.any() and not inference.mask.all()
    assert np.all(
        inference.rewards[~np.broadcast_to(inference.mask[:, None], (20, 4, 48, 48))] >= 0
    )


def test_every_selected_pose_lies_inside_the_bin(controller, images, inference):
    depth, _ = images
    rng = np.random.default_rng(1)
    for spec in ("random", "prob:0", "top:50"):
        for _ in range(40):
            pose = controller.select(inference, spec, rng, depth, CELL_CAMERA).pose
            assert BIN.contains_xy(pose.x, pose.y, MASK_MARGIN_M - 1e-9)


def test_top1_picks_the_argmax_and_completes_the_pose(controller, images, inference):
    depth, _ = images
    decision = controller.select(inference, "top:1", np.random.default_rng(0), depth, CELL_CAMERA)
    valid = inference.valid
    assert decision.estimated_reward == inference.rewards[valid].max()
    r, (i, j) = decision.rotation_index, decision.output_index
    assert (decision.pose.x, decision.pose.y) == (inference.x[r, i, j], inference.y[r, i, j])
    width = controller.manifest.primitives[decision.primitive_index].gripper_width_m
    assert decision.gripper_width_m == width
    assert decision.primitive == f"grasp_{decision.primitive_index}"
    z = action_height(depth, CELL_CAMERA, decision.pose.x, decision.pose.y, decision.pose.a, width)
    assert decision.pose.z == z
    u, v = CELL_CAMERA.xy_to_pixel(decision.pose.x, decision.pose.y)
    assert decision.pixel == (u, v)
    assert decision.heatmap.shape == (48, 48)
    assert {"select", "height", "heatmap", "total"} <= set(decision.timings_ms)
    assert decision.timings_ms["total"] >= inference.timings_ms["total"]


def test_a_lateral_adapter_completes_the_same_planar_choice_with_its_tilt(
    controller, images, inference
):
    depth, _ = images
    planar = controller.select(inference, "top:1", np.random.default_rng(0), depth, CELL_CAMERA)
    adapter = LateralAdapter()
    controller.lateral = adapter
    try:
        tilted = controller.select(inference, "top:1", np.random.default_rng(0), depth, CELL_CAMERA)
    finally:
        controller.lateral = None
    expected, _ = adapter.adapt(depth, CELL_CAMERA, planar.pose, planar.gripper_width_m)
    assert tilted.pose == expected
    assert (tilted.pose.x, tilted.pose.y, tilted.pose.a) == (
        planar.pose.x,
        planar.pose.y,
        planar.pose.a,
    )
    assert "lateral" in tilted.timings_ms and "lateral" not in planar.timings_ms


def test_the_model_based_check_reselects_planar_grasps_until_the_hand_is_free(
    folders, images, inference
):
    depth, _ = images
    hand = GripperModel()
    plain = GraspController.from_folder(folders["rgbd"], backend="torch")
    checked = GraspController.from_folder(folders["rgbd"], backend="torch")
    checked.collision_check = hand
    usable = usable_depth(depth, CELL_CAMERA)
    hits = 0
    for seed in range(8):
        first = plain.select(inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA)
        chosen = checked.select(
            inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA
        )
        assert "collision_check" in chosen.timings_ms
        assert "collision_check" not in first.timings_ms and plain.last_reselections == 0
        # One heatmap of all rewards, however many grasps were ruled out on the way.
        np.testing.assert_array_equal(chosen.heatmap, first.heatmap)
        if collides(usable, CELL_CAMERA, first.pose, first.gripper_width_m, hand):
            hits += 1
            assert checked.last_reselections >= 1 and chosen.pose != first.pose
        else:
            assert checked.last_reselections == 0 and chosen.pose == first.pose
        free = not collides(usable, CELL_CAMERA, chosen.pose, chosen.gripper_width_m, hand)
        assert free or checked.last_reselections == MAX_RESELECTIONS
    assert hits >= 1, "the untrained network's grasps should meet the boxes now and then"
    assert inference.excluded is None  # the caller's inference is left as it was


def test_heatmap_rotates_every_rotation_back_onto_the_bin_frame(controller, inference):
    """Rewards that are a linear function of (x, y) average back to that function (Fig. 5.2)."""

    def f(x, y):
        return 0.5 + 1.5 * x - 2.0 * y

    rewards = np.repeat(f(inference.x, inference.y)[:, None], 4, axis=1).astype(np.float32)
    heatmap = controller.heatmap(Inference(rewards, inference.plan, {}))
    gx, gy = output_poses(inference.plan.camera, np.zeros(1), inference.plan.side_px)
    interior = BIN.contains_xy(gx[0], gy[0], MASK_MARGIN_M + 0.01)
    np.testing.assert_allclose(heatmap[interior], f(gx[0], gy[0])[interior], atol=1e-5)
    assert np.all(heatmap[~BIN.contains_xy(gx[0], gy[0])] == 0)


def test_onnx_and_bf16_backends_agree_with_torch(folders, images, inference):
    depth, color = images
    valid = inference.valid
    tolerances = {"onnx": 1e-5, "torch-bf16": 2e-2}
    for backend, tolerance in tolerances.items():
        other = GraspController.from_folder(folders["rgbd"], backend=backend)
        rewards = other.infer(depth, color, CELL_CAMERA, BIN).rewards
        assert np.max(np.abs(rewards - inference.rewards)[valid]) <= tolerance, backend
    # onnx-int8 needs a calibrated export: tests/pipeline/test_quantize.py
    assert set(BACKENDS) == set(tolerances) | {"torch", "onnx-int8"}


def test_folded_batch_norm_is_the_same_function(folders):
    model, _ = load_torch_model(folders["rgbd"])
    image = torch.rand(2, 4, 40, 50)
    with torch.no_grad():
        np.testing.assert_allclose(fold_batch_norm(model)(image), model(image), atol=1e-5)


def test_images_at_the_network_pixel_size_give_the_same_rewards(controller, images, inference):
    depth, color = images
    size = (NETWORK_CAMERA.width_px, NETWORK_CAMERA.height_px)
    small = controller.infer(
        resample_depth(depth, size), resample_color(color, size), NETWORK_CAMERA, BIN
    )
    np.testing.assert_array_equal(small.rewards, inference.rewards)
    np.testing.assert_array_equal(small.x, inference.x)


def test_a_depth_only_model_ignores_colour(folders, images):
    depth, color = images
    controller = GraspController.from_folder(folders["depth"], backend="torch")
    without = controller.infer(depth, None, CELL_CAMERA, BIN)
    with_color = controller.infer(depth, color, CELL_CAMERA, BIN)
    assert without.rewards.shape == (20, 4, 48, 48)
    np.testing.assert_array_equal(without.rewards, with_color.rewards)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"depth": "float64"}, "depth must be float32 metres, got float64"),
        ({"depth": "3d"}, r"depth must be an \(H, W\) array"),
        ({"depth": "small"}, "does not match the camera"),
        ({"color": None}, "no colour was given"),
        ({"color": "float"}, "colour must be"),
        ({"depth": "nan"}, r"only 0% of the depth image is usable.*NaN or infinite 100%"),
        ({"depth": "holes"}, r"only \d+% of the depth image is usable"),
        ({"depth": "zero"}, r"zero \(no data\) 100%"),
        ({"depth": "negative"}, r"negative 9\d%"),
        ({"depth": "far"}, r"beyond the floor \(0.4 m away\) 100%"),
        ({"camera": OrthographicCamera(192, 128, 0.0015625, 0.05)}, "not above the bin's"),
        ({"camera": OrthographicCamera(128, 128, 0.0015625, 0.4)}, "must see the whole bin"),
        (
            {"camera": OrthographicCamera(192, 128, 0.002, 0.4)},
            "ratio 1.562 is not an integer",
        ),
        ({"camera": OrthographicCamera(192, 128, 0.00625, 0.4)}, "ratio 0.5 is not an integer"),
    ],
)
def test_bad_inputs_are_rejected_with_a_clear_message(controller, images, change, message):
    depth, color = images
    variants = {
        "float64": depth.astype(np.float64),
        "3d": depth[..., None],
        "small": depth[:-2],
        "nan": np.full_like(depth, np.nan),
        "zero": np.zeros_like(depth),
        "negative": -depth,
        "far": np.full_like(depth, 1e9),
        "holes": np.where(np.random.default_rng(0).random(depth.shape) < 0.3, depth, np.nan),
        "float": color.astype(np.float32),
    }
    values = {"depth": depth, "color": color, "camera": CELL_CAMERA}
    values.update({k: variants.get(v, v) if isinstance(v, str) else v for k, v in change.items()})
    with pytest.raises(ControllerError, match=message):
        controller.infer(values["depth"], values["color"], values["camera"], BIN)


def test_select_refuses_an_image_or_camera_that_infer_did_not_see(controller, images, inference):
    depth, _ = images
    rng = np.random.default_rng(0)
    with pytest.raises(ControllerError, match="camera given to select"):
        controller.select(
            inference, "top:1", rng, depth, OrthographicCamera(192, 128, 0.0015625, 0.5)
        )
    other = depth.copy()
    other[60, 90] -= 0.01
    with pytest.raises(ControllerError, match="depth image given to select is not the one"):
        controller.select(inference, "top:1", rng, other, CELL_CAMERA)
    assert controller.select(inference, "top:1", rng, depth.copy(), CELL_CAMERA).pose


@pytest.mark.parametrize("fault", ["negative", "zero", "far"])
def test_selected_poses_stay_inside_the_bin_whatever_the_faulty_pixels(controller, images, fault):
    depth, color = images
    rng = np.random.default_rng(1)
    faulty = depth.copy()
    patch = rng.random(depth.shape) < 0.3  # under the rejection threshold
    faulty[patch] = {"negative": -0.3, "zero": 0.0, "far": 50.0}[fault]
    inference = controller.infer(faulty, color, CELL_CAMERA, BIN)
    for spec in ("top:1", "prob:5", "random"):
        pose = controller.select(inference, spec, rng, faulty, CELL_CAMERA).pose
        assert abs(pose.x) <= BIN.length_m / 2 and abs(pose.y) <= BIN.width_m / 2
        assert 0.0 <= pose.z <= BIN.depth_m, (fault, spec, pose)


def test_an_image_that_does_not_downsample_exactly_is_rejected(controller):
    camera = OrthographicCamera(191, 128, 0.0015625, 0.4)
    depth = np.full((128, 191), 0.4, np.float32)
    color = np.zeros((128, 191, 3), np.uint8)
    with pytest.raises(ControllerError, match="cannot be downsampled by 2 exactly"):
        controller.infer(depth, color, camera, BIN)


def test_loading_needs_the_backend_file_and_never_unpickles(folders, tmp_path):
    with pytest.raises(ArtifactError, match=r"no model\.onnx"):
        GraspController.from_folder(folders["depth"], backend="onnx")
    with pytest.raises(ValueError, match="unknown backend 'tflite'"):
        GraspController.from_folder(folders["rgbd"], backend="tflite")
    folder = tmp_path / "poisoned"
    shutil.copytree(folders["rgbd"], folder)
    marker = tmp_path / "code_ran"
    poison_weights(folder, marker)
    rehash(folder)  # the manifest edited to match (else no backend loads it, see below)
    for backend in ("torch", "torch-bf16"):
        with pytest.raises(ArtifactError, match=r"weights\.pt is refused") as error:
            GraspController.from_folder(folder, backend=backend)
        assert "weights_only" not in str(error.value)
    onnx_only = GraspController.from_folder(folder, backend="onnx")
    assert (folder / ONNX_FILE).is_file() and onnx_only.backend_name == "onnx"
    assert not marker.exists()


@pytest.mark.parametrize("name", [WEIGHTS_FILE, ONNX_FILE])
def test_a_garbage_model_file_is_refused_by_every_backend(folders, tmp_path, name):
    folder = Path(shutil.copytree(folders["rgbd"], tmp_path / "model"))
    (folder / name).write_bytes(b"\x00garbage")
    for backend in set(BACKEND_CHOICES) - {"onnx-int8"}:  # int8: tests/pipeline/test_quantize.py
        with pytest.raises(ArtifactError, match=re.escape(f"{folder / name} is not the file")):
            GraspController.from_folder(folder, backend=backend)


def test_the_onnx_graph_and_the_weights_must_fit_the_manifest(folders, tmp_path):
    folder = Path(shutil.copytree(folders["rgbd"], tmp_path / "model"))

    def three_primitives(raw: dict) -> dict:  # the network has 4 outputs
        args = {**raw["network_args"], "num_primitives": 3}
        return {**raw, "network_args": args, "primitives": raw["primitives"][:3]}

    edit_manifest(folder, three_primitives)
    with pytest.raises(ArtifactError, match=r"model\.onnx: output .* the manifest's \? x 3 x"):
        GraspController.from_folder(folder, backend="onnx")
    with pytest.raises(ArtifactError, match=r"weights\.pt does not fit the manifest's 'grasp'"):
        GraspController.from_folder(folder, backend="torch")


@pytest.mark.skipif(not Path("/proc/cpuinfo").is_file(), reason="reads Linux CPU flags")
def test_native_bf16_follows_the_cpu_flags_not_onednn():
    """oneDNN reports bf16 on any AVX512 CPU; only AVX512-BF16 or AMX compute it natively."""
    flags = set()
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            flags |= set(line.split(":", 1)[1].split())
    assert native_bf16() == bool(flags & {"avx512_bf16", "amx_bf16", "amx_tile"})


def test_auto_backend_is_bf16_only_with_native_bf16_else_onnx_where_exported(folders):
    """Emulated bf16 is ~9x slower than fp32, so "auto" must not pick it without AVX512-BF16/AMX."""
    expected = {
        "rgbd": "torch-bf16" if native_bf16() else "onnx",
        "depth": "torch-bf16" if native_bf16() else "torch",  # no model.onnx there
    }
    for name, backend in expected.items():
        assert GraspController.from_folder(folders[name], backend="auto").backend_name == backend
    assert GraspController.from_folder(folders["rgbd"]).backend_name == expected["rgbd"]


def test_grasps_whose_open_jaws_reach_over_a_wall_are_never_valid(controller, inference):
    widths = [p.gripper_width_m for p in controller.manifest.primitives]
    a = inference.angles[:, None, None]
    for k, width in enumerate(widths):
        expected = inference.mask & jaws_inside_bin(inference.x, inference.y, a, width, BIN)
        np.testing.assert_array_equal(inference.valid[:, k], expected)
    # the widest opening loses more poses than the narrowest, and some centres stay valid
    lost = [int((inference.mask & ~inference.valid[:, k]).sum()) for k in range(len(widths))]
    assert 0 < lost[0] < lost[-1] and inference.valid[:, -1].any()


def test_jaws_inside_bin_checks_both_pads_along_the_closing_direction():
    bin_geometry = BinGeometry(0.20, 0.10, 0.09)
    # 0.086 opening along x at the centre: pads reach 0.043 + 0.010 = 0.053 m < 0.10 m
    assert jaws_inside_bin(np.array(0.0), np.array(0.0), np.array(0.0), 0.086, bin_geometry)
    # ... 0.05 m from the +x wall the outer pad edge (0.053 m) is beyond it
    assert not jaws_inside_bin(np.array(0.05), np.array(0.0), np.array(0.0), 0.086, bin_geometry)
    # turned by 90 degrees the pads lie along y: 0.053 > 0.05 half width
    assert not jaws_inside_bin(
        np.array(0.0), np.array(0.0), np.array(np.pi / 2), 0.086, bin_geometry
    )
    assert jaws_inside_bin(np.array(0.0), np.array(0.0), np.array(np.pi / 2), 0.05, bin_geometry)


def test_the_tilt_margin_passes_a_tilted_grasp_over_for_a_planar_one_nearly_as_good(
    folders, images, inference
):
    depth, _ = images
    hand = GripperModel()
    usable = usable_depth(depth, CELL_CAMERA)

    def controller(margin: float | None) -> GraspController:
        c = GraspController.from_folder(folders["rgbd"], backend="torch")
        c.collision_check, c.lateral, c.tilt_margin = hand, PlanarFirstAdapter(hand), margin
        return c

    plain, patient, strict = controller(None), controller(1.0), controller(0.0)
    planar_instead = 0
    for seed in range(12):
        chosen = [
            c.select(inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA)
            for c in (plain, patient)
        ]
        tilted = [bool(d.pose.b or d.pose.c) for d in chosen]
        # A margin of 1 takes the first planar grasp that clears, a tilted one only if none
        # does within the reselections.
        assert not tilted[1] or patient.last_reselections == MAX_RESELECTIONS
        assert not collides(usable, CELL_CAMERA, chosen[1].pose, chosen[1].gripper_width_m, hand)
        if not tilted[0]:
            assert chosen[1].pose == chosen[0].pose  # the same first planar grasp
        elif not tilted[1]:
            planar_instead += 1
    assert planar_instead >= 1, "some tilted grasp of the untrained network should wait"
    # Greedy, the choices' rewards only fall: a margin of 0 takes a tilted grasp as soon as
    # the next is estimated lower, as the plain controller takes it at once.
    greedy = [
        c.select(inference, "top:1", np.random.default_rng(0), depth, CELL_CAMERA)
        for c in (plain, strict)
    ]
    assert greedy[0].pose == greedy[1].pose


def test_the_tilt_search_tilts_a_colliding_grasp_clear_before_ruling_it_out(
    folders, images, inference
):
    depth, _ = images
    hand = GripperModel()
    checked = GraspController.from_folder(folders["rgbd"], backend="torch")
    checked.collision_check, checked.lateral = hand, LateralAdapter(hand)
    searching = GraspController.from_folder(folders["rgbd"], backend="torch")
    searching.collision_check, searching.lateral = hand, LateralAdapter(hand)
    searching.tilt_search = True
    usable = usable_depth(depth, CELL_CAMERA)
    tilted_clear = 0
    for seed in range(8):
        checked.select(inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA)
        chosen = searching.select(
            inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA
        )
        assert not collides(usable, CELL_CAMERA, chosen.pose, chosen.gripper_width_m, hand) or (
            searching.last_reselections == MAX_RESELECTIONS
        )
        assert searching.last_reselections <= checked.last_reselections
        if searching.last_reselections < checked.last_reselections:
            # Kept a grasp the plain check ruled out, turned to the least angles that clear
            # (the planar ones first: an adapted tilt may be what collided).
            tilted_clear += 1
            expected = clear_tilt(usable, CELL_CAMERA, chosen.pose, chosen.gripper_width_m, hand)
            assert (expected.b, expected.c) == (chosen.pose.b, chosen.pose.c)
            assert expected.z == pytest.approx(chosen.pose.z)
    assert tilted_clear >= 1, "some colliding grasp of the untrained network should tilt clear"
