"""Pick-and-place training (sections 6.4, 6.5, 6.7.1): the window pairs, a tiny run, confident
learning, the three-graph export and the fully convolutional equivalence of Fig. 6.7.

The tiny dataset: six episodes of three pick-and-places and one failed grasp each. A grasp
row sees one box in the grasp bin and grasps it (or misses beside it); its place row sees the
place bin with the boxes placed so far, and after it the box at the place pose. Hindsight
samples are made by hand (the label stage is tested on its own): hindsight and further
hindsight (1), reversed, identical, jiggled, goal and other hindsight (0).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch
import yaml

from pipeline.artifacts import (
    GRASP_ONNX_FILE,
    MANIFEST_FILE,
    MERGE_ONNX_FILE,
    PLACE_ONNX_FILE,
    WEIGHTS_FILE,
    ArtifactError,
    load_manifest,
)
from pipeline.export import (
    DIFFERENCE_NAME,
    PLACE_PARITY_TOLERANCE,
    REWARD_EMBEDDING_NAME,
    load_place_model,
)
from pipeline.geometry import GRASP_WIDTHS_M, NETWORK_PIXEL_SIZE_M, OrthographicCamera
from pipeline.networks import PickPlaceNet
from pipeline.schema import decode_depth_png, encode_depth_png, write_tuples
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp
from pipeline.tasks.place.samples import (
    HINDSIGHT_COLUMNS,
    PlaceSamples,
    load_place_samples,
    mirror_windows,
    place_window_poses,
    read_hindsight_labels,
    step_windows,
)
from pipeline.tasks.place.training import TrainPlaceConfig, rank_fraction, rank_pairs, train_place
from pipeline.training.dataset import ActionWindows
from pipeline.windows import crop_windows, network_input
from stages import export_place as export_stage
from stages import train_place as stage
from tests.models import write_model_folder
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

CAMERA = OrthographicCamera(
    width_px=64, height_px=64, pixel_size_m=NETWORK_PIXEL_SIZE_M, height_m=0.35
)
BOX_M = (0.02, 0.04, 0.03)
EPISODES = 6
PLACES_PER_EPISODE = 3
JIGGLE = (0.005, -0.004, 0.1)
TINY = TrainPlaceConfig(
    epochs=2,
    batch_size=16,
    confident_learning_epoch=1,
    confident_threshold=0.0,
    validation_fraction=0.3,
    seed=1,
    num_threads=1,
    bin_size_m=(0.18, 0.18, 0.08),
)
"""Seed 1 and fraction 0.3 hold out episodes 3 and 4 of 0-5; threshold 0 removes every
training goal sample after epoch 1; the bin fits the 0.2 m images (the offline place error
runs the controller on them)."""


def _with_box(depth: np.ndarray, x: float, y: float, a: float) -> np.ndarray:
    """``depth`` with a box centred at (x, y), its short side along angle ``a``."""
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    px, py = CAMERA.pixel_to_xy(u, v)
    along = (px - x) * math.cos(a) + (py - y) * math.sin(a)
    across = -(px - x) * math.sin(a) + (py - y) * math.cos(a)
    inside = (np.abs(along) <= BOX_M[0] / 2) & (np.abs(across) <= BOX_M[1] / 2)
    return np.where(inside, CAMERA.height_m - BOX_M[2], depth).astype(np.float32)


def _tuples() -> pa.Table:
    rng = np.random.default_rng(0)
    floor = np.full((CAMERA.height_px, CAMERA.width_px), CAMERA.height_m, np.float32)
    image = {"image_width": 64, "image_height": 64, "camera_height_m": CAMERA.height_m}
    rows: list[dict] = []
    for episode in range(EPISODES):
        place_scene = floor
        for step in range(PLACES_PER_EPISODE + 1):
            bx, by = rng.uniform(-0.03, 0.03, size=2)
            theta = rng.uniform(-1.4, 1.4)
            grasp_scene = encode_depth_png(_with_box(floor, bx, by, theta))
            primitive = int(rng.integers(1, len(GRASP_WIDTHS_M)))
            success = step < PLACES_PER_EPISODE  # the last grasp misses beside the box
            grasp_index = len(rows)
            rows.append(
                tuple_row(
                    grasp_index,
                    episode_index=episode,
                    primitive_index=primitive,
                    pose_x=bx if success else bx + 0.05,
                    pose_y=by,
                    pose_a=theta,
                    grasp_success=success,
                    depth_before=grasp_scene,
                    depth_after=grasp_scene,
                    **image,
                )
            )
            if not success:
                continue
            x, y = rng.uniform(-0.04, 0.04, size=2)
            a = rng.uniform(-1.4, 1.4)
            after = _with_box(place_scene, x, y, a)
            goal = _with_box(place_scene, x + 0.003, y, a + 0.05)
            rows.append(
                tuple_row(
                    len(rows),
                    episode_index=episode,
                    scene="bin_b",
                    primitive="place",
                    primitive_index=0,
                    gripper_width_m=GRASP_WIDTHS_M[primitive],
                    pose_x=x,
                    pose_y=y,
                    pose_a=a,
                    grasp_index=grasp_index,
                    depth_before=encode_depth_png(place_scene),
                    depth_after=encode_depth_png(after),
                    goal_depth=encode_depth_png(goal),
                    **image,
                )
            )
            place_scene = after
    return tuple_table(rows)


def _sample(kind: str, label: float, grasp: int, place: int, before, after, jiggle=(0, 0, 0)):
    return {
        "kind": kind,
        "label": label,
        "grasp_index": grasp,
        "place_index": place,
        "before_index": before[0],
        "before_column": before[1],
        "after_index": after[0],
        "after_column": after[1],
        "jiggle_x_m": float(jiggle[0]),
        "jiggle_y_m": float(jiggle[1]),
        "jiggle_a_rad": float(jiggle[2]),
    }


def _hindsight_labels(tuples: pa.Table) -> pa.Table:
    """Hand-made samples of every kind for each place row of ``tuples``."""
    places = [r for r in tuples.to_pylist() if r["primitive"] == "place"]
    samples = []
    for n, p in enumerate(places):
        i, g = p["index"], p["grasp_index"]
        same = [q for q in places if q["episode_index"] == p["episode_index"]]
        later = [q for q in same if q["index"] > i]
        other = same[(same.index(p) + 1) % len(same)]
        before, after = (i, "depth_before"), (i, "depth_after")
        identical = before if n % 2 == 0 else after
        kinds = [
            _sample("hindsight", 1.0, g, i, before, after),
            _sample("foresight_reversed", 0.0, g, i, after, before),
            _sample("foresight_identical", 0.0, g, i, identical, identical),
            _sample("augmented_hindsight", 0.0, g, i, before, after, JIGGLE),
            _sample("goal", 0.0, g, i, before, (i, "goal_depth")),
            _sample(
                "other_hindsight",
                0.0,
                g,
                other["index"],
                (other["index"], "depth_before"),
                (other["index"], "depth_after"),
            ),
        ]
        kinds += [
            _sample("further_hindsight", 1.0, g, i, before, (q["index"], "depth_after"))
            for q in later
        ]
        for s in kinds:
            s["episode_index"] = p["episode_index"]
        samples += kinds
    for k, s in enumerate(samples):
        s["sample_index"] = k
    return pa.Table.from_pylist(samples, schema=pa.schema(list(HINDSIGHT_COLUMNS.items())))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("place_data")
    paths = {
        "tuples": folder / "tuples.parquet",
        "grasp_labels": folder / "grasp.parquet",
        "labels": folder / "hindsight.parquet",
    }
    tuples = _tuples()
    write_tuples(tuples, paths["tuples"])
    label_grasp(paths["tuples"], paths["grasp_labels"], GraspLabelConfig())
    pq.write_table(_hindsight_labels(tuples), paths["labels"])
    return paths


def _train(dataset: dict[str, Path], out: Path, config: TrainPlaceConfig = TINY) -> dict:
    return train_place(dataset["tuples"], dataset["grasp_labels"], dataset["labels"], out, config)


PARAMS = """train_place:
  epochs: 2
  batch_size: 16
  learning_rate: 2e-4
  confident_learning_epoch: 1
  confident_threshold: 0.0
  validation_fraction: 0.3
  seed: 1
  num_threads: 1
  bin_size_m: [0.18, 0.18, 0.08]
"""
"""``TINY`` as a params section (PyYAML reads 2e-4 as a string)."""


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory) -> tuple[Path, dict]:
    """The tiny run through the stage's command line: the model folder and its metrics."""
    root = tmp_path_factory.mktemp("place_model")
    (root / "params.yaml").write_text(PARAMS)
    assert TrainPlaceConfig.from_dict(yaml.safe_load(PARAMS)["train_place"]) == TINY
    stage.main(
        [
            "--params",
            str(root / "params.yaml"),
            "--tuples",
            str(dataset["tuples"]),
            "--grasp-labels",
            str(dataset["grasp_labels"]),
            "--labels",
            str(dataset["labels"]),
            "--out",
            str(root / "place"),
        ]
    )
    return root / "place", json.loads((root / "place" / "metrics.json").read_text())


@pytest.fixture(scope="module")
def exported(trained, tmp_path_factory) -> Path:
    """The tiny run's export through the stage's command line."""
    out = tmp_path_factory.mktemp("place_export") / "models" / "place"
    export_stage.main(["--model", str(trained[0]), "--out", str(out)])
    return out


def test_place_window_poses_compose_the_jiggle_in_the_window_frame() -> None:
    place = np.array([[0.01, -0.02, 0.0], [0.0, 0.0, math.pi / 2]])
    jiggle = np.array([[0.003, 0.001, 0.2], [0.003, 0.001, -0.1]])
    poses = place_window_poses(place, jiggle)
    np.testing.assert_allclose(poses[0], [0.013, -0.019, 0.2])
    np.testing.assert_allclose(poses[1], [-0.001, 0.003, math.pi / 2 - 0.1], atol=1e-12)


def test_samples_crop_the_grasp_and_the_jiggled_place_pair_once(dataset) -> None:
    tuples = pq.read_table(dataset["tuples"])
    labels = read_hindsight_labels(dataset["labels"])
    samples = load_place_samples(dataset["tuples"], labels, "depth")
    assert len(samples) == labels.num_rows and samples.crops.shape[1:] == (1, 32, 32)
    assert len(samples.crops) < 3 * len(samples)  # shared windows are cropped once
    rows = {r["index"]: r for r in tuples.to_pylist()}

    def window(index: int, column: str, pose: np.ndarray) -> torch.Tensor:
        image = network_input(decode_depth_png(rows[index][column]), None, CAMERA)
        return crop_windows(torch.from_numpy(image)[None], CAMERA, pose[None])[0]

    kinds = labels.column("kind").to_pylist()
    s = kinds.index("augmented_hindsight")
    sample = labels.slice(s, 1).to_pylist()[0]
    place = rows[sample["place_index"]]
    pose = place_window_poses(
        np.array([[place["pose_x"], place["pose_y"], place["pose_a"]]]), np.array([JIGGLE])
    )[0]
    pair = samples.place_windows(np.array([s]))[0]
    torch.testing.assert_close(pair[:1], window(place["index"], "depth_before", pose))
    torch.testing.assert_close(pair[1:], window(place["index"], "depth_after", pose))
    grasp = rows[sample["grasp_index"]]
    grasp_pose = np.array([grasp["pose_x"], grasp["pose_y"], grasp["pose_a"]])
    torch.testing.assert_close(
        samples.grasp_windows(np.array([s]))[0], window(grasp["index"], "depth_before", grasp_pose)
    )
    assert pair[1, 16, 16] == pytest.approx(BOX_M[2] / 0.1, abs=0.01)  # the placed box


def _mirrors(window: torch.Tensor) -> list[torch.Tensor]:
    """The four mirror images of (..., H, W): none, x (last axis), y (rows), both."""
    return [window, window.flip(-1), window.flip(-2), window.flip(-2, -1)]


def test_mirror_windows_reflect_about_the_window_axes() -> None:
    window = torch.zeros(4, 1, 32, 32)
    window[:, 0, 3, 5] = 1.0  # row 3 (y), column 5 (x)
    flip_x, flip_y = np.array([0, 1, 0, 1], bool), np.array([0, 0, 1, 1], bool)
    out = mirror_windows(window, flip_x, flip_y)
    peaks = [divmod(int(o.argmax()), 32) for o in out[:, 0]]
    assert peaks == [(3, 5), (3, 26), (28, 5), (28, 26)]


def test_step_windows_mirror_a_sample_s_three_windows_alike() -> None:
    """Three different asymmetric windows (each an L at its own place) in every sample: the
    mirror that maps the grasp window maps both place windows, drawn per sample."""
    crops = torch.zeros(3, 1, 32, 32)
    for k, (row, col) in enumerate([(2, 4), (20, 9), (7, 25)]):
        crops[k, 0, row : row + 5, col] = 1.0
        crops[k, 0, row, col : col + 3] = 2.0
    n = 64
    samples = PlaceSamples(
        crops=crops,
        grasp_row=np.zeros(n, np.int64),
        before_row=np.ones(n, np.int64),
        after_row=np.full(n, 2, np.int64),
        label=torch.zeros(n),
        kind=np.full(n, "hindsight"),
        episode_index=np.zeros(n, np.int64),
        grasp_index=np.zeros(n, np.int64),
        place_index=np.zeros(n, np.int64),
        row_episodes=np.zeros((n, 4), np.int64),
        pixel_size_m=NETWORK_PIXEL_SIZE_M,
        data_hash="",
    )
    grasps = ActionWindows(
        windows=crops[np.zeros(n, np.int64)],
        primitive_index=torch.zeros(n, dtype=torch.int64),
        reward=torch.zeros(n),
        episode_index=np.zeros(n, np.int64),
        margin_px=0,
        pixel_size_m=NETWORK_PIXEL_SIZE_M,
        data_hash="",
    )
    rows, g_rows = np.arange(n), torch.arange(n)
    plain = step_windows(grasps, g_rows, samples, rows, None)
    pair = torch.cat([crops[[1] * n], crops[[2] * n]], 1)
    for out, expected in zip(plain, (crops[[0] * n], crops[[0] * n], pair), strict=True):
        assert torch.equal(out, expected)  # augment off: as cropped

    label_windows, grasp_windows, place_windows = step_windows(
        grasps, g_rows, samples, rows, np.random.default_rng(0)
    )
    images = [_mirrors(crops[k, 0]) for k in range(3)]
    assert len({tuple(m.flatten().tolist()) for m in images[0]}) == 4  # all four differ

    def which(window: torch.Tensor, k: int) -> int:
        (m,) = [i for i, image in enumerate(images[k]) if torch.equal(window, image)]
        return m

    drawn = [which(w[0], 0) for w in grasp_windows]
    assert [which(p[0], 1) for p in place_windows] == drawn
    assert [which(p[1], 2) for p in place_windows] == drawn
    assert set(drawn) == {0, 1, 2, 3}
    label_drawn = [which(w[0], 0) for w in label_windows]
    assert set(label_drawn) == {0, 1, 2, 3} and label_drawn != drawn  # drawn on their own


def test_rank_fraction_compares_hindsight_with_noise_of_the_same_key() -> None:
    h, a = "hindsight", "augmented_hindsight"
    kind = np.array([h, a, a, h, "goal", a, h, a])
    key = np.array([1, 1, 1, 2, 2, 2, 3, 4])
    logits = np.array([2.0, 1.0, 3.0, 0.5, 9.0, 0.5, 7.0, -5.0])
    # place 1: 2 > 1, 2 < 3; place 2: a tie (the goal is another kind); 3 and 4: no pairs
    assert rank_pairs(logits, kind, key, "augmented_hindsight") == (1.5, 3)
    assert rank_fraction(logits, kind, key, "augmented_hindsight") == pytest.approx(1.5 / 3)
    assert rank_fraction(logits, kind, key, "goal") == 0.0
    assert np.isnan(rank_fraction(logits, kind, key, "other_hindsight"))


def test_tiny_run_writes_the_model_folder_and_removes_confident_goals(dataset, trained) -> None:
    out, summary = trained
    assert {p.name for p in out.iterdir()} == {
        WEIGHTS_FILE,
        MANIFEST_FILE,
        "metrics.json",
        "curves.csv",
        "curves.png",
    }
    model, manifest = load_place_model(out)
    assert isinstance(model, PickPlaceNet)
    assert manifest.network == "pick_and_place"
    assert manifest.network_args == {
        "image_channels": 1,
        "num_grasp_primitives": 4,
        "embedding_dim": 48,
    }
    assert manifest.input_channels == ("height",)
    assert [p.gripper_width_m for p in manifest.primitives] == list(GRASP_WIDTHS_M)
    assert {p.kind for p in manifest.primitives} == {"grasp"}
    assert manifest.window_px == 32 and manifest.stride == 2 and manifest.num_rotations == 20
    assert manifest.pixel_size_m == NETWORK_PIXEL_SIZE_M
    assert manifest.training["confident_threshold"] == 0.0
    assert json.loads((out / "metrics.json").read_text())["model_id"] == manifest.model_id

    labels = pq.read_table(dataset["labels"])
    assert summary["num_train_samples"] + summary["num_val_samples"] == labels.num_rows
    assert summary["num_cross_split_samples"] == 0  # the other places are of one episode
    assert summary["num_samples_goal"] == EPISODES * PLACES_PER_EPISODE
    assert summary["num_train_grasps"] + summary["num_val_grasps"] == 24
    train_goals = 4 * PLACES_PER_EPISODE  # episodes 0, 1, 2, 5
    assert summary["confident_removed"] == train_goals
    with (out / "curves.csv").open() as f:
        curves = list(csv.DictReader(f))
    assert [int(r["train_goal_samples"]) for r in curves] == [train_goals, 0]
    for key in ("val_rp_accuracy", "val_rp1_accuracy", "val_grasp_accuracy"):
        assert 0.0 <= summary[key] <= 1.0
    for kind in set(labels.column("kind").to_pylist()):
        assert 0.0 <= summary[f"val_rp_accuracy_{kind}"] <= 1.0
        assert summary[f"val_rp_bce_{kind}"] > 0.0
    assert summary["val_place_bce"] == pytest.approx(
        summary["val_rp1_bce"] + 2 * summary["val_rp_bce"]
    )
    for name in ("augmented", "other", "goal"):
        assert all(0.0 <= float(r[f"val_rp_rank_{name}"]) <= 1.0 for r in curves)
    pairs = [summary[f"num_rank_pairs_{n}"] for n in ("augmented", "other")]
    assert pairs == [2 * 3, 2 * 3]  # 2 validation episodes of 3 places, 1 jiggle and 1 other
    assert summary["val_rp_rank"] == pytest.approx(
        (summary["val_rp_rank_augmented"] + summary["val_rp_rank_other"]) / 2  # as many pairs
    )
    best = max(curves, key=lambda r: float(r["val_rp_rank"]))  # the default monitor
    assert summary["val_rp_rank"] == pytest.approx(float(best["val_rp_rank"]))
    assert summary["train_positive_weight"] == 1.0
    assert summary["best_epoch"] in (1, 2) and summary["epochs_run"] == 2
    assert not list(out.parent.glob(".*"))


def test_a_threshold_of_one_keeps_every_goal(dataset, tmp_path) -> None:
    """Also the other branches: no augmentation, L2, positives weighted by the class ratio
    (per training episode 6 positives and 15 negatives), the BCE monitored; and two
    other-hindsight samples whose pair crosses the split (episode 0 trains, 3 validates),
    which are dropped."""
    tuples = pq.read_table(dataset["tuples"]).to_pylist()
    place_of = {r["episode_index"]: r["index"] for r in tuples if r["primitive"] == "place"}
    samples = pq.read_table(dataset["labels"]).to_pylist()
    for anchor, other in ((0, 3), (3, 0)):
        (s,) = [s for s in samples if s["kind"] == "other_hindsight"][anchor * 3 : anchor * 3 + 1]
        assert s["episode_index"] == anchor
        s["place_index"] = s["before_index"] = s["after_index"] = place_of[other]
    schema = pa.schema(list(HINDSIGHT_COLUMNS.items()))
    pq.write_table(pa.Table.from_pylist(samples, schema=schema), tmp_path / "labels.parquet")
    config = replace(
        TINY,
        epochs=1,
        confident_threshold=1.0,
        augment=False,
        weight_decay=0.01,
        positive_weight=None,
        monitor="val_place_bce",
    )
    summary = _train({**dataset, "labels": tmp_path / "labels.parquet"}, tmp_path / "m", config)
    assert summary["confident_removed"] == 0
    assert summary["train_positive_weight"] == pytest.approx(15 / 6 - 1 / 24)  # 4 episodes
    assert summary["num_cross_split_samples"] == 2
    assert summary["num_train_samples"] + summary["num_val_samples"] == len(samples) - 2


def test_export_writes_three_graphs_that_match_torch(trained, exported) -> None:
    assert {p.name for p in exported.iterdir()} == {
        WEIGHTS_FILE,
        MANIFEST_FILE,
        GRASP_ONNX_FILE,
        PLACE_ONNX_FILE,
        MERGE_ONNX_FILE,
    }
    model, manifest = load_place_model(exported)
    assert manifest.model_id == load_manifest(trained[0]).model_id
    assert set(manifest.file_sha256) == {p.name for p in exported.iterdir()} - {MANIFEST_FILE}
    assert set(manifest.metrics["onnx_parity"]) == {"grasp", "place", "merge"}
    assert manifest.metrics["onnx_parity_max_abs_diff"] <= PLACE_PARITY_TOLERANCE
    generator = torch.Generator().manual_seed(3)
    for name, net, shape in (
        (GRASP_ONNX_FILE, model.grasp, (3, 1, 32, 32)),
        (GRASP_ONNX_FILE, model.grasp, (1, 1, 70, 94)),
        (PLACE_ONNX_FILE, model.place, (2, 2, 48, 36)),
    ):
        session = ort.InferenceSession(str(exported / name), providers=["CPUExecutionProvider"])
        assert session.get_outputs()[0].name == REWARD_EMBEDDING_NAME
        image = torch.rand(*shape, generator=generator)
        with torch.no_grad():
            expected = net(image).numpy()
        (out,) = session.run(None, {"image": image.numpy()})
        assert out.shape == expected.shape
        assert out.shape[1] == net.num_rewards + 48
        np.testing.assert_allclose(out, expected, atol=1e-4, rtol=0)
    session = ort.InferenceSession(
        str(exported / MERGE_ONNX_FILE), providers=["CPUExecutionProvider"]
    )
    for n in (1, 13):
        difference = torch.randn(n, 48, generator=generator)
        with torch.no_grad():
            expected = model.merge(difference).numpy()
        (out,) = session.run(None, {DIFFERENCE_NAME: difference.numpy()})
        assert out.shape == (n,)
        np.testing.assert_allclose(out, expected, atol=1e-4, rtol=0)


def test_fully_convolutional_outputs_merge_like_the_training_windows(exported) -> None:
    """Fig. 6.7: the FCN outputs at an output pixel are those of the window there, so the
    merge of (grasp pixel, place pixel) is r_p of the training path on those windows."""
    model, _ = load_place_model(exported)
    generator = torch.Generator().manual_seed(4)
    grasp_image = torch.rand(1, 1, 34, 34, generator=generator)
    place_image = torch.rand(1, 2, 34, 34, generator=generator)
    grasp_session = ort.InferenceSession(
        str(exported / GRASP_ONNX_FILE), providers=["CPUExecutionProvider"]
    )
    merge_session = ort.InferenceSession(
        str(exported / MERGE_ONNX_FILE), providers=["CPUExecutionProvider"]
    )
    with torch.no_grad():
        g, p = model.grasp(grasp_image), model.place(place_image)  # (1, 52, 2, 2), (1, 49, 2, 2)
        assert g.shape == (1, 52, 2, 2) and p.shape == (1, 49, 2, 2)
        (g_onnx,) = grasp_session.run(None, {"image": grasp_image.numpy()})
        np.testing.assert_allclose(g_onnx, g.numpy(), atol=1e-4, rtol=0)
        for (i, j), (k, m) in (((0, 0), (1, 1)), ((1, 0), (0, 1)), ((1, 1), (1, 0))):
            gw = grasp_image[..., 2 * i : 2 * i + 32, 2 * j : 2 * j + 32]
            pw = place_image[..., 2 * k : 2 * k + 32, 2 * m : 2 * m + 32]
            torch.testing.assert_close(model.grasp(gw)[..., 0, 0], g[..., i, j], atol=1e-5, rtol=0)
            grasp_logits, rp1, rp = model(gw, pw)
            torch.testing.assert_close(grasp_logits[0], g[0, :4, i, j], atol=1e-5, rtol=0)
            torch.testing.assert_close(rp1[0], p[0, 0, k, m], atol=1e-5, rtol=0)
            difference = g[:, 4:, i, j] - p[:, 1:, k, m]  # (1, 48)
            torch.testing.assert_close(model.merge(difference), rp, atol=1e-5, rtol=0)
            (merged,) = merge_session.run(None, {DIFFERENCE_NAME: difference.numpy()})
            np.testing.assert_allclose(merged, rp.numpy(), atol=1e-4, rtol=0)


def test_bad_configs_and_labels_raise(dataset, tmp_path) -> None:
    for bad in (
        {"channels": "rgb"},
        {"confident_threshold": 1.5},
        {"batch_size": 1},
        {"confident_learning_epoch": 0},
        {"validation_fraction": 1.0},
        {"bin_size_m": (0.2, 0.1)},
        {"augment": "yes"},
        {"weight_decay": -1e-4},
        {"positive_weight": 0.0},
        {"monitor": "val_rp_accuracy"},
    ):
        with pytest.raises(ValueError, match="train_place"):
            TrainPlaceConfig(**bad)
    with pytest.raises(ValueError, match="unknown keys in params 'train_place'"):
        TrainPlaceConfig.from_dict({"epoch": 3})
    config = TrainPlaceConfig.from_dict({"learning_rate": "2e-4", "confident_learning_epoch": None})
    assert config.learning_rate == 2e-4 and config.confident_learning_epoch is None
    config = TrainPlaceConfig.from_dict(
        {
            "weight_decay": "1e-4",
            "positive_weight": "2",
            "augment": False,
            "monitor": "val_place_bce",
        }
    )
    assert (config.weight_decay, config.positive_weight) == (1e-4, 2.0) and not config.augment
    assert TrainPlaceConfig.from_dict({"positive_weight": None}).positive_weight is None

    labels = pq.read_table(dataset["labels"])
    pq.write_table(labels.drop_columns(["jiggle_a_rad"]), tmp_path / "no_jiggle.parquet")
    with pytest.raises(ValueError, match="no columns jiggle_a_rad"):
        read_hindsight_labels(tmp_path / "no_jiggle.parquet")
    grasp_row = labels.column("grasp_index")[0].as_py()
    wrong = labels.set_column(
        labels.schema.get_field_index("place_index"),
        "place_index",
        pa.array([grasp_row] * labels.num_rows, pa.int64()),
    )
    with pytest.raises(ValueError, match=f"place_index {grasp_row} is a 'grasp_"):
        load_place_samples(dataset["tuples"], wrong, "depth")
    with pytest.raises(ValueError, match="no color_before"):
        load_place_samples(dataset["tuples"], labels, "rgbd")
    kinds = pa.array(labels.column("kind").to_pylist())
    unpaired = labels.filter(pc.is_in(kinds, pa.array(["hindsight", "goal"])))
    pq.write_table(unpaired, tmp_path / "unpaired.parquet")
    paths = {**dataset, "labels": tmp_path / "unpaired.parquet"}
    with pytest.raises(ValueError, match=r"monitor 'val_rp_rank_other'.*no hindsight sample"):
        _train(paths, tmp_path / "x", replace(TINY, monitor="val_rp_rank_other"))
    write_model_folder(tmp_path / "grasp")
    with pytest.raises(ArtifactError, match="not a pick-and-place model"):
        load_place_model(tmp_path / "grasp")


def test_stage_errors(dataset, tmp_path, capsys) -> None:
    (tmp_path / "params.yaml").write_text(PARAMS)
    args = ["--params", str(tmp_path / "params.yaml"), "--tuples", str(dataset["tuples"])]
    args += ["--grasp-labels", str(dataset["grasp_labels"]), "--out", str(tmp_path / "x")]
    with pytest.raises(SystemExit):
        stage.main([*args, "--labels", str(dataset["grasp_labels"])])
    assert "not a hindsight label file" in capsys.readouterr().err
    (tmp_path / "params.yaml").write_text("train_place:\n  epochs: 0\n")
    with pytest.raises(SystemExit):
        stage.main([*args, "--labels", str(dataset["labels"])])
    assert "train_place epochs must be positive" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit):
        export_stage.main(["--model", str(tmp_path / "none"), "--out", str(tmp_path / "m")])
    assert "no model folder" in capsys.readouterr().err
