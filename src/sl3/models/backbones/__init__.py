"""Encoder-decoder backbones behind one interface (docs/design.md §4; paper section 4 "Modeling details").

- `base`: the interface (``Backbone``, ``Memory``; shapes documented there);
- `tiny`: ``TinyBackbone`` (from scratch, word-level tokenizer, immutable ``TinyCache``);
- `hf`: ``MiniLMBackbone`` (BERT encoder + BERT decoder with new cross-attention, both from
  all-MiniLM-L6-v2, embeddings shared between the two sides as in T5) and ``HFSeq2SeqBackbone``
  (AutoModelForSeq2SeqLM from a local path);
- `factory`: ``build_tokenizer`` / ``build_backbone`` by ``BackboneConfig.kind``, ``count_parameters``.
"""

from sl3.models.backbones.base import Backbone, Memory
from sl3.models.backbones.factory import build_backbone, build_tokenizer, count_parameters
from sl3.models.backbones.hf import MINILM_PACKAGE, STRUCTURE_DIR, HFSeq2SeqBackbone, MiniLMBackbone, minilm_dir
from sl3.models.backbones.tiny import TinyBackbone, TinyCache

__all__ = [
    "MINILM_PACKAGE",
    "STRUCTURE_DIR",
    "Backbone",
    "HFSeq2SeqBackbone",
    "Memory",
    "MiniLMBackbone",
    "TinyBackbone",
    "TinyCache",
    "build_backbone",
    "build_tokenizer",
    "count_parameters",
    "minilm_dir",
]
