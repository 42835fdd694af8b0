"""The arithmetic a network's forward pass runs in (``train.precision``), shared by the
trainer and the validation that scores its loss: bfloat16 autocast where it is fast."""

from __future__ import annotations

__all__ = ["resolve_precision", "forward_at"]


def resolve_precision(precision: str, device) -> str:
    """``train.precision`` for ``device``: ``auto`` is ``bf16`` where bfloat16 matrix
    arithmetic is fast (a CPU with AMX or AVX512-BF16, a CUDA device that supports it), else
    ``fp32``; ``bf16`` and ``fp32`` are taken as given."""
    import torch

    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    cpu = torch.cpu
    fast = any(getattr(cpu, f, lambda: False)() for f in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"))
    return "bf16" if fast else "fp32"


def forward_at(model, x, precision: str, device):
    """``model(x)`` with its convolutions in ``precision`` (bf16: torch autocast; the
    weights stay float32), the outputs as float32 for the loss."""
    import torch

    x = x.contiguous(memory_format=torch.channels_last)
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        outs = model(x)
    return [o.float() for o in outs]
