"""Data parallelism under `torchrun` (gloo on CPU, nccl on GPU), and a no-op when run as one process.

Why not torch's DistributedDataParallel wrapper: our models are trained through their own methods
(`log_likelihood(...)`, not `forward`), which DDP's hooks do not see. We do what DDP does by hand: every
rank computes the gradient of its shard of each global batch and the gradients are summed with
all_reduce, so a step equals the single-process step on the whole batch up to floating-point noise.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Sequence, TypeVar

import torch
import torch.distributed as dist

T = TypeVar("T")


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.size > 1


def init_world(device: str = "cpu") -> World:
    """Join the process group when launched by torchrun (WORLD_SIZE > 1), else a world of one."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size <= 1:
        return World()
    if not dist.is_initialized():
        backend = "nccl" if device.startswith("cuda") and torch.cuda.is_available() else "gloo"
        if backend == "nccl":
            # one GPU per rank: "cuda" then means this rank's GPU everywhere (models, collectives)
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
        dist.init_process_group(backend=backend)
    return World(dist.get_rank(), dist.get_world_size())


def _collective_device() -> torch.device:
    """Where tensors for a collective must live: nccl reduces GPU tensors only."""
    if dist.get_backend() == "nccl":
        return torch.device("cuda", torch.cuda.current_device())
    return torch.device("cpu")


def shard(items: Sequence[T], world: World) -> list[T]:
    """This rank's share: every size-th item from position rank."""
    return list(items[world.rank :: world.size])


def gather_lists(local: list[Any], world: World) -> list[Any]:
    """Concatenate every rank's list in rank order (inverse of `shard` when followed by `unshard`)."""
    if not world.active:
        return list(local)
    out: list[list[Any] | None] = [None] * world.size
    dist.all_gather_object(out, local)
    merged: list[Any] = []
    for part in out:
        merged.extend(part or [])
    return merged


def unshard(local: list[Any], n: int, world: World) -> list[Any]:
    """Put the results of `shard(items)` computed on every rank back into the items' order."""
    if not world.active:
        return list(local)
    parts: list[list[Any] | None] = [None] * world.size
    dist.all_gather_object(parts, local)
    out: list[Any] = [None] * n
    for r, part in enumerate(parts):
        for i, x in enumerate(part or []):
            out[r + i * world.size] = x
    return out


def all_reduce_grads(params: Sequence[torch.nn.Parameter], world: World) -> None:
    """Sum gradients over ranks (each rank's loss is already divided by the global batch size)."""
    if not world.active:
        return
    for p in params:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    # One collective over all gradients flattened, not one per parameter: a call costs a round trip (gloo
    # on CPU: ~0.1 ms each for a few dozen tensors a step), the bytes are the same.
    grads = [p.grad for p in params]
    flat = torch._utils._flatten_dense_tensors(grads)
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    for g, reduced in zip(grads, torch._utils._unflatten_dense_tensors(flat, grads)):
        g.copy_(reduced)


def all_reduce_sum(x: float, world: World) -> float:
    if not world.active:
        return x
    t = torch.tensor([x], dtype=torch.float64, device=_collective_device())
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return float(t.item())


def barrier(world: World) -> None:
    if world.active:
        dist.barrier()
