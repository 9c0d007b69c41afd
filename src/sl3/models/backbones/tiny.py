"""The tiny backbone: a small pre-LN encoder-decoder transformer trained from scratch (docs/models.md).

Its decoder has its own key/value cache (torch's ``TransformerDecoder`` has none); caches are immutable
(`TinyCache`), so a rollout state can be forked without copying. The encoder is
``torch.nn.TransformerEncoder``; the output layer is tied to the token embeddings.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sl3.errors import UsageError
from sl3.models.backbones.base import Backbone, Memory
from sl3.models.config import BackboneConfig


class _Attention(nn.Module):
    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.h, self.dh, self.dropout = heads, d // heads, dropout
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.o = nn.Linear(d, d)

    def keys_values(self, x: Tensor) -> tuple[Tensor, Tensor]:
        b, t, _ = x.shape
        k, v = self.kv(x).view(b, t, 2, self.h, self.dh).permute(2, 0, 3, 1, 4)
        return k, v

    def forward(self, x: Tensor, k: Tensor, v: Tensor, mask: Tensor | None, causal: bool = False) -> Tensor:
        b, t, d = x.shape
        q = self.q(x).view(b, t, self.h, self.dh).transpose(1, 2)
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0, is_causal=causal
        )
        return self.o(y.transpose(1, 2).reshape(b, t, d))


class _DecoderLayer(nn.Module):
    """Pre-LN decoder layer with a key/value cache (torch.nn.TransformerDecoderLayer has none)."""

    def __init__(self, d: int, heads: int, d_ff: int, dropout: float):
        super().__init__()
        self.ln1, self.ln2, self.ln3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.self_attn = _Attention(d, heads, dropout)
        self.cross_attn = _Attention(d, heads, dropout)
        self.ff = nn.Sequential(nn.Linear(d, d_ff), nn.GELU(), nn.Dropout(dropout), nn.Linear(d_ff, d))
        self.drop = nn.Dropout(dropout)

    def forward(
        self, x: Tensor, past: tuple[Tensor, Tensor] | None, cross: tuple[Tensor, Tensor], mem_mask: Tensor
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        h = self.ln1(x)
        k, v = self.self_attn.keys_values(h)
        p = 0
        if past is not None:
            p = past[0].shape[2]
            k, v = torch.cat([past[0], k], dim=2), torch.cat([past[1], v], dim=2)
        t = x.shape[1]
        if p == 0 or t == 1:
            x = x + self.drop(self.self_attn(h, k, v, None, causal=(p == 0 and t > 1)))
        else:
            causal = torch.arange(p + t, device=x.device)[None, :] <= (p + torch.arange(t, device=x.device))[:, None]
            x = x + self.drop(self.self_attn(h, k, v, causal))
        x = x + self.drop(self.cross_attn(self.ln2(x), cross[0], cross[1], mem_mask))
        x = x + self.drop(self.ff(self.ln3(x)))
        return x, (k, v)


@dataclass(frozen=True)
class TinyCache:
    """Per decoder layer: self-attention keys/values so far and the cross-attention keys/values."""

    self_kv: tuple[tuple[Tensor, Tensor], ...]
    cross_kv: tuple[tuple[Tensor, Tensor], ...]
    length: int


class TinyBackbone(Backbone):
    """Small pre-LN encoder-decoder transformer (Vaswani et al.), learned positions, tied output layer."""

    def __init__(self, cfg: BackboneConfig, vocab_size: int, pad_id: int):
        super().__init__()
        d = cfg.d_model
        self.d_model, self.vocab_size, self.max_positions = d, vocab_size, cfg.max_positions
        self.tok = nn.Embedding(vocab_size, d, padding_idx=pad_id)
        nn.init.normal_(self.tok.weight, std=d**-0.5)
        with torch.no_grad():
            self.tok.weight[pad_id].zero_()
        self.enc_pos = nn.Embedding(cfg.max_positions, d)
        self.dec_pos = nn.Embedding(cfg.max_positions, d)
        nn.init.normal_(self.enc_pos.weight, std=0.02)
        nn.init.normal_(self.dec_pos.weight, std=0.02)
        layer = nn.TransformerEncoderLayer(
            d, cfg.n_heads, cfg.d_ff, cfg.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(
            layer, cfg.n_encoder_layers, norm=nn.LayerNorm(d), enable_nested_tensor=False
        )
        self.layers = nn.ModuleList(
            _DecoderLayer(d, cfg.n_heads, cfg.d_ff, cfg.dropout) for _ in range(cfg.n_decoder_layers)
        )
        self.dec_norm = nn.LayerNorm(d)
        self.drop = nn.Dropout(cfg.dropout)

    def embed_tokens(self, ids: Tensor) -> Tensor:
        return self.tok(ids)

    def encode(self, input_ids, attention_mask, extra_embeds=None, extra_mask=None) -> Memory:
        x, mask = self._inputs(self.tok, input_ids, attention_mask, extra_embeds, extra_mask)
        if x.shape[1] > self.max_positions:
            raise UsageError(f"tiny backbone: source length {x.shape[1]} > max_positions {self.max_positions}")
        x = self.drop(x + self.enc_pos(torch.arange(x.shape[1], device=x.device))[None])
        return Memory(self.encoder(x, src_key_padding_mask=~mask), mask)

    def decode(self, memory, inputs_embeds=None, input_ids=None, cache=None, use_cache=False):
        x = self._decoder_inputs(inputs_embeds, input_ids)
        p = 0 if cache is None else cache.length
        t = x.shape[1]
        if p + t > self.max_positions:
            raise UsageError(f"tiny backbone: decoder length {p + t} > max_positions {self.max_positions}")
        x = self.drop(x + self.dec_pos(torch.arange(p, p + t, device=x.device))[None])
        mem_mask = memory.mask[:, None, None, :]
        if cache is None:
            cross = tuple(layer.cross_attn.keys_values(memory.hidden) for layer in self.layers)
        else:
            cross = cache.cross_kv
        new_kv = []
        for i, layer in enumerate(self.layers):
            x, kv = layer(x, None if cache is None else cache.self_kv[i], cross[i], mem_mask)
            new_kv.append(kv)
        hidden = self.dec_norm(x)
        return hidden, (TinyCache(tuple(new_kv), cross, p + t) if use_cache else None)

    def lm_logits(self, hidden: Tensor) -> Tensor:
        return hidden @ self.tok.weight.t()
