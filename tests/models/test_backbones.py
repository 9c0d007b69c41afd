"""Backbones: MiniLM really loaded offline, incremental decoding equals full decoding for each kind."""

from __future__ import annotations

import socket

import pytest
import torch
from safetensors.torch import load_file

from sl3.models.backbones import MiniLMBackbone, build_backbone, build_tokenizer, minilm_dir
from sl3.models.config import BackboneConfig

SENTENCE = "Put a chilled apple in the sink."


@pytest.fixture(scope="module")
def minilm():
    """Built with every socket connection refused: loading must not touch the network."""

    def refuse(*args, **kwargs):
        raise OSError("network access attempted while loading minilm")

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HF_HUB_OFFLINE", "1")
        mp.setattr(socket.socket, "connect", refuse)
        mp.setattr(socket, "create_connection", refuse)
        bb = MiniLMBackbone.create(pretrained=True).eval()
        build_tokenizer(BackboneConfig(kind="minilm"))
    return bb


def test_minilm_encoder_matches_sentence_transformer(minilm, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    from sentence_transformers import SentenceTransformer

    st = SentenceTransformer(str(minilm_dir()), device="cpu")
    ref = st.encode(SENTENCE, output_value="token_embeddings", convert_to_tensor=True)
    tok = build_tokenizer(BackboneConfig(kind="minilm"))
    ids = torch.tensor([tok.encode_source(SENTENCE, 128)])
    with torch.no_grad():
        mem = minilm.encode(ids, torch.ones_like(ids, dtype=torch.bool))
    assert mem.hidden.shape[1] == ref.shape[0]
    torch.testing.assert_close(mem.hidden[0], ref.float(), atol=1e-5, rtol=1e-4)


def test_minilm_decoder_warm_started_and_shared_embeddings(minilm):
    ckpt = load_file(str(minilm_dir() / "model.safetensors"))
    key = next(k for k in ckpt if k.endswith("encoder.layer.3.attention.self.query.weight"))
    dec_q = minilm.decoder.bert.encoder.layer[3].attention.self.query.weight
    torch.testing.assert_close(dec_q, ckpt[key], atol=0, rtol=0)
    emb = minilm.encoder.embeddings.word_embeddings.weight
    assert minilm.decoder.bert.embeddings.word_embeddings.weight is emb
    assert minilm.decoder.cls.predictions.decoder.weight is emb
    random = MiniLMBackbone.create(pretrained=False)
    assert not torch.equal(random.decoder.bert.encoder.layer[3].attention.self.query.weight, ckpt[key])


def _backbone(kind: str):
    cfg = BackboneConfig(kind=kind, pretrained=kind != "tiny")
    tok = build_tokenizer(cfg, ["put the apple in the fridge", "go to the sink"] if kind == "tiny" else None)
    torch.manual_seed(0)
    return build_backbone(cfg, tok).eval(), tok


@pytest.mark.parametrize("kind", ["tiny", "minilm", "t5"])
def test_incremental_decoding_equals_full(kind, t5_dir):
    bb, tok = _backbone(f"hf:{t5_dir}" if kind == "t5" else kind)
    g = torch.Generator().manual_seed(1)
    src = torch.randint(4, min(tok.vocab_size, 2000), (2, 7), generator=g)
    mask = torch.ones_like(src, dtype=torch.bool)
    mask[1, 5:] = False
    extra = torch.randn(2, 2, bb.d_model, generator=g) * 0.1
    x = torch.randn(2, 6, bb.d_model, generator=g) * 0.1
    with torch.no_grad():
        mem = bb.encode(src, mask, extra_embeds=extra)
        full, _ = bb.decode(mem, inputs_embeds=x)
        cache, parts = None, []
        for lo, hi in [(0, 1), (1, 4), (4, 5), (5, 6)]:
            h, cache = bb.decode(mem, inputs_embeds=x[:, lo:hi], cache=cache, use_cache=True)
            parts.append(h)
    assert mem.hidden.shape == (2, 9, bb.d_model)
    torch.testing.assert_close(torch.cat(parts, dim=1), full, atol=1e-5, rtol=1e-4)
    assert bb.lm_logits(full).shape == (2, 6, bb.vocab_size)


def test_memory_rows_select_every_field_of_a_subclass() -> None:
    from sl3.models.backbones.base import Memory
    from sl3.models.executor.model import DescriptionMemory

    h, m, named = torch.arange(24.0).view(3, 4, 2), torch.tensor([[1, 1, 0, 0]] * 3).bool(), torch.eye(3)
    idx = torch.tensor([2, 0])
    got = DescriptionMemory(h, m, named).index_select(idx)
    assert type(got) is DescriptionMemory
    assert torch.equal(got.hidden, h[[2, 0]]) and torch.equal(got.mask, m[[2, 0]]) and torch.equal(got.named, named[[2, 0]])
    plain = DescriptionMemory(h, m).index_select(idx)  # no goal match: named stays absent
    assert plain.named is None and torch.equal(plain.hidden, h[[2, 0]])
    assert type(Memory(h, m).index_select(idx)) is Memory
