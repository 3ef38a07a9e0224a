"""Serve a model folder's controller over HTTP: ``python -m pipeline.serve MODEL_DIR``.

Loopback only unless ``--host`` says otherwise. ``POST /v1/decide`` with a depth image (and
colour), camera, bin, strategy and seed answers the decision; ``GET /v1/health`` names the
model; ``/docs`` shows the API. Clients: :class:`pipeline.service.client.ControllerClient`.
Grasp, combined grasp/shift, semantic grasping and pick-and-place models
(``data/models/grasp``, ``data/models/shift``, ``data/models/semantic``: each request names its
target by an object image; ``data/models/place``: ``POST /v1/place``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import uvicorn

from pipeline.artifacts import ArtifactError
from pipeline.inference.backends import BACKEND_CHOICES, DEFAULT_BACKEND
from pipeline.service.server import MAX_REQUEST_BYTES, create_app


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pipeline.serve",
        description="Serve a model folder's controller (grasp, grasp/shift, semantic or "
        "pick-and-place) over HTTP: POST /v1/decide (/v1/place for pick-and-place), GET "
        "/v1/health, the API at /docs.",
    )
    parser.add_argument("model", type=Path, help="exported model folder (data/models/grasp)")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    parser.add_argument("--backend", default=DEFAULT_BACKEND, choices=BACKEND_CHOICES)
    parser.add_argument("--threads", type=int, help="inference threads (default: the runtime's)")
    parser.add_argument(
        "--max-request-mb",
        type=float,
        default=MAX_REQUEST_BYTES / 2**20,
        help=f"largest request body in MiB (default {MAX_REQUEST_BYTES / 2**20:g})",
    )
    args = parser.parse_args(argv)
    if not args.model.is_dir():
        parser.exit(2, f"error: no model folder at {args.model}\n")
    try:
        app = create_app(args.model, args.backend, args.threads, int(args.max_request_mb * 2**20))
    except (ArtifactError, ValueError) as error:
        parser.exit(2, f"error: {error}\n")
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")


if __name__ == "__main__":
    main()
