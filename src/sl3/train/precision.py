"""Mixed precision for training and DP scoring (`--optim.precision=fp32|bf16|fp16`).

bf16 autocast runs on CPU and GPU and needs no loss scaling; fp16 is for CUDA only and comes with a
gradient scaler (`torch.amp.GradScaler`), since fp16 gradients underflow. Autocast covers the forward
passes only: weights and optimizer state stay float32, and the models compute log-softmax and the DP's
scores in float32 (`ExecutorModel.decode_windows` returns float32 logits). On this project's 2-core CPU
(AVX2, no bf16 instructions) bf16 is slower than fp32, so fp32 is the default; the precision is for GPUs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

from sl3.errors import UsageError

PRECISIONS = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}


def device_type(device: str | torch.device) -> str:
    return torch.device(device).type


def check_precision(precision: str, device: str) -> None:
    """UsageError naming the flag when `precision` is unknown or not available on `device`."""
    if precision not in PRECISIONS:
        raise UsageError(f"--optim.precision={precision!r}: expected one of {', '.join(PRECISIONS)}")
    if precision == "fp16" and device_type(device) != "cuda":
        raise UsageError(f"--optim.precision=fp16 needs a CUDA device (got --device {device}); "
                         "use bf16 or fp32 on the CPU")


@contextlib.contextmanager
def autocast(precision: str, device: str | torch.device) -> Iterator[None]:
    """The forward passes inside run in `precision` where torch's autocast allows it (fp32: unchanged)."""
    dtype = PRECISIONS[precision]
    if dtype is None:
        yield
        return
    with torch.autocast(device_type=device_type(device), dtype=dtype):
        yield


def grad_scaler(precision: str, device: str | torch.device) -> torch.amp.GradScaler | None:
    """A gradient scaler for fp16 on CUDA, else None (bf16 and fp32 need none)."""
    if precision == "fp16" and device_type(device) == "cuda":
        return torch.amp.GradScaler("cuda")
    return None
