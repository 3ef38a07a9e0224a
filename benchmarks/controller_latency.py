"""Controller latency end to end (thesis section 5.1.4, "Calculation Duration": 23.2 ms).

Renders one RGBD image of the default bin with 20 objects in the simulated cell (192 x 128 px
at 1.5625 mm, downsampled by the controller to the network's 3.125 mm), then times
``infer`` + ``select`` (Top(1)) per backend after a warm-up: median and p95 over ``--runs``,
and the median of every step. Also prints the largest difference of each backend's rewards
from fp32 PyTorch inside the bin, and the speed-up of the FCN over cropping every window and
running the network on each separately (fp32 PyTorch both; the per-window time is measured on
``--windows`` windows and extrapolated linearly to all outputs).

    MUJOCO_GL=egl python benchmarks/controller_latency.py [--model DIR] [--runs 50]
        [--tuples data/tuples/r3.parquet]

Without ``--model`` an untrained GraspFCN is exported to a temporary folder (timings do not
depend on the weights). With ``--tuples`` the model is re-exported with an int8 graph
calibrated on that file's logged scenes (:mod:`pipeline.quantize`) and the int8 controller's
decision agreement with fp32 is printed beside its timing. The default backend is timed once
more with the lateral adapter of 6-DoF grasping (section 5.2, Table 5.3), beside its planar
time, then as the checked controllers of ``evaluate_6dof`` (5.3.3's model-based check: planar,
6-DoF, 6-DoF with the tilt search, 6-DoF planar first; pass ``--model`` a 6-DoF model for realistic
reselections), and an untrained actor-critic (section 5.3, Table 5.6) on fp32 ONNX beside the
planar model's fp32 ONNX. The last line is ``median_ms=<value>`` of the default backend.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from pipeline.adaptive import GripperModel, LateralAdapter
from pipeline.artifacts import (
    INT8_ONNX_FILE,
    ONNX_FILE,
    ModelManifest,
    PrimitiveInfo,
    load_torch_model,
    save_artifact,
)
from pipeline.controller import GraspController, Inference
from pipeline.export import TEST_SCENES, export_model, export_onnx
from pipeline.geometry import (
    DEFAULT_BIN_INNER_M,
    GRASP_WIDTHS_M,
    NETWORK_PIXEL_SIZE_M,
    NUM_ROTATIONS,
    ROTATION_LIMIT_RAD,
    WINDOW_PX,
    BinGeometry,
    OrthographicCamera,
)
from pipeline.inference.backends import BACKENDS, DEFAULT_BACKEND, resolve_backend
from pipeline.networks import ACTOR_CRITIC_NETWORK, STRIDE, ActorCriticFCN, GraspFCN
from pipeline.planar_first import PlanarFirstAdapter
from pipeline.resample import resample_color, resample_depth
from pipeline.tasks.actor_critic.controller import ActorCriticController
from pipeline.windows import (
    CHANNELS_RGBD,
    HEIGHT_SCALE_M,
    crop_windows,
    network_input,
    rotated_canvases,
)

PER_WINDOW_BATCH = 512
"""Windows per network call when every window is cropped and run separately."""


def untrained_manifest() -> ModelManifest:
    """The manifest of an untrained planar grasp model of the default geometry."""
    return ModelManifest(
        network="grasp",
        network_args={"in_channels": len(CHANNELS_RGBD), "num_primitives": len(GRASP_WIDTHS_M)},
        input_channels=CHANNELS_RGBD,
        pixel_size_m=NETWORK_PIXEL_SIZE_M,
        height_scale_m=HEIGHT_SCALE_M,
        window_px=WINDOW_PX,
        stride=STRIDE,
        num_rotations=NUM_ROTATIONS,
        rotation_limit_rad=ROTATION_LIMIT_RAD,
        primitives=tuple(
            PrimitiveInfo(f"grasp_{i}", "grasp", w) for i, w in enumerate(GRASP_WIDTHS_M)
        ),
        bin_size_m=DEFAULT_BIN_INNER_M,
        training_data_hash="untrained",
        code_revision="benchmark",
    )


def untrained_model(folder: Path) -> Path:
    """A fresh GraspFCN written as a deployable folder (weights, ONNX, manifest)."""
    model = GraspFCN(len(CHANNELS_RGBD), len(GRASP_WIDTHS_M)).eval()
    save_artifact(folder, model, untrained_manifest(), onnx_writer=export_onnx)
    return folder


def untrained_actor_critic(folder: Path) -> Path:
    """A fresh ActorCriticFCN (section 5.3) written and exported as a deployable folder."""
    base = untrained_manifest()
    model = ActorCriticFCN(len(CHANNELS_RGBD), len(GRASP_WIDTHS_M)).eval()
    manifest = replace(
        base,
        network=ACTOR_CRITIC_NETWORK,
        network_args={**base.network_args, "num_hypotheses": model.num_hypotheses},
    )
    save_artifact(folder, model, manifest, onnx_writer=export_onnx)
    return folder


def calibrated(folder: Path, tuples: Path, test_scenes: int, out: Path) -> Path:
    """``folder`` re-exported to ``out`` with an int8 graph calibrated on ``tuples``."""
    start = time.perf_counter()
    metrics = export_model(folder, out, calibration=tuples, test_scenes=test_scenes).metrics
    print(
        f"int8 calibration ({time.perf_counter() - start:.0f} s): decisions agree with fp32 on "
        f"{metrics['int8_decision_agreement']:.1%} of {metrics['int8_test_scenes']} logged "
        f"scenes (needs 98 %), max |reward diff| {metrics['int8_max_reward_difference']:.3f}, "
        + ("kept" if metrics["int8_kept"] else "not kept")
    )
    return out


def cell_image(num_objects: int, seed: int) -> tuple[np.ndarray, np.ndarray, OrthographicCamera]:
    """Depth, colour and camera of the first bin of the simulated cell after a random drop."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim_collect.cell import Cell  # imported here: only this step needs MuJoCo and GL
    from sim_collect.config import CellConfig
    from sim_collect.objects import sample_objects

    config = CellConfig(num_objects=num_objects)
    rng = np.random.default_rng(seed)
    cell = Cell(config, sample_objects(config.object_set, num_objects, rng))
    cell.drop_objects(range(num_objects), "bin_a", rng)
    depth, color = cell.render("bin_a", color=True)
    camera = cell.camera
    cell.close()
    return depth, color, camera


def time_backend(
    controller: GraspController, images: tuple, bin_geometry: BinGeometry, runs: int
) -> tuple[np.ndarray, dict[str, float], Inference]:
    """End-to-end milliseconds of ``runs`` infer + select calls, step medians, one inference."""
    depth, color, camera = images
    controller.warm_up(camera, bin_geometry)
    rng = np.random.default_rng(0)
    totals, steps = [], {}
    for _ in range(runs):
        start = time.perf_counter()
        inference = controller.infer(depth, color, camera, bin_geometry)
        decision = controller.select(inference, "top:1", rng, depth, camera)
        totals.append((time.perf_counter() - start) * 1e3)
        for step, ms in decision.timings_ms.items():
            steps.setdefault(step, []).append(ms)
    return np.array(totals), {k: float(np.median(v)) for k, v in steps.items()}, inference


def fcn_speedup(folder: Path, inference: Inference, images: tuple, windows: int) -> dict:
    """fp32 PyTorch: the FCN on the 20 full canvases vs cropping and running every window."""
    model, _ = load_torch_model(folder)
    plan = inference.plan
    depth, color, _ = images
    size = (plan.camera.width_px, plan.camera.height_px)
    small = network_input(resample_depth(depth, size), resample_color(color, size), plan.camera)
    image = torch.from_numpy(small)[None]  # (1, C, H, W) as the controller builds it
    with torch.inference_mode():
        canvases = rotated_canvases(image[0], plan.camera, plan.angles, plan.side_px)
        model(canvases)
        fcn_runs = []
        for _ in range(3):
            start = time.perf_counter()
            model(canvases)
            fcn_runs.append((time.perf_counter() - start) * 1e3)
        fcn_ms = float(np.median(fcn_runs))
        outputs = plan.x.size
        rng = np.random.default_rng(0)
        picked = rng.choice(outputs, size=min(windows, outputs), replace=False)
        r = np.unravel_index(picked, plan.x.shape)[0]
        poses = np.stack([plan.x.ravel()[picked], plan.y.ravel()[picked], plan.angles[r]], axis=1)
        start = time.perf_counter()
        for k in range(0, len(poses), PER_WINDOW_BATCH):
            batch = poses[k : k + PER_WINDOW_BATCH]
            model(crop_windows(image.expand(len(batch), -1, -1, -1), plan.camera, batch))
        per_window_ms = (time.perf_counter() - start) * 1e3 / len(poses)
    return {
        "outputs": outputs,
        "measured_windows": len(poses),
        "fcn_ms": fcn_ms,
        "per_window_total_ms": per_window_ms * outputs,
        "per_window_in_mask_ms": per_window_ms * int(plan.mask.sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, help="model folder (default: an untrained one)")
    parser.add_argument("--runs", type=int, default=50, help="timed runs per backend")
    parser.add_argument("--windows", type=int, default=2048, help="windows run one by one")
    parser.add_argument("--objects", type=int, default=20, help="objects in the rendered bin")
    parser.add_argument(
        "--backends", nargs="+", default=list(BACKENDS), help=f"of {', '.join(BACKENDS)}"
    )
    parser.add_argument("--tuples", type=Path, help="logged scenes to calibrate an int8 graph")
    parser.add_argument(
        "--test-scenes", type=int, default=TEST_SCENES, help="logged scenes checking int8"
    )
    args = parser.parse_args()
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    images = cell_image(args.objects, seed=0)
    bin_geometry = BinGeometry()
    print(
        f"image {images[2].width_px} x {images[2].height_px} px at "
        f"{images[2].pixel_size_m * 1e3:.4g} mm, {torch.get_num_threads()} threads"
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.model or untrained_model(Path(tmp) / "model")
        if args.tuples is not None:
            folder = calibrated(folder, args.tuples, args.test_scenes, Path(tmp) / "int8")
        default = resolve_backend(DEFAULT_BACKEND, folder)
        backends = sorted(set(args.backends) | {"torch", default}, key=list(BACKENDS).index)
        for name, file in (("onnx", ONNX_FILE), ("onnx-int8", INT8_ONNX_FILE)):
            if name in backends and not (folder / file).is_file():
                print(f"{folder} has no {file}: skipping the {name} backend")
                backends.remove(name)
        results = {}
        for name in backends:
            controller = GraspController.from_folder(folder, backend=name)
            results[name] = time_backend(controller, images, bin_geometry, args.runs)
        reference = results["torch"][2]
        valid = np.broadcast_to(reference.mask[:, None], reference.rewards.shape)
        print(
            f"outputs {reference.rewards.shape} (R, P, H', W'), {int(reference.mask.sum())} "
            "poses in the bin"
        )
        fp32_median = float(np.median(results[backends[0]][0]))
        for name, (totals, steps, inference) in results.items():
            diff = float(np.max(np.abs(inference.rewards - reference.rewards)[valid]))
            step_text = " ".join(f"{k}={v:.2f}" for k, v in steps.items() if k != "total")
            print(
                f"{name:<11} median {np.median(totals):6.1f} ms  p95 "
                f"{np.percentile(totals, 95):6.1f} ms  x{np.median(totals) / fp32_median:.2f} "
                f"of {backends[0]}  max|diff| vs fp32 {diff:.1e}  [{step_text}]"
            )
        # 6-DoF grasping (section 5.2): the same decisions completed by the lateral adapter.
        planar_totals, _, _ = results[default]
        controller = GraspController.from_folder(folder, backend=default)
        controller.lateral = LateralAdapter()
        lateral_totals, lateral_steps, _ = time_backend(controller, images, bin_geometry, args.runs)
        print(
            f"6-DoF ({default} + lateral adapter) median {np.median(lateral_totals):6.1f} ms, "
            f"x{np.median(lateral_totals) / np.median(planar_totals):.2f} of planar "
            f"{np.median(planar_totals):.1f} ms; lateral step {lateral_steps['lateral']:.2f} ms "
            "(thesis Table 5.3: 48.3 against 42.6 ms, 6 ms for the adaptation)"
        )
        # The checked controllers of evaluate_6dof (5.3.3's model-based check on every grasp):
        # planar, 6-DoF (the adapted grasp checked), with the tilt search, and planar first
        # (pipeline.planar_first, the completion of the 6-DoF chain).
        checked = {}
        for name, completion, tilt in (
            ("planar + check", None, False),
            ("6-DoF + check", LateralAdapter, False),
            ("6-DoF + check + tilt search", LateralAdapter, True),
            ("6-DoF planar first + check", PlanarFirstAdapter, False),
        ):
            controller = GraspController.from_folder(folder, backend=default)
            controller.collision_check = GripperModel()
            controller.lateral = completion() if completion is not None else None
            controller.tilt_search = tilt
            checked[name] = time_backend(controller, images, bin_geometry, args.runs)
        base = float(np.median(checked["planar + check"][0]))
        for name, (totals, steps, _) in checked.items():
            print(
                f"{name:<28} median {np.median(totals):6.1f} ms, x{np.median(totals) / base:.2f} "
                f"of planar + check; check {steps.get('collision_check', 0.0):.2f} ms, lateral "
                f"{steps.get('lateral', 0.0):.2f} ms (issue 19: 6-DoF <= 2x planar)"
            )
        # 6-DoF grasping (section 5.3): an untrained actor-critic on the same image, fp32 ONNX
        # both (the actor-critic has no int8 graph), beside the planar model's fp32 ONNX.
        actor_critic = untrained_actor_critic(Path(tmp) / "actor_critic")
        ac_totals, ac_steps, _ = time_backend(
            ActorCriticController.from_folder(actor_critic, backend="onnx"),
            images,
            bin_geometry,
            args.runs,
        )
        onnx_totals = results["onnx"][0] if "onnx" in results else None
        baseline = (
            f"x{np.median(ac_totals) / np.median(onnx_totals):.2f} of planar onnx "
            f"{np.median(onnx_totals):.1f} ms"
            if onnx_totals is not None
            else "(no planar onnx run)"
        )
        print(
            f"6-DoF actor-critic (onnx, N_a = 3) median {np.median(ac_totals):6.1f} ms, {baseline};"
            f" network {ac_steps['network']:.1f} ms (thesis Table 5.6: 66.7 against 47.3 ms)"
        )
        speed = fcn_speedup(folder, reference, images, args.windows)
    print(
        f"FCN on 20 full canvases (fp32 torch): {speed['fcn_ms']:.0f} ms for "
        f"{speed['outputs']} outputs; cropping each window: "
        f"{speed['per_window_total_ms'] / 1e3:.2f} s (measured on "
        f"{speed['measured_windows']} windows, extrapolated) -> "
        f"{speed['per_window_total_ms'] / speed['fcn_ms']:.0f}x"
    )
    default_median = float(np.median(results[default][0]))
    print(
        f"windows inside the bin only: {speed['per_window_in_mask_ms'] / 1e3:.2f} s vs "
        f"{DEFAULT_BACKEND} ({default}) controller {default_median:.1f} ms -> "
        f"{speed['per_window_in_mask_ms'] / default_median:.0f}x"
    )
    print(f"median_ms={default_median:.2f}")


if __name__ == "__main__":
    main()
