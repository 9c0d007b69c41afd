"""Length-bucketed batches: every example once an epoch, reproducible, and far less padding than random."""

from __future__ import annotations

import random

import pytest
import torch

from sl3.train.batching import bucketed_batches, padded_fraction, random_batches


def _sizes(n: int = 1000, seed: int = 0) -> list[int]:
    rng = random.Random(seed)  # like ALFRED's segments: mostly short, a long tail to 40
    return [min(40, 1 + int(rng.expovariate(1 / 6))) for _ in range(n)]


def test_every_example_once_and_batch_sizes_bounded():
    sizes = _sizes()
    batches = bucketed_batches(sizes, 32, torch.Generator().manual_seed(1), pool_batches=5)
    flat = [i for b in batches for i in b]
    assert sorted(flat) == list(range(len(sizes)))
    assert all(1 <= len(b) <= 32 for b in batches)


def test_same_generator_seed_same_batches_and_new_seed_new_order():
    sizes = _sizes()
    a = bucketed_batches(sizes, 16, torch.Generator().manual_seed(3))
    b = bucketed_batches(sizes, 16, torch.Generator().manual_seed(3))
    c = bucketed_batches(sizes, 16, torch.Generator().manual_seed(4))
    assert a == b
    assert a != c


def test_bucketing_pads_much_less_than_random_batches():
    sizes = _sizes()
    gen = torch.Generator().manual_seed(0)
    rand = padded_fraction(sizes, random_batches(len(sizes), 32, gen))
    buck = padded_fraction(sizes, bucketed_batches(sizes, 32, gen))
    assert rand > 0.5  # most of a random batch is padding on such sizes
    assert buck < 0.1


def test_random_batches_are_the_permutation_cut_in_order():
    # the path of runs trained before bucketing: the same draws as the code it replaced
    gen_a, gen_b = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    order = torch.randperm(70, generator=gen_b).tolist()
    assert random_batches(70, 32, gen_a) == [order[0:32], order[32:64], order[64:70]]


def test_bad_batch_size_is_refused():
    with pytest.raises(ValueError, match="batch_size"):
        bucketed_batches([1, 2], 0, torch.Generator())
