"""What this CPU computes natively, as the controllers' ``auto`` backend and the trainings'
``auto`` precision need to know."""

from __future__ import annotations

import torch


def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively: AVX512-BF16 or AMX, as PyTorch's CPU
    feature detection sees them. oneDNN's own bf16 check is not enough: it also says yes on
    plain AVX512, where bf16 is emulated (4 s against 1.3 s for ONNX per decision, measured on
    an AVX512 Xeon without AVX512-BF16)."""
    cpu = torch.cpu
    return any(
        bool(getattr(cpu, check, lambda: False)())
        for check in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    )
