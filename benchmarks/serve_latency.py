"""Controller service round trips against in-process calls, in the same run.

Renders one RGB-D image of the default bin with 20 objects (as ``controller_latency.py``),
then times ``--requests`` decisions (infer + Top(1) select) three ways on the same model and
backend: in this process; through the service (``python -m pipeline.serve`` in its own
process on loopback) with one client; and with ``--clients`` concurrent clients (one thread
and connection each, the service deciding one request at a time). Prints p50 and p95 per
decision and the service's p50 overhead over the in-process p50.

    MUJOCO_GL=egl python benchmarks/serve_latency.py [--model DIR] [--requests 1000]

Without ``--model`` an untrained GraspFCN is exported to a temporary folder. The last line is
``overhead_p50_ms=<value>`` (one client).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from controller_latency import cell_image, untrained_model

from pipeline.controller import GraspController
from pipeline.geometry import BinGeometry
from pipeline.inference.backends import BACKEND_CHOICES, DEFAULT_BACKEND, resolve_backend
from pipeline.service.client import ControllerClient

START_TIMEOUT_S = 60.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_service(folder: Path, backend: str, threads: int) -> tuple[subprocess.Popen, str]:
    """``python -m pipeline.serve`` on a free loopback port; returns once it answers."""
    port = free_port()
    command = [sys.executable, "-m", "pipeline.serve", str(folder), "--port", str(port)]
    command += ["--backend", backend, "--threads", str(threads)]
    process = subprocess.Popen(command)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            ControllerClient(url, timeout_s=1).health()
            return process, url
        except ConnectionError:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                raise RuntimeError("the service did not start") from None
            time.sleep(0.2)


def stats(ms: list[float]) -> str:
    return f"p50 {np.percentile(ms, 50):6.1f} ms  p95 {np.percentile(ms, 95):6.1f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, help="model folder (default: an untrained one)")
    parser.add_argument("--requests", type=int, default=1000, help="decisions per way")
    parser.add_argument("--clients", type=int, default=4, help="concurrent clients")
    parser.add_argument("--backend", default=DEFAULT_BACKEND, choices=BACKEND_CHOICES)
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    args = parser.parse_args()
    depth, color, camera = cell_image(20, seed=0)
    bin_geometry = BinGeometry()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.model or untrained_model(Path(tmp) / "model")
        backend = resolve_backend(args.backend, folder)
        torch.set_num_threads(args.threads)
        controller = GraspController.from_folder(folder, backend, num_threads=args.threads)
        controller.warm_up(camera, bin_geometry)
        local = []
        for seed in range(args.requests):
            start = time.perf_counter()
            inference = controller.infer(depth, color, camera, bin_geometry)
            controller.select(inference, "top:1", np.random.default_rng(seed), depth, camera)
            local.append((time.perf_counter() - start) * 1e3)
        process, url = start_service(folder, backend, args.threads)
        try:
            with ControllerClient(url) as client:
                client.decide(depth, color, camera, bin_geometry)  # warm-up
                one = [
                    client.decide(depth, color, camera, bin_geometry, seed=s).round_trip_ms
                    for s in range(args.requests)
                ]

            def share(first: int) -> list[float]:
                with ControllerClient(url) as client:
                    seeds = range(first, args.requests, args.clients)
                    return [
                        client.decide(depth, color, camera, bin_geometry, seed=s).round_trip_ms
                        for s in seeds
                    ]

            start = time.perf_counter()
            with ThreadPoolExecutor(args.clients) as pool:
                many = [ms for part in pool.map(share, range(args.clients)) for ms in part]
            many_wall = time.perf_counter() - start
        finally:
            process.terminate()
            process.wait(10)
    print(
        f"{args.requests} decisions per way, backend {backend}, {args.threads} threads, image "
        f"{camera.width_px} x {camera.height_px} px"
    )
    print(f"in-process            {stats(local)}")
    print(f"service, 1 client     {stats(one)}")
    print(
        f"service, {args.clients} clients    {stats(many)}  "
        f"({args.requests / many_wall:.1f} decisions/s; one at a time in the service)"
    )
    overhead = float(np.percentile(one, 50) - np.percentile(local, 50))
    print(f"overhead_p50_ms={overhead:.2f}")


if __name__ == "__main__":
    main()
