"""The controller service: one model folder's controller over HTTP, built on FastAPI: a
:class:`~pipeline.controller.GraspController` for a grasp or combined grasp/shift model, a
:class:`~pipeline.tasks.semantic.controller.SemanticController` for a semantic grasping one (each
request then names its target by an object image); a pick-and-place model
(:class:`~pipeline.tasks.place.controller.PickPlaceController`, Fig. 6.7) decides at ``POST
/v1/place`` on a grasp scene, a place scene and its goal image.

``POST /v1/decide`` takes a :class:`~pipeline.service.protocol.DecideRequest` and answers the
decision (pose, primitive, estimated reward, the controller's timings); ``GET /v1/health``
names the model, its primitives and the backend. The model is loaded once per process; the
controller runs one request at a time (a lock: its plan cache and the backends are not meant
for concurrent calls), so concurrent clients are safe and queue. Every input check of the
controller applies: a request it refuses gets 422 with the controller's message, a body over
``max_request_bytes`` gets 413 before it is read.
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from pipeline.artifacts import GRASP_ONNX_FILE, ArtifactError, load_manifest
from pipeline.controller import GraspController
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.inference.backends import DEFAULT_BACKEND
from pipeline.object_image import SEMANTIC_NETWORK
from pipeline.selection import parse_strategy
from pipeline.service.protocol import (
    API_PREFIX,
    ArrayField,
    DecideRequest,
    PlaceRequest,
    SceneField,
    decode_array,
)
from pipeline.tasks.place.controller import BACKEND_NAMES as PLACE_BACKENDS
from pipeline.tasks.place.controller import PLACE_NETWORK, PickPlaceController
from pipeline.tasks.semantic.controller import SemanticController
from pipeline.tasks.shift.controller import ShiftExploration

MAX_REQUEST_BYTES = 32 * 1024 * 1024
"""Largest request body accepted by default (a 1024 x 1024 RGB-D image is about 19 MB)."""


class _BodyLimit:
    """ASGI middleware: 413 for a body longer than ``limit`` bytes, by its Content-Length or
    while it streams in."""

    def __init__(self, app, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and int(length) > self.limit:
            return await _too_large(self.limit)(scope, receive, send)
        received = 0

        async def counted():
            nonlocal received
            message = await receive()
            received += len(message.get("body", b""))
            if received > self.limit:
                raise _BodyTooLargeError
            return message

        try:
            await self.app(scope, counted, send)
        except _BodyTooLargeError:
            await _too_large(self.limit)(scope, receive, send)


class _BodyTooLargeError(Exception):
    pass


def _too_large(limit: int) -> JSONResponse:
    return JSONResponse({"error": f"request body over {limit} bytes"}, status_code=413)


def create_app(
    folder: Path,
    backend: str = DEFAULT_BACKEND,
    num_threads: int | None = None,
    max_request_bytes: int = MAX_REQUEST_BYTES,
) -> FastAPI:
    """The service of the model folder ``folder`` (ArtifactError if it cannot be loaded)."""
    network = load_manifest(folder).network
    semantic, pick_place = network == SEMANTIC_NETWORK, network == PLACE_NETWORK
    if pick_place:
        if backend not in PLACE_BACKENDS:  # "auto": the exported graphs where there are some
            backend = "onnx" if (Path(folder) / GRASP_ONNX_FILE).is_file() else "torch"
        controller = PickPlaceController.from_folder(folder, backend, num_threads)
    else:
        kind = SemanticController if semantic else GraspController
        controller = kind.from_folder(folder, backend=backend, num_threads=num_threads)
    manifest = controller.manifest
    lock = threading.Lock()
    app = FastAPI(title="pipeline controller service", version="1")
    app.add_middleware(_BodyLimit, limit=max_request_bytes)

    @app.exception_handler(RequestValidationError)
    async def malformed(_: Request, error: RequestValidationError) -> JSONResponse:
        fields = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'][1:])}: {e['msg']}" for e in error.errors()
        )
        return JSONResponse({"error": f"malformed request: {fields}"}, status_code=422)

    @app.get(f"{API_PREFIX}/health")
    def health() -> dict:
        return {
            "model_id": manifest.model_id,
            "network": manifest.network,
            "backend": controller.backend_name,
            "primitives": [asdict(p) for p in manifest.primitives],
            "needs_color": controller.needs_color,
            "semantic": semantic,
            "pick_and_place": pick_place,
        }

    def answer(decision, start: float) -> dict:
        """What every decision's answer starts with: the model, backend and timings."""
        timings = decision.timings_ms | {"service": (time.perf_counter() - start) * 1e3}
        return {
            "model_id": manifest.model_id,
            "backend": controller.backend_name,
            "timings_ms": {k: float(v) for k, v in timings.items()},
        }

    @app.post(f"{API_PREFIX}/decide")
    def decide(request: DecideRequest):
        start = time.perf_counter()
        try:
            if pick_place:
                raise ValueError(f"a pick-and-place model decides at {API_PREFIX}/place")
            if semantic != (request.target is not None):
                raise ValueError(
                    "a semantic grasping model needs the target's object image (target)"
                    if semantic
                    else "only a semantic grasping model takes a target"
                )
            depth, color, camera, bin_geometry = _scene(request)
            strategy = parse_strategy(request.strategy)
            rng = np.random.default_rng(request.seed)
            exploration = _exploration(request, semantic)
            with lock:
                if semantic:
                    target = decode_array(request.target, "target")
                    weight = (
                        {}
                        if request.object_weight is None
                        else {"object_weight": request.object_weight}
                    )
                    decision = controller.step(
                        depth, color, camera, bin_geometry, target, strategy, rng, **weight
                    )
                else:
                    inference = controller.infer(depth, color, camera, bin_geometry)
                    if exploration is not None:
                        exploration.update(controller.max_reward(inference, "grasp"))
                    invert = exploration is not None and exploration.invert
                    decision = controller.select(
                        inference, strategy, rng, depth, camera, request.kind, invert
                    )
        except (ValueError, ArtifactError) as error:  # ControllerError is a ValueError
            return JSONResponse({"error": str(error)}, status_code=422)
        return answer(decision, start) | {
            "primitive": decision.primitive,
            "primitive_index": int(decision.primitive_index),
            "kind": decision.kind,
            "gripper_width_m": float(decision.gripper_width_m),
            "rotation_index": int(decision.rotation_index),
            "pose": _pose(decision.pose),
            "pixel": [float(v) for v in decision.pixel],
            "estimated_reward": float(decision.estimated_reward),
            "exploration_mode": None if exploration is None else exploration.mode,
        }

    @app.post(f"{API_PREFIX}/place")
    def place(request: PlaceRequest):
        start = time.perf_counter()
        try:
            if not pick_place:
                raise ValueError(
                    f"only a pick-and-place model decides here; use {API_PREFIX}/decide"
                )
            grasp = _scene(request.grasp, "grasp.")
            place_depth, place_color, place_camera, place_bin = _scene(request.place, "place.")
            goal_depth = decode_array(request.goal.depth, "goal.depth")
            goal_color = _optional_array(request.goal.color, "goal.color")
            options = {} if request.n is None else {"n": request.n}
            rng = np.random.default_rng(request.seed)
            with lock:
                inference = controller.infer(
                    *grasp,
                    place_depth,
                    place_color,
                    goal_depth,
                    goal_color,
                    place_camera,
                    place_bin,
                )
                decision = controller.select(
                    inference,
                    rng,
                    strategy=request.strategy,
                    separated=request.separated,
                    grasp_depth=grasp[0],
                    grasp_camera=grasp[2],
                    place_depth=place_depth,
                    place_camera=place_camera,
                    **options,
                )
        except (ValueError, ArtifactError) as error:
            return JSONResponse({"error": str(error)}, status_code=422)
        return answer(decision, start) | {
            "grasp_primitive": decision.grasp_primitive,
            "grasp_primitive_index": int(decision.grasp_primitive_index),
            "gripper_width_m": float(decision.gripper_width_m),
            "grasp_pose": _pose(decision.grasp_pose),
            "grasp_rotation_index": int(decision.grasp_rotation_index),
            "place_pose": _pose(decision.place_pose),
            "place_rotation_index": int(decision.place_rotation_index),
            **{k: float(getattr(decision, k)) for k in ("psi_g", "psi_p1", "psi_p", "reward")},
        }

    return app


def _exploration(request: DecideRequest, semantic: bool) -> ShiftExploration | None:
    """The request's shift exploration (section 5.4.1) in the caller's mode, if it has one."""
    field = request.exploration
    if field is None:
        return None
    if semantic or request.kind != "shift":
        raise ValueError("an exploration applies to a shift decision of a grasp/shift model")
    return ShiftExploration(field.low, field.high, field.mode)


def _optional_array(field: ArrayField | None, name: str) -> np.ndarray | None:
    return None if field is None else decode_array(field, name)


def _scene(scene: SceneField, prefix: str = "") -> tuple:
    """(depth, colour, camera, bin) of a request's scene; ``prefix`` names it in errors."""
    return (
        decode_array(scene.depth, f"{prefix}depth"),
        _optional_array(scene.color, f"{prefix}color"),
        OrthographicCamera(**scene.camera.model_dump()),
        BinGeometry(**scene.bin.model_dump()),
    )


def _pose(pose) -> dict:
    return {k: float(v) for k, v in asdict(pose).items()}
