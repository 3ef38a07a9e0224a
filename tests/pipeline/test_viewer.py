"""The dataset viewer's queries, pictures and HTTP endpoints on a real converted dataset (the
page itself in a real browser: ``test_viewer_browser.py``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pytest
import requests

from pipeline.artifacts import ArtifactError
from pipeline.exclusions import ExclusionError, read_exclusions
from pipeline.geometry import OrthographicCamera
from pipeline.inference.plan import heatmap_grid_xy
from pipeline.object_image import OBJECT_IMAGE_PX
from pipeline.schema import write_tuples
from pipeline.viewer.__main__ import main as viewer_main
from pipeline.viewer.app import create_app
from pipeline.viewer.dataset import Filters, ViewerDataset, ViewerError
from pipeline.viewer.heatmaps import ModelHeatmaps
from pipeline.viewer.images import ACTION_RGB, draw_action, draw_heatmap
from tests.models import write_model_folder, write_semantic_model_folder
from tests.pipeline.test_labels_contrastive import _cases as object_cases
from tests.pipeline.viewer_data import ATTEMPTS, collect_logs, write_dataset
from tests.serving import Served

CAMERA = OrthographicCamera(width_px=80, height_px=60, pixel_size_m=0.005, height_m=1.0)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("viewer")
    logs = collect_logs(folder)
    tuples, labels = write_dataset(folder, logs[:2])
    model = folder / "model"
    write_model_folder(model)
    return {"folder": folder, "tuples": tuples, "labels": labels, "model": model}


@pytest.fixture(scope="module")
def heatmaps(data) -> ModelHeatmaps:
    return ModelHeatmaps(data["model"], backend="torch")


@pytest.fixture
def served(data, heatmaps, tmp_path):
    dataset = ViewerDataset(data["tuples"], [data["labels"]], tmp_path / "exclusions.json")
    server = Served(create_app(dataset, heatmaps))
    yield server
    server.stop()


def _magenta(image: np.ndarray) -> np.ndarray:
    return np.all(np.abs(image.astype(int) - ACTION_RGB) < 40, axis=-1)


def test_a_grasp_is_drawn_at_its_executed_pose_along_its_yaw() -> None:
    blank = np.zeros((CAMERA.height_px, CAMERA.width_px, 3), np.uint8)
    row = {"primitive": "grasp_1", "gripper_width_m": 0.08, "executed_pose_x": 0.05}
    row |= {"executed_pose_y": -0.02, "executed_pose_a": math.pi / 2}
    row |= {"pose_x": -0.1, "pose_y": 0.1, "pose_a": 0.0}  # the command: not drawn
    drawn = _magenta(draw_action(blank, CAMERA, row, scale=1))
    v, u = np.nonzero(drawn)
    cu, cv = CAMERA.xy_to_pixel(0.05, -0.02)
    assert abs(np.median(u) - cu) <= 1 and abs(np.median(v) - cv) <= 1
    assert v.max() - v.min() >= 0.08 / CAMERA.pixel_size_m - 1  # the jaws run along y: a = pi/2
    assert u.max() - u.min() < v.max() - v.min()
    cu_cmd, cv_cmd = CAMERA.xy_to_pixel(-0.1, 0.1)
    assert not drawn[round(float(cv_cmd)), round(float(cu_cmd))]


def test_a_shift_is_an_arrow_in_its_direction() -> None:
    blank = np.zeros((CAMERA.height_px, CAMERA.width_px, 3), np.uint8)
    row = {"primitive": "shift_-y", "pose_x": 0.0, "pose_y": 0.0, "pose_a": 0.0}
    row["executed_pose_x"] = None
    v, _ = np.nonzero(_magenta(draw_action(blank, CAMERA, row, scale=1)))
    cv = float(CAMERA.xy_to_pixel(0.0, 0.0)[1])
    assert v.max() > cv + 4 and v.min() >= cv - 1  # -y in the bin is down in the image
    with pytest.raises(ValueError, match="shift"):
        draw_action(blank, CAMERA, {**row, "primitive": "shift_up"}, scale=1)


def test_a_heatmap_cell_lands_where_its_pose_is() -> None:
    n = 20
    heat = np.zeros((n, n), np.float32)
    heat[4, 15] = 1.0
    x, y = heatmap_grid_xy((n, n), CAMERA.pixel_size_m)
    image = draw_heatmap(
        np.zeros((2 * CAMERA.height_px, 2 * CAMERA.width_px, 3), np.uint8),
        heat,
        CAMERA,
        CAMERA.pixel_size_m,
        scale=2,
    )
    v, u = np.nonzero(image.sum(axis=-1) > 0)
    cu, cv = CAMERA.xy_to_pixel(x[4, 15], y[4, 15])
    assert abs(u.mean() / 2 - 0.25 - cu) <= 1.0 and abs(v.mean() / 2 - 0.25 - cv) <= 1.0
    red, green, blue = image[v, u].astype(int).T
    assert (red > 50).all() and (green == 0).all() and (blue == 0).all()  # reward 1: dark red
    with pytest.raises(ValueError, match="camera"):
        draw_heatmap(image, heat, CAMERA, CAMERA.pixel_size_m, scale=3)


def test_pages_filters_episodes_and_labels(data) -> None:
    dataset = ViewerDataset(data["tuples"], [data["labels"]])
    total, rows = dataset.actions(Filters(), offset=0, limit=4)
    assert total == 2 * ATTEMPTS and [r["index"] for r in rows] == [0, 1, 2, 3]
    assert all("depth_before" not in r for r in rows) and rows[0]["label:grasp"] in (0.0, 1.0)
    total, rows = dataset.actions(Filters(round=1), offset=0, limit=10)
    assert total == ATTEMPTS and {r["round"] for r in rows} == {1}
    total, rows = dataset.actions(Filters(label_min=0.5), offset=0, limit=10)
    frame = pl.read_parquet(data["labels"])
    assert total == int((frame["reward"] >= 0.5).sum())
    total, episodes = dataset.episodes(Filters(), offset=0, limit=10)
    assert total == 2 and [e["actions"] for e in episodes] == [ATTEMPTS, ATTEMPTS]
    assert dataset.row(4, ["depth_after"])["depth_after"][:4] == b"\x89PNG"
    with pytest.raises(ViewerError, match="no row"):
        dataset.row(99)
    with pytest.raises(ViewerError, match="image column"):
        dataset.row(0, ["pose_x"])
    with pytest.raises(ViewerError, match="limit"):
        dataset.actions(Filters(), offset=0, limit=0)
    with pytest.raises(ViewerError, match="label file"):
        ViewerDataset(data["tuples"]).actions(Filters(label_min=0.5), 0, 10)


def test_bad_inputs_fail_at_start(data, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        ViewerDataset(tmp_path / "missing.parquet")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"no \.parquet"):
        ViewerDataset(tmp_path / "empty")
    corrupt = tmp_path / "exclusions.json"
    corrupt.write_text("{")
    with pytest.raises(ExclusionError):
        ViewerDataset(data["tuples"], exclusions=corrupt)
    with pytest.raises(ValueError):  # a tuple file given as labels
        ViewerDataset(data["tuples"], [data["tuples"]])
    semantic = tmp_path / "semantic"
    write_semantic_model_folder(semantic)
    with pytest.raises(ArtifactError, match="target or a goal"):
        ModelHeatmaps(semantic)
    with pytest.raises(SystemExit) as exit_info:
        viewer_main([str(tmp_path / "missing.parquet")])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit) as exit_info:
        viewer_main(["--help"])
    assert exit_info.value.code == 0


def test_endpoints_answer_images_pages_and_errors(served, tmp_path: Path) -> None:
    url = served.url
    summary = requests.get(f"{url}/api/summary", timeout=10).json()
    assert summary["rows"] == 2 * ATTEMPTS and summary["choices"]["round"] == [0, 1]
    assert summary["labels"] == [{"kind": "grasp", "column": "label:grasp"}]
    page = requests.get(f"{url}/api/actions", params={"round": 1, "limit": 2}, timeout=10).json()
    assert page["total"] == ATTEMPTS and len(page["rows"]) == 2
    for path in ("depth_before.png?overlay=true", "color_after.png", "heatmap.png"):
        response = requests.get(f"{url}/api/rows/1/{path}", timeout=30)
        assert response.status_code == 200 and response.headers["content-type"] == "image/png"
        image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None and image.shape[0] > 100
    overlay = requests.get(f"{url}/api/rows/1/depth_before.png?overlay=true", timeout=10)
    plain = requests.get(f"{url}/api/rows/1/depth_before.png", timeout=10)
    decode = lambda r: cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]  # noqa: E731
    assert _magenta(decode(overlay)).sum() > 20 and _magenta(decode(plain)).sum() == 0
    assert requests.get(f"{url}/api/plots/grasp_rate.png", timeout=30).content[:4] == b"\x89PNG"
    assert requests.get(f"{url}/api/rows/99/depth_before.png", timeout=10).status_code == 404
    assert requests.get(f"{url}/api/rows/1/pose_x.png", timeout=10).status_code == 400
    assert requests.get(f"{url}/api/actions", params={"limit": 0}, timeout=10).status_code == 400
    assert requests.get(f"{url}/api/actions", params={"view": "x"}, timeout=10).status_code == 422
    bad = requests.post(f"{url}/api/exclusions", json={"episode_index": 7}, timeout=10)
    assert bad.status_code == 400 and "no actions" in bad.json()["detail"]
    marked = requests.post(f"{url}/api/exclusions", json={"episode_index": 1}, timeout=10)
    assert marked.json() == {"excluded_episodes": [1]}
    written = read_exclusions(tmp_path / "exclusions.json").episodes
    assert [e.action_ids for e in written] == [tuple(range(ATTEMPTS))]  # the second log's ids
    assert written[0].source_file == "shard-0001.mcap"
    rows = requests.get(f"{url}/api/actions", params={"episode_index": 1}, timeout=10).json()
    assert all(r["excluded"] for r in rows["rows"])
    assert requests.get(f"{url}/api/statistics", timeout=10).json()["excluded_episodes"] == 1
    assert requests.delete(f"{url}/api/exclusions/1", timeout=10).json() == {
        "excluded_episodes": []
    }
    assert json.loads((tmp_path / "exclusions.json").read_text())["episodes"] == []


def test_an_object_image_renders_at_its_own_resolution(tmp_path: Path) -> None:
    """A semantic grasp's object image (64 x 64 at its own pixel size, not the scene's)."""
    tuples = tmp_path / "tuples.parquet"
    write_tuples(object_cases(), tuples)
    server = Served(create_app(ViewerDataset(tuples)))
    try:
        for column in ("object_depth", "object_color"):
            response = requests.get(f"{server.url}/api/rows/0/{column}.png", timeout=10)
            assert response.status_code == 200, response.text
            image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
            assert image.shape[:2] == (3 * OBJECT_IMAGE_PX, 3 * OBJECT_IMAGE_PX)
        missing = requests.get(f"{server.url}/api/rows/3/object_depth.png", timeout=10)
        assert missing.status_code == 404 and "no object_depth" in missing.json()["detail"]
    finally:
        server.stop()
