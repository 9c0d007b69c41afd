"""Backbones and tokenizers by config (``BackboneConfig.kind``: ``tiny``, ``minilm``, ``hf:PATH``)."""

from __future__ import annotations

from pathlib import Path

from torch import nn

from sl3.errors import UsageError
from sl3.models.backbones.base import Backbone
from sl3.models.backbones.hf import HFSeq2SeqBackbone, MiniLMBackbone, offline_quiet, minilm_dir
from sl3.models.backbones.tiny import TinyBackbone
from sl3.models.config import BackboneConfig
from sl3.models.tokenizer import HFTokenizer, TextTokenizer, WordTokenizer


def build_tokenizer(cfg: BackboneConfig, texts=None) -> TextTokenizer:
    """The tokenizer a backbone kind uses: built from ``texts`` for tiny, loaded for the others."""
    cfg.validate()
    if cfg.kind == "tiny":
        if texts is None:
            raise UsageError("backbone 'tiny' needs training texts to build its word vocabulary")
        return WordTokenizer.build(texts, cfg.vocab_min_count, cfg.vocab_max_size)
    from transformers import AutoConfig, AutoTokenizer

    path = str(minilm_dir()) if cfg.kind == "minilm" else cfg.kind[3:]
    with offline_quiet():
        tok = AutoTokenizer.from_pretrained(path)
        start = None
        if cfg.kind != "minilm":
            start = AutoConfig.from_pretrained(path).decoder_start_token_id
    return HFTokenizer(tok, decoder_start_id=start)


def build_backbone(cfg: BackboneConfig, tokenizer: TextTokenizer, saved_dir: Path | None = None) -> Backbone:
    """Build the backbone ``cfg`` names; with ``saved_dir`` rebuild only its structure (weights come later)."""
    cfg.validate()
    if cfg.kind == "tiny":
        return TinyBackbone(cfg, tokenizer.vocab_size, tokenizer.pad_id)
    if cfg.kind == "minilm":
        return MiniLMBackbone.from_structure(saved_dir) if saved_dir else MiniLMBackbone.create(cfg.pretrained)
    if saved_dir:
        return HFSeq2SeqBackbone.from_structure(saved_dir)
    return HFSeq2SeqBackbone.create(cfg.kind[3:], cfg.pretrained)


def count_parameters(module: nn.Module) -> int:
    """Distinct parameters (shared tensors counted once)."""
    seen: dict[int, int] = {}
    for p in module.parameters():
        seen[id(p)] = p.numel()
    return sum(seen.values())
