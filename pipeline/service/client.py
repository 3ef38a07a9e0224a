"""The client of the controller service (:mod:`pipeline.service.server`).

    client = ControllerClient("http://127.0.0.1:8000")
    client.health()["model_id"]
    decision = client.decide(depth, color, camera, bin_geometry, strategy="top:1", seed=0)
    decision.pose, decision.primitive, decision.estimated_reward, decision.round_trip_ms

One :class:`requests.Session` per client (kept-alive connections); a client is for one thread,
so give each thread its own. A decision the service refuses raises
:class:`~pipeline.inference.plan.ControllerError` with the service's message, as the in-process
controller would; a service that cannot be reached raises ConnectionError naming the URL.
"""

from __future__ import annotations

import time

import numpy as np
import requests

from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.inference.plan import ControllerError
from pipeline.service.protocol import (
    API_PREFIX,
    RemoteDecision,
    RemotePlaceDecision,
    decide_request,
    place_request,
)

TIMEOUT_S = 30.0


class ControllerClient:
    """Calls one controller service at ``url`` (``http://host:port``)."""

    def __init__(self, url: str, timeout_s: float = TIMEOUT_S) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = timeout_s
        self._session = requests.Session()

    def _call(self, method: str, path: str, **kwargs) -> dict:
        try:
            response = self._session.request(
                method, f"{self.url}{API_PREFIX}{path}", timeout=self.timeout_s, **kwargs
            )
        except requests.ConnectionError as error:
            raise ConnectionError(f"no controller service at {self.url}: {error}") from error
        if response.status_code in (413, 422):
            raise ControllerError(f"the service refused the request: {response.json()['error']}")
        response.raise_for_status()
        return response.json()

    def health(self) -> dict:
        """The served model: ``model_id``, ``network``, ``backend``, ``primitives``."""
        return self._call("GET", "/health")

    def decide(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
        strategy: str = "top:1",
        kind: str = "grasp",
        seed: int = 0,
        target: np.ndarray | None = None,
        object_weight: float | None = None,
        exploration: dict | None = None,
    ) -> RemoteDecision:
        """One decision for a top-down image (inputs as :meth:`GraspController.infer`); the
        selection draws from ``np.random.default_rng(seed)`` in the service. A semantic
        grasping model needs ``target``, the object image to grasp (``object_weight``:
        omega_o of eq. 5.11, None: the model's default), as
        :meth:`SemanticController.step`. A shift may carry the ``exploration`` of section
        5.4.1, ``{"low", "high", "mode"}``: the answer's ``exploration_mode`` is the new mode."""
        body = decide_request(
            depth,
            color,
            camera,
            bin_geometry,
            strategy,
            kind,
            seed,
            target,
            object_weight,
            exploration,
        )
        start = time.perf_counter()
        answer = self._call("POST", "/decide", json=body)
        return RemoteDecision.from_json(answer, (time.perf_counter() - start) * 1e3)

    def decide_place(
        self,
        grasp: tuple,
        place: tuple,
        goal: tuple,
        n: int | None = None,
        strategy: str = "top",
        separated: bool = False,
        seed: int = 0,
    ) -> RemotePlaceDecision:
        """One pick-and-place decision (Fig. 6.7) of a pick-and-place model: ``grasp`` and
        ``place`` are (depth, colour or None, camera, bin), ``goal`` (depth, colour or None)
        of the place scene; the rest as :meth:`PickPlaceController.select`, its generator
        ``np.random.default_rng(seed)`` in the service."""
        body = place_request(grasp, place, goal, n, strategy, separated, seed)
        start = time.perf_counter()
        answer = self._call("POST", "/place", json=body)
        return RemotePlaceDecision.from_json(answer, (time.perf_counter() - start) * 1e3)

    def close(self) -> None:
        self._session.close()

    def __enter__(self) -> ControllerClient:
        return self

    def __exit__(self, *_) -> None:
        self.close()
