"""The backbone interface: an encoder-decoder that the controller, executor and proposal model share.

``Backbone`` (an ``nn.Module``):
- ``d_model``, ``vocab_size`` (size of ``lm_logits``' last axis);
- ``embed_tokens(ids (B, T)) -> (B, T, d_model)``: the decoder's input token embeddings;
- ``encode(input_ids (B, S), attention_mask (B, S), extra_embeds (B, E, d)?, extra_mask (B, E)?) -> Memory``:
  extra input embeddings are appended after the token embeddings;
- ``decode(memory, inputs_embeds (B, T, d) | input_ids (B, T), cache=None, use_cache=False)
  -> (hidden (B, T, d_model), cache)``: causal decoder; positions continue after the cached ones;
  decoder sequences are right-padded (the causal mask makes padding after a position irrelevant to it);
- ``lm_logits(hidden (..., d)) -> (..., vocab_size)``.

Caches are opaque. The tiny backbone's caches are immutable; Hugging Face caches are updated in place,
so a cache must not be reused once it has been passed to ``decode``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn


@dataclass
class Memory:
    """Encoder output: hidden (B, S, d_model) and mask (B, S) bool (True = real position). Models that keep
    more per source sequence subclass it with more fields, each a (B, ...) tensor or None."""

    hidden: Tensor
    mask: Tensor

    def index_select(self, index: Tensor) -> Memory:
        """The rows ``index`` (N,) of the batch of every tensor field (hidden (N, S, d_model), mask (N, S),
        a subclass's own), as the same class; None fields stay None."""
        return replace(self, **{f.name: getattr(self, f.name).index_select(0, index) for f in fields(self)
                                if getattr(self, f.name) is not None})


class Backbone(nn.Module):
    d_model: int
    vocab_size: int

    def embed_tokens(self, ids: Tensor) -> Tensor:
        raise NotImplementedError

    def encode(
        self,
        input_ids: Tensor,
        attention_mask: Tensor,
        extra_embeds: Tensor | None = None,
        extra_mask: Tensor | None = None,
    ) -> Memory:
        raise NotImplementedError

    def decode(
        self,
        memory: Memory,
        inputs_embeds: Tensor | None = None,
        input_ids: Tensor | None = None,
        cache: Any = None,
        use_cache: bool = False,
    ) -> tuple[Tensor, Any]:
        raise NotImplementedError

    def lm_logits(self, hidden: Tensor) -> Tensor:
        raise NotImplementedError

    def save_structure(self, directory: Path) -> None:
        """Write what from_structure needs to rebuild the architecture without pretrained weights."""

    @staticmethod
    def _inputs(
        embed,
        input_ids: Tensor,
        attention_mask: Tensor,
        extra_embeds: Tensor | None,
        extra_mask: Tensor | None,
    ) -> tuple[Tensor, Tensor]:
        x = embed(input_ids)
        mask = attention_mask.bool()
        if extra_embeds is not None:
            if extra_mask is None:
                extra_mask = torch.ones(extra_embeds.shape[:2], dtype=torch.bool, device=extra_embeds.device)
            x = torch.cat([x, extra_embeds.to(x.dtype)], dim=1)
            mask = torch.cat([mask, extra_mask.bool()], dim=1)
        return x, mask

    def _decoder_inputs(self, inputs_embeds: Tensor | None, input_ids: Tensor | None) -> Tensor:
        if (inputs_embeds is None) == (input_ids is None):
            raise ValueError("decode: pass exactly one of inputs_embeds and input_ids")
        return self.embed_tokens(input_ids) if inputs_embeds is None else inputs_embeds
