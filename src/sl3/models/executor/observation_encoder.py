"""How observations enter the executor (paper section 4, "Modeling details"; Appendix C).

The paper projects ResNet features of the current frame to the token width and feeds them to the
decoder. Our observations are a padded set of visible objects plus agent state features
(`sl3.interface.Observations`), so one step's observation is pooled over its visible objects first.

Goal match (`model.goal_match`, off by default): the pooled vector also gains the mean and max of the
objects the description *names*, by the domain's reading of its words (`ActionLanguage.named_object_columns`:
"go to the fridge" names every Fridge row, "the lamp" a desk or a floor lamp), and a flag that one is listed:
the mean and max pools alone cannot tell which of the 40 objects the step is about. The weights are fixed by
the words, not learned: an attention pool with the description as its query did not learn to pick the step's
object at the quick scale (teacher-forced turns stayed near chance).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ObservationEncoder(nn.Module):
    """Per-object MLP (F -> h -> h), masked mean and masked max over the visible objects, a linear state
    projection (S -> h), and a linear map of the concatenation (3h) to d_model. With ``match`` (goal match)
    each step also takes a query of F column weights w: the rows k with obs_feats[k] . w > 0.5 are the named
    objects, whose hiddens' mean and max and an any-named flag join the concatenation (2h + 1 more).

    ``obs_dim`` = 0 or ``state_dim`` = 0 leaves that input out; with both 0 the encoder has no parameters
    and embeds every step as an empty vector.
    """

    def __init__(self, obs_dim: int, state_dim: int, hidden: int, d_model: int, match: bool = False):
        super().__init__()
        self.obs_dim, self.state_dim = obs_dim, state_dim
        parts = 0
        if obs_dim:
            self.obj = nn.Sequential(nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
            parts += 2 * hidden
        self.match = bool(match and obs_dim)
        if self.match:
            parts += 2 * hidden + 1
        if state_dim:
            self.state = nn.Linear(state_dim, hidden)
            parts += hidden
        self.out = nn.Linear(parts, d_model) if parts else None
        if self.out is not None:
            # Small initial scale: a pretrained decoder first sees its inputs barely perturbed.
            nn.init.normal_(self.out.weight, std=0.02)
            nn.init.zeros_(self.out.bias)

    def forward(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor, query: Tensor | None = None
                ) -> Tensor:
        """obs_feats (N, K, F), obs_mask (N, K) bool, state_feats (N, S) -> (N, d_model), or (N, 0) when the
        encoder has no inputs. A step with no visible object pools to zeros. ``query`` (N or 1, F): the goal
        match's column weights, required exactly when the encoder has goal match."""
        if self.out is None:
            return obs_feats.new_zeros((obs_feats.shape[0], 0))
        if (query is None) != (self.query_width == 0):
            raise ValueError("a query is needed exactly when the encoder has goal match")
        pooled, h, m, state = self.encode(obs_feats, obs_mask, state_feats)
        goal = self.goal_parts(obs_feats, h, m, query) if query is not None else []
        return self.out(torch.cat(pooled + goal + state, dim=-1))

    @property
    def query_width(self) -> int:
        """Width of one step's query: F match weights with goal match, else 0 (no query)."""
        return self.obs_dim if self.match else 0

    def goal_parts(self, obs_feats: Tensor, h: Tensor, m: Tensor, query: Tensor) -> list[Tensor]:
        """The query's parts of the concatenation: named mean, named max (N, hid) each, any-named flag
        (N, 1); ``query`` (N or 1, F)."""
        return self.named_pool(obs_feats, h, m, query) if self.match else []

    def forward_queries(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor, queries: Tensor) -> Tensor:
        """The N steps under each of M queries (M, query_width) -> (M, N, d_model), the objects
        encoded once (the DP scores one demonstration's steps under all its descriptions)."""
        assert self.out is not None and self.query_width
        pooled, h, m, state = self.encode(obs_feats, obs_mask, state_feats)
        return torch.stack([self.out(torch.cat(pooled + self.goal_parts(obs_feats, h, m, q[None]) + state, dim=-1))
                            for q in queries])

    def encode(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor
               ) -> tuple[list[Tensor], Tensor, Tensor, list[Tensor]]:
        """The parts before the output map: [mean, max] pools (N, hid) each, the object hiddens (N, K, hid)
        and mask (N, K) the goal match reads, [state projection (N, hid)] (empty lists for absent inputs)."""
        n = obs_feats.shape[0]
        pooled: list[Tensor] = []
        m = obs_mask.bool()
        h = obs_feats.new_zeros((*m.shape, 0))
        if self.obs_dim:
            # The MLP runs on the visible objects only, packed: about 10 of the 40 slots are filled in ALFRED
            # (measured on train), and the padded slots never reach the pooled output.
            # Scattered back by index, not by mask: the same values and gradients, and masked_scatter's
            # backward (a masked_select of the whole padded gradient) was a fifth of a pi_E training step.
            where = m.reshape(-1).nonzero().squeeze(1)
            visible = nn.functional.relu(self.obj(obs_feats.reshape(-1, obs_feats.shape[-1]).index_select(0, where).float()))
            h = visible.new_zeros((m.numel(), visible.shape[-1])).index_copy(0, where, visible).reshape(*m.shape, -1)
            count = m.sum(1, keepdim=True).clamp(min=1)
            pooled.append(h.sum(1) / count)
            # The hiddens are >= 0 (a ReLU) and the empty slots 0, so the plain max is the max over the visible
            # objects, and 0 for a step that shows none; masking the slots to -inf first cost a sixth of a step.
            pooled.append(h.max(1).values if h.shape[1] else h.new_zeros((n, h.shape[-1])))
        state = [self.state(state_feats.float())] if self.state_dim else []
        return pooled, h, m, state

    def named_pool(self, obs_feats: Tensor, h: Tensor, m: Tensor, weights: Tensor) -> list[Tensor]:
        """Goal match: obs_feats (N, K, F), object hiddens h (N, K, hid), mask m (N, K), column weights
        (N or 1, F) -> [mean (N, hid), max (N, hid), flag (N, 1)] over the rows the weights mark; zeros and
        flag 0 for a step that lists none of them."""
        named = m & (torch.einsum("nkf,nf->nk", obs_feats.float(), weights.float().expand(h.shape[0], -1)) > 0.5)
        count = named.sum(1, keepdim=True)
        kept = h * named[..., None]
        mean = kept.sum(1) / count.clamp(min=1)
        # >= 0 hiddens (`encode`): the max of the named ones, 0 where none is named
        mx = kept.max(1).values if h.shape[1] else h.new_zeros(mean.shape)
        return [mean, mx, (count > 0).to(h.dtype)]
