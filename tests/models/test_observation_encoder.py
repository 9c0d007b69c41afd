"""The packed observation encoder (MLP on visible objects only) against the dense reference it replaced."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from sl3.models.executor.observation_encoder import ObservationEncoder


def dense_reference(enc: ObservationEncoder, feats: torch.Tensor, mask: torch.Tensor, state: torch.Tensor):
    """The MLP on every slot, padded ones included, then masked mean and max (the pre-packing code)."""
    h = nn.functional.relu(enc.obj(feats))
    m = mask[..., None]
    mean = (h * m).sum(1) / m.sum(1).clamp(min=1)
    mx = h.masked_fill(~m, float("-inf")).max(1).values
    mx = torch.where(m.any(1), mx, torch.zeros_like(mx))
    return enc.out(torch.cat([mean, mx, enc.state(state)], dim=-1))


def test_packed_matches_dense_values_and_gradients():
    torch.manual_seed(0)
    enc = ObservationEncoder(obs_dim=9, state_dim=5, hidden=16, d_model=8)
    nn.init.normal_(enc.out.weight)  # the small initial scale would hide differences
    feats = torch.randn(6, 7, 9, requires_grad=True)
    mask = torch.rand(6, 7) < 0.4
    mask[2] = False  # a step with nothing visible pools to zeros
    state = torch.randn(6, 5)
    got = enc(feats, mask, state)
    want = dense_reference(enc, feats, mask, state)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    g_got = torch.autograd.grad(got.square().sum(), list(enc.parameters()) + [feats])
    g_want = torch.autograd.grad(want.square().sum(), list(enc.parameters()) + [feats])
    for a, b in zip(g_got, g_want):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    # a padded slot's features never matter
    torch.testing.assert_close(g_got[-1][~mask], torch.zeros_like(g_got[-1][~mask]))


def masked_named_reference(h: torch.Tensor, named: torch.Tensor) -> list[torch.Tensor]:
    """Goal match's pools as first written: the unnamed slots masked to -inf before the max."""
    count = named.sum(1, keepdim=True)
    mean = (h * named[..., None]).sum(1) / count.clamp(min=1)
    mx = h.masked_fill(~named[..., None], float("-inf")).max(1).values
    return [mean, torch.where(count > 0, mx, torch.zeros_like(mx)), (count > 0).to(h.dtype)]


def test_the_unmasked_max_pools_equal_the_masked_ones_values_and_gradients():
    """The hiddens are >= 0 and the empty slots 0, so a plain max is the masked max: the same values, and the
    same gradients of every weight (exactly: the encoder's own pools, against the masked reference)."""
    torch.manual_seed(1)
    enc = ObservationEncoder(obs_dim=9, state_dim=5, hidden=16, d_model=8, match=True)
    nn.init.normal_(enc.out.weight)
    feats = torch.randn(6, 7, 9)
    feats[..., 0] = (torch.rand(6, 7) < 0.3).float()  # column 0: the named class
    mask = torch.rand(6, 7) < 0.5
    mask[2] = False
    state = torch.randn(6, 5)
    query = torch.zeros(1, 9)
    query[0, 0] = 1.0
    pooled, h, m, st = enc.encode(feats, mask, state)
    named = m & (feats[..., 0] > 0.5)
    assert named.any() and (~named.any(1)).any()  # some steps name an object, some none
    mx = h.masked_fill(~m[..., None], float("-inf")).max(1).values
    want = [pooled[0], torch.where(m.any(1, keepdim=True), mx, torch.zeros_like(mx))] + \
        masked_named_reference(h, named) + st
    got = pooled + enc.named_pool(feats, h, m, query) + st
    for a, b in zip(got, want):
        assert torch.equal(a, b)
    loss_got = enc.out(torch.cat(got, -1)).square().sum()
    loss_want = enc.out(torch.cat(want, -1)).square().sum()
    for a, b in zip(torch.autograd.grad(loss_got, list(enc.parameters()), retain_graph=True),
                    torch.autograd.grad(loss_want, list(enc.parameters()))):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6)


def test_goal_match_pools_the_rows_the_description_names():
    torch.manual_seed(2)
    enc = ObservationEncoder(obs_dim=9, state_dim=5, hidden=16, d_model=8, match=True)
    nn.init.normal_(enc.out.weight)
    feats, state = torch.randn(6, 7, 9), torch.randn(6, 5)
    feats[..., :3] = (torch.rand(6, 7, 3) < 0.3).float()  # three one-hot-like class columns
    mask = torch.rand(6, 7) < 0.6
    mask[2] = False
    queries = torch.zeros(3, 9)
    queries[0, 0] = 1.0  # names class 0
    queries[1, [1, 2]] = 1.0  # names a word meaning class 1 or 2
    # queries[2]: names nothing
    h = nn.functional.relu(enc.obj(feats)) * mask[..., None]
    m = mask[..., None]
    base = [h.sum(1) / m.sum(1).clamp(min=1),
            torch.where(m.any(1), h.masked_fill(~m, float("-inf")).max(1).values, torch.zeros(6, 16))]
    for j, q in enumerate(queries):
        mean, mx, flag = torch.zeros(6, 16), torch.zeros(6, 16), torch.zeros(6, 1)
        for n in range(6):
            rows = [k for k in range(7) if mask[n, k] and any(feats[n, k, c] > 0.5 for c in torch.nonzero(q).flatten())]
            if rows:
                mean[n] = sum(h[n, k] for k in rows) / len(rows)
                mx[n] = torch.stack([h[n, k] for k in rows]).max(0).values
                flag[n] = 1.0
        want = enc.out(torch.cat(base + [mean, mx, flag, enc.state(state)], dim=-1))
        torch.testing.assert_close(enc(feats, mask, state, q[None]), want, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(enc.forward_queries(feats, mask, state, queries)[j], want, rtol=1e-5, atol=1e-5)
        if j < 2:
            assert flag.sum() > 0  # the draw lists a named object at some step
    # a description naming nothing sees no object through the match
    assert not torch.allclose(enc(feats, mask, state, queries[:1]), enc(feats, mask, state, queries[2:]))
    with pytest.raises(ValueError, match="query"):
        enc(feats, mask, state)
