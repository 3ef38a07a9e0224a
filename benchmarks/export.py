"""ONNX export time: the TorchScript exporter the export stages use against torch.export's.

For each network (the planar grasp FCN of Fig. 5.1 and the actor-critic FCN of section 5.3)
it writes the graph both ways with the same inputs, names and dynamic axes (B, H, W), and
prints the seconds of each, their ratio, each graph's parity with PyTorch (largest
|sigmoid difference| at the two parity shapes) and its ONNX Runtime inference time on a
default canvas (so a faster export that serves slower would show):

    python benchmarks/export.py [--threads 2] [--repeats 20]

The last line is ``export_speedup=<grasp FCN ratio>``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from pipeline.export.graphs import INPUT_NAME, OUTPUT_NAME, export_onnx, onnx_parity
from pipeline.geometry import WINDOW_PX
from pipeline.networks import ActorCriticFCN, GraspFCN

CANVAS_PX = 126
"""Side of the inference canvas timed (the default bin at the default resolution)."""


def _export_torch_export(model: torch.nn.Module, path: Path) -> None:
    """The torch.export-based exporter (``dynamo=True``) on export_onnx's inputs."""
    dims = {
        0: torch.export.Dim("batch"),
        2: torch.export.Dim("height", min=WINDOW_PX),
        3: torch.export.Dim("width", min=WINDOW_PX),
    }
    example = torch.zeros(2, model.in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model.eval(),
            (example,),
            str(path),
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_shapes=(dims,),
            dynamo=True,
            external_data=False,
        )


def _inference_ms(path: Path, channels: int, threads: int, repeats: int) -> float:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    image = np.random.default_rng(0).random((20, channels, CANVAS_PX, CANVAS_PX), np.float32)
    session.run(None, {INPUT_NAME: image})
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        session.run(None, {INPUT_NAME: image})
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch and ONNX Runtime threads")
    parser.add_argument("--repeats", type=int, default=20, help="timed inferences per graph")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    networks = {"grasp FCN": GraspFCN(4, 4), "actor-critic FCN": ActorCriticFCN(4, 4)}
    speedups = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, model in networks.items():
            model.eval()
            rows = {}
            for exporter, export in (
                ("torchscript (used)", export_onnx),
                ("torch.export (baseline)", _export_torch_export),
            ):
                path = Path(folder) / f"{name}-{exporter}.onnx".replace(" ", "_")
                start = time.perf_counter()
                export(model, path)
                seconds = time.perf_counter() - start
                parity = onnx_parity(model, path, model.in_channels)
                ms = _inference_ms(path, model.in_channels, args.threads, args.repeats)
                rows[exporter] = (seconds, parity, ms)
                print(
                    f"{name:17s} {exporter:24s} export {seconds:7.2f} s  parity {parity:.1e}"
                    f"  inference (20 x {CANVAS_PX}^2) {ms:6.1f} ms"
                )
            (used, _, used_ms), (base, _, base_ms) = rows.values()
            speedups[name] = base / used
            print(
                f"{name:17s} export {base / used:.1f}x faster, inference "
                f"{base_ms / used_ms:.2f}x of the baseline's speed"
            )
    print(f"export_speedup={speedups['grasp FCN']:.1f}")


if __name__ == "__main__":
    main()
