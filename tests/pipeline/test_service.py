"""The controller service: a real uvicorn server on loopback, called by the real client, decides
as the in-process controller does, refuses what the controller refuses, and serves clients at
once."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from pipeline.controller import GraspController
from pipeline.inference.plan import ControllerError
from pipeline.service.client import ControllerClient
from pipeline.service.server import create_app
from pipeline.tasks.semantic.controller import SemanticController
from tests.models import write_model_folder, write_semantic_model_folder
from tests.pipeline.test_controller import BIN, CELL_CAMERA, scene_images
from tests.serving import Served, free_port


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("service") / "model"
    write_model_folder(path)
    return path


@pytest.fixture(scope="module")
def service(folder):
    served = Served(create_app(folder, backend="torch", max_request_bytes=2 * 2**20))
    yield served
    served.stop()


@pytest.fixture(scope="module")
def local(folder) -> GraspController:
    return GraspController.from_folder(folder, backend="torch")


def in_process(controller, depth, color, strategy: str, seed: int):
    inference = controller.infer(depth, color, CELL_CAMERA, BIN)
    return controller.select(inference, strategy, np.random.default_rng(seed), depth, CELL_CAMERA)


def test_health_names_the_served_model(service, local):
    health = ControllerClient(service.url).health()
    assert health["model_id"] == local.manifest.model_id
    assert health["backend"] == "torch" and health["needs_color"] is True
    assert [p["name"] for p in health["primitives"]] == [p.name for p in local.manifest.primitives]


@pytest.mark.parametrize(("strategy", "seed"), [("top:1", 0), ("prob:2", 3), ("prob:2", 4)])
def test_a_remote_decision_is_the_in_process_one(service, local, strategy, seed):
    depth, color = scene_images(CELL_CAMERA)
    with ControllerClient(service.url) as client:
        remote = client.decide(depth, color, CELL_CAMERA, BIN, strategy=strategy, seed=seed)
    expected = in_process(local, depth, color, strategy, seed)
    assert asdict(remote.pose) == pytest.approx(asdict(expected.pose), abs=1e-9)
    assert remote.primitive == expected.primitive
    assert remote.estimated_reward == pytest.approx(expected.estimated_reward, abs=1e-6)
    assert remote.round_trip_ms >= remote.timings_ms["service"] > 0


def test_what_the_controller_refuses_the_service_refuses_with_its_message(service):
    depth, color = scene_images(CELL_CAMERA)
    client = ControllerClient(service.url)
    with pytest.raises(ControllerError, match=r"refused.*depth"):
        client.decide(np.zeros_like(depth), color, CELL_CAMERA, BIN)  # "no data" depth
    with pytest.raises(ControllerError, match="unknown strategy"):
        client.decide(depth, color, CELL_CAMERA, BIN, strategy="best:1")
    with pytest.raises(ControllerError, match="colour"):
        client.decide(depth, None, CELL_CAMERA, BIN)  # an RGB-D model without colour


def test_malformed_and_oversized_requests_get_a_clear_answer(service):
    client = ControllerClient(service.url)
    body = {"camera": asdict(CELL_CAMERA), "bin": asdict(BIN)}
    with pytest.raises(ControllerError, match="malformed request: depth: Field required"):
        client._call("POST", "/decide", json=body)
    short = {"shape": [128, 192], "dtype": "float32", "data": "AAAA"}
    with pytest.raises(ControllerError, match=r"depth: 3 bytes for shape \[128, 192\]"):
        client._call("POST", "/decide", json={**body, "depth": short})
    big = np.zeros((1024, 1024), dtype=np.float32)  # 4 MB of depth over the 2 MB limit
    with pytest.raises(ControllerError, match="request body over 2097152 bytes"):
        client.decide(big, None, CELL_CAMERA, BIN)


def test_concurrent_clients_get_their_own_decisions(service, local):
    depth, color = scene_images(CELL_CAMERA)
    seeds = list(range(12))

    def one(seed: int):
        with ControllerClient(service.url) as client:
            return client.decide(depth, color, CELL_CAMERA, BIN, strategy="prob:4", seed=seed)

    with ThreadPoolExecutor(4) as pool:
        remote = list(pool.map(one, seeds))
    for seed, decision in zip(seeds, remote, strict=True):
        expected = in_process(local, depth, color, "prob:4", seed)
        assert decision.pose.x == pytest.approx(expected.pose.x, abs=1e-9)
        assert decision.pose.a == pytest.approx(expected.pose.a, abs=1e-9)


def test_a_missing_service_and_a_missing_folder_are_named():
    with pytest.raises(ConnectionError, match=r"no controller service at http://127\.0\.0\.1"):
        ControllerClient(f"http://127.0.0.1:{free_port()}", timeout_s=2).health()
    run = subprocess.run(
        [sys.executable, "-m", "pipeline.serve", "no/such/model"], capture_output=True, text=True
    )
    assert run.returncode == 2 and "no model folder at no/such/model" in run.stderr


def test_the_service_benchmark_runs_at_a_tiny_size():
    script = Path(__file__).parents[2] / "benchmarks" / "serve_latency.py"
    command = [sys.executable, str(script), "--requests", "3", "--clients", "2"]
    run = subprocess.run([*command, "--backend", "torch"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.strip().splitlines()
    assert lines[1].startswith("in-process") and lines[3].startswith("service, 2 clients")
    assert lines[-1].startswith("overhead_p50_ms=")


def test_a_semantic_model_is_served_with_the_target_in_the_request(tmp_path):
    folder = tmp_path / "semantic"
    write_semantic_model_folder(folder)
    served = Served(create_app(folder, backend="torch"))
    try:
        depth, color = scene_images(CELL_CAMERA)
        target = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
        local = SemanticController.from_folder(folder, backend="torch")
        client = ControllerClient(served.url)
        assert client.health()["semantic"] is True
        for weight in (None, 0.9):
            remote = client.decide(
                depth,
                color,
                CELL_CAMERA,
                BIN,
                "prob:2",
                seed=5,
                target=target,
                object_weight=weight,
            )
            options = {} if weight is None else {"object_weight": weight}
            expected = local.step(
                depth,
                color,
                CELL_CAMERA,
                BIN,
                target,
                "prob:2",
                np.random.default_rng(5),
                **options,
            )
            assert asdict(remote.pose) == pytest.approx(asdict(expected.pose), abs=1e-9)
            assert remote.estimated_reward == pytest.approx(expected.estimated_reward, abs=1e-6)
        with pytest.raises(ControllerError, match="needs the target's object image"):
            client.decide(depth, color, CELL_CAMERA, BIN)
    finally:
        served.stop()


def test_a_target_for_a_model_that_is_not_semantic_is_refused(service):
    depth, color = scene_images(CELL_CAMERA)
    target = np.zeros((64, 64, 3), dtype=np.uint8)
    with pytest.raises(ControllerError, match="only a semantic grasping model takes a target"):
        ControllerClient(service.url).decide(depth, color, CELL_CAMERA, BIN, target=target)
