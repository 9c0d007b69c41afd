"""Length-bucketed batches: examples of similar size share a batch, so little of a batch is padding.

ALFRED's segments run from 1 to 40 actions and most are short (on a 300-demo run, 60% of pi_E's segments
have fewer than 5 actions), so a batch drawn at random is padded to several times its real length. The
remedy is the usual one (fairseq's and torchtext's bucket iterators): shuffle, sort within pools of
`pool_batches` batches, cut the pools into batches, shuffle the batches. Every example is still seen once
an epoch, the batch order is random, and the draw is a function of the generator alone (a resumed or
sharded run makes the same batches).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


def random_batches(n: int, batch_size: int, gen: torch.Generator) -> list[list[int]]:
    """Batches of a random permutation of range(n)."""
    order = torch.randperm(n, generator=gen).tolist()
    return [order[i : i + batch_size] for i in range(0, n, batch_size)]


def bucketed_batches(sizes: Sequence[int], batch_size: int, gen: torch.Generator,
                     pool_batches: int = 50) -> list[list[int]]:
    """Batches of indices into `sizes` whose members have similar sizes, in random order.

    A random permutation is cut into pools of `pool_batches * batch_size` indices; each pool is sorted by
    size (stable, so equal sizes keep the random order) and cut into batches; the batches of all pools are
    then shuffled. The last batch of a pool may be smaller than `batch_size`.
    """
    if batch_size < 1 or pool_batches < 1:
        raise ValueError(f"batch_size and pool_batches must be >= 1, got {batch_size}, {pool_batches}")
    order = torch.randperm(len(sizes), generator=gen).tolist()
    pool = batch_size * pool_batches
    batches: list[list[int]] = []
    for p in range(0, len(order), pool):
        chunk = sorted(order[p : p + pool], key=lambda i: sizes[i])
        batches += [chunk[i : i + batch_size] for i in range(0, len(chunk), batch_size)]
    perm = torch.randperm(len(batches), generator=gen).tolist()
    return [batches[i] for i in perm]


def padded_fraction(sizes: Sequence[int], batches: Sequence[Sequence[int]]) -> float:
    """Fraction of the padded positions (batch size x longest member, summed) that are padding."""
    padded = sum(len(b) * max(sizes[i] for i in b) for b in batches if b)
    return 1.0 - sum(sizes) / padded if padded else 0.0
