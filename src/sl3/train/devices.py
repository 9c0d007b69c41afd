"""Which torch devices exist on this machine: `--device` and the config's `device` are checked here."""

from __future__ import annotations

import re

_CUDA = re.compile(r"^cuda(?::(\d+))?$")


def check_device(name: object) -> str:
    """`name` if it is a device this machine has (cpu; cuda or cuda:N when a GPU is there; mps on Apple
    silicon), else ValueError saying what exists. torch is imported only for a non-cpu name."""
    if not isinstance(name, str):
        raise ValueError(f"device must be a string such as 'cpu' or 'cuda:0', got {name!r}")
    text = name.strip()
    if text == "cpu":
        return text
    m = _CUDA.match(text)
    if m:
        import torch

        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0:
            raise ValueError(f"device {name!r}: no CUDA GPU on this machine; use --device cpu")
        if m.group(1) is not None and int(m.group(1)) >= n:
            raise ValueError(f"device {name!r}: this machine has {n} CUDA GPU(s) (cuda:0..cuda:{n - 1})")
        return text
    if text == "mps":
        import torch

        if not torch.backends.mps.is_available():
            raise ValueError("device 'mps': not available on this machine; use --device cpu")
        return text
    raise ValueError(f"device {name!r}: expected cpu, cuda or cuda:N (a GPU this machine has), or mps")
