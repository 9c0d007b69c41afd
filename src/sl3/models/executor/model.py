"""The executor's network and its teacher-forced likelihood (paper eq. 1, section 4, Appendix C).

``ExecutorModel`` holds the parts that have weights or vocabularies: the tokenizer and backbone, the action
codec (compact: its own action embedding and output layer), and the observation encoder; it is what gets
saved. It computes log pi_E(a_1..a_l, STOP | tau, o) of whole segments in one causal decoder pass, the
training objective. Scoring for the DP (`scoring`) and decoding (`decoding`) are built on it.

Decoder layout of a segment a_1..a_l (one row; o_t = embedding of the observation before action t):
    input : <bos>+o_1  a_1 tokens ... (last token of a_1)+o_2 ... (last token of a_l)+o_{l+1}
    target: a_1 tokens          a_2 tokens ...                          STOP
A segment of l actions uses l + 1 observations; when only l are given the last one is reused for STOP.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from sl3.interface.actions import ActionLanguage, ActionSpec
from sl3.interface.observations import Observations
from sl3.errors import UsageError
from sl3.models.actions import (
    STOP_TEXT,
    ActionCodec,
    ActionVocab,
    CompactActionCodec,
    TextActionCodec,
    step_text,
    vocabulary_step_texts,
)
from sl3.models.backbones import Memory, build_backbone, build_tokenizer
from sl3.models.config import ExecutorConfig
from sl3.models.executor.observation_encoder import ObservationEncoder
from sl3.models.io import Saveable
from sl3.models.seq2seq import pad_batch
from sl3.models.tokenizer import TextTokenizer

StepTokens = tuple[int, ...]


@dataclass
class DescriptionMemory(Memory):
    """The descriptions' encoder memory (hidden (B, S, d_model), mask (B, S)) with goal match's column
    weights ``named`` (B, F): per description, 1 at the object-row columns that mark an object it names.
    Kept here, not on the backbone's Memory, because only the executor's observation encoder reads it."""

    named: Tensor | None = None  # Memory.index_select selects its rows with the others'


class ExecutorModel(Saveable):
    """pi_E's network: description encoder, decoder over action steps, observation embeddings."""

    config_class = ExecutorConfig
    config: ExecutorConfig

    def __init__(
        self,
        config: ExecutorConfig,
        tokenizer: TextTokenizer | None = None,
        texts: Iterable[str] | None = None,
        specs: Iterable[ActionSpec] = (),
        action_vocab: ActionVocab | None = None,
        *,
        language: ActionLanguage,
        _saved_dir: Path | None = None,
    ):
        """``texts`` (descriptions) and ``specs`` (actions seen in training) build the tiny backbone's word
        vocabulary, which always holds every word of ``language``; ``specs`` (or ``action_vocab``) also
        build the compact action vocabulary. ``language`` writes and parses action text (the domain's)."""
        super().__init__()
        config.validate()
        self.config = config
        self.language = language
        specs = list(specs)
        if tokenizer is None:
            if texts is not None:
                texts = (
                    list(texts)
                    + [step_text(language, s) for s in specs]
                    + vocabulary_step_texts(language)
                    + [STOP_TEXT]
                )
            tokenizer = build_tokenizer(config.backbone, texts)
        self.tokenizer = tokenizer
        self.backbone = build_backbone(config.backbone, tokenizer, _saved_dir)
        d = self.backbone.d_model
        self.codec: ActionCodec
        if config.action_mode == "compact":
            vocab = action_vocab if action_vocab is not None else ActionVocab(specs)
            self.codec = CompactActionCodec(vocab)
            self.action_embed = nn.Embedding(len(vocab), d)
            self.action_head = nn.Linear(d, len(vocab))
            if _saved_dir is None:
                self._warm_start_actions(vocab)
        else:
            self.codec = TextActionCodec(tokenizer, language)
        self.obs_encoder = ObservationEncoder(config.obs_dim, config.state_dim, config.obs_hidden, d,
                                              match=config.goal_match)
        if self.obs_encoder.match and not hasattr(language, "named_object_columns"):
            raise UsageError(f"goal match needs the domain's ActionLanguage to say which object-row columns a "
                             f"description names (named_object_columns); {type(language).__name__} does not")

    @torch.no_grad()
    def _warm_start_actions(self, vocab: ActionVocab) -> None:
        # Start each compact action from the mean embedding of its words, so a pretrained backbone's
        # knowledge of "apple" or "fridge" carries over to the compact vocabulary.
        emb = self.action_embed.weight
        sample = self.backbone.embed_tokens(torch.arange(min(1000, self.tokenizer.vocab_size)))
        nn.init.normal_(emb, std=float(sample.std()) or 0.02)
        for i, spec in enumerate(vocab.specs):
            ids = self.tokenizer.encode(step_text(self.language, spec))[:-1]
            if ids:
                emb[i + vocab.N_SPECIAL] = self.backbone.embed_tokens(torch.tensor(ids)).mean(0)
        self.action_head.weight.copy_(emb)
        nn.init.zeros_(self.action_head.bias)

    @classmethod
    def _from_saved(cls, config, tokenizer, directory, **build):
        vocab = ActionVocab.load(directory) if config.action_mode == "compact" else None
        return cls(config, tokenizer=tokenizer, action_vocab=vocab, _saved_dir=directory, **build)

    def _save_extra(self, directory: Path) -> None:
        if isinstance(self.codec, CompactActionCodec):
            self.codec.vocab.save(directory)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # ------------------------------------------------------------------ pieces

    def encode_descriptions(self, descriptions: Sequence[str]) -> DescriptionMemory:
        """Encoder memory of the descriptions tau: hidden (B, S, d_model), mask (B, S), and goal match's
        column weights (B, F) when the encoder has goal match."""
        rows = [self.tokenizer.encode_source(t, self.config.max_description_len) for t in descriptions]
        ids, mask = pad_batch(rows, self.tokenizer.pad_id, self.device)
        memory = self.backbone.encode(ids, mask)
        named = self.named_columns(descriptions) if self.obs_encoder.match else None
        return DescriptionMemory(memory.hidden, memory.mask, named)

    def named_columns(self, descriptions: Sequence[str]) -> Tensor:
        """Goal match's column weights (B, F): 1 at the object-row columns that mark an object description b
        names, by the domain's reading (`named_object_columns`); a description naming none has all zeros."""
        out = torch.zeros((len(descriptions), self.config.obs_dim), device=self.device)
        for b, text in enumerate(descriptions):
            cols = list(self.language.named_object_columns(text))  # type: ignore[attr-defined]
            if any(not 0 <= c < self.config.obs_dim for c in cols):
                raise ValueError(f"{type(self.language).__name__}.named_object_columns({text!r}) = {cols}: "
                                 f"outside the {self.config.obs_dim} object-row columns")
            if cols:
                out[b, cols] = 1.0
        return out

    def embed_inputs(self, ids: Tensor) -> Tensor:
        """Decoder input embeddings of codec ids (B, T) -> (B, T, d_model)."""
        return self.action_embed(ids) if self.config.action_mode == "compact" else self.backbone.embed_tokens(ids)

    def logits(self, hidden: Tensor) -> Tensor:
        """Next-token logits over the codec's ids: hidden (..., d_model) -> (..., V)."""
        return self.action_head(hidden) if self.config.action_mode == "compact" else self.backbone.lm_logits(hidden)

    def goal_queries(self, memory: Memory) -> Tensor | None:
        """The observation encoder's query per description (B, F): the goal match's column weights
        (`memory.named`); None where the encoder has no goal match (off, or no object inputs)."""
        if not self.obs_encoder.match:
            return None
        named = memory.named if isinstance(memory, DescriptionMemory) else None
        assert named is not None, "goal match: the memory must come from encode_descriptions"
        return named.to(memory.hidden.dtype)

    def embed_observations(self, obs: Observations, queries: Tensor | None = None) -> Tensor:
        """(T, K, F), (T, K), (T, S) -> (T, d_model) (zeros when the config has no observation inputs);
        ``queries`` (T or 1, F): the goal match's (`goal_queries`), required exactly with it."""
        obs = obs.to(self.device)
        e = self.obs_encoder(obs.obs_feats, obs.obs_mask, obs.state_feats, queries)
        return e if e.shape[-1] else e.new_zeros((e.shape[0], self.backbone.d_model))

    def embed_step(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor, memory: Memory | None = None
                   ) -> Tensor:
        """One step's observation (K, F), (K,), (S,) -> (1, d_model); ``memory``: the description's (one row),
        which the goal match reads."""
        queries = self.goal_queries(memory) if memory is not None else None
        return self.embed_observations(Observations.stack([(obs_feats, obs_mask, state_feats)]), queries)

    # ------------------------------------------------------------------ teacher forcing

    def window_rows(
        self, windows: Sequence[Sequence[StepTokens]]
    ) -> tuple[list[list[int]], list[list[int]], list[list[int]]]:
        """Decoder inputs, targets and step-start positions of each window of action steps (the layout of
        the module docstring); starts[b] has len(windows[b]) + 1 entries, the last being STOP's position."""
        inputs, targets, starts = [], [], []
        for steps in windows:
            flat: list[int] = []
            st = []
            for toks in steps:
                st.append(len(flat))
                flat.extend(toks)
            st.append(len(flat))
            inputs.append([self.codec.bos_id] + flat)
            targets.append(flat + [self.codec.stop_id])
            starts.append(st)
        return inputs, targets, starts

    def decode_windows(
        self,
        memory: Memory,
        windows: Sequence[Sequence[StepTokens]],
        obs_embeds: Sequence[Tensor],
    ) -> tuple[Tensor, Tensor, Tensor, list[list[int]]]:
        """One teacher-forced decoder pass over windows of action steps.

        ``memory``: one row per window; ``obs_embeds[b]``: (len(windows[b]) + 1, d_model), added at the
        window's step starts. Returns float32 logits (B, T, V), targets (B, T), target mask (B, T) and the
        step-start positions of `window_rows`.
        """
        inputs, targets, starts = self.window_rows(windows)
        inp, mask = pad_batch(inputs, self.codec.pad_id, self.device)
        tgt, _ = pad_batch(targets, self.codec.pad_id, self.device)
        x = self.embed_inputs(inp)
        rows = torch.cat([torch.full((len(s),), b, dtype=torch.long) for b, s in enumerate(starts)])
        pos = torch.cat([torch.as_tensor(s, dtype=torch.long) for s in starts])
        obs = torch.cat(list(obs_embeds), dim=0).to(x.dtype)
        x = x.index_put((rows.to(self.device), pos.to(self.device)), obs, accumulate=True)
        hidden, _ = self.backbone.decode(memory, inputs_embeds=x)
        return self.logits(hidden).float(), tgt, mask, starts

    def _segments_obs(self, observations: Sequence[Any], lengths: Sequence[int], memory: Memory) -> list[Tensor]:
        """Embeddings of the lengths[b] + 1 steps of each segment (the last observation reused if missing),
        computed in one batched call; ``memory``: one row per segment (its description's)."""
        parts = [Observations.coerce(o).select(torch.arange(n + 1)) for o, n in zip(observations, lengths, strict=True)]
        joined = Observations.concat(parts)
        queries = self.goal_queries(memory)
        if queries is not None:
            queries = queries.repeat_interleave(torch.as_tensor([n + 1 for n in lengths], device=queries.device), 0)
        return list(self.embed_observations(joined, queries).split([n + 1 for n in lengths]))

    def token_log_probs(
        self,
        descriptions: Sequence[str],
        actions: Sequence[Sequence[ActionSpec]],
        observations: Sequence[Any],
    ) -> tuple[Tensor, Tensor]:
        """Teacher-forced log-probabilities of every target token (actions' tokens then STOP) -> (B, T) and
        the mask (B, T)."""
        if not (len(descriptions) == len(actions) == len(observations)):
            raise ValueError("descriptions, actions and observations differ in length")
        memory = self.encode_descriptions(descriptions)
        windows = [[self.codec.step_tokens(a) for a in seg] for seg in actions]
        obs_e = self._segments_obs(observations, [len(seg) for seg in actions], memory)
        logits, tgt, mask, _ = self.decode_windows(memory, windows, obs_e)
        lp = torch.log_softmax(logits, dim=-1).gather(-1, tgt[..., None]).squeeze(-1)
        return lp.masked_fill(~mask, 0.0), mask

    def log_likelihood(self, descriptions, actions, observations) -> Tensor:
        """log pi_E(a_1..a_l, STOP | tau, o) per segment (paper eq. 1) -> (B,)."""
        lp, _ = self.token_log_probs(descriptions, actions, observations)
        return lp.sum(-1)

    def loss(self, descriptions, actions, observations) -> Tensor:
        """Mean NLL per target token (action tokens and STOP) over the batch (scalar)."""
        lp, mask = self.token_log_probs(descriptions, actions, observations)
        return -lp.sum() / mask.sum().clamp(min=1)
