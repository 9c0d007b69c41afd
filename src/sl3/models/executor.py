"""Executor pi_E(a_t | a_<t, o_<=t, tau) with a STOP action (paper eq. 1, section 4, Appendix C).

The encoder reads the subtask description tau. The decoder writes one action step after another, each
step being the codec's tokens for that action (text: "pick up the apple." ; compact: one token), and STOP
(one token) after the last action. Observations enter as embeddings projected to the token width (the
paper does the same with ResNet features): the observation o_t before step t is pooled over visible
objects, joined with the agent's state features, projected to d_model and ADDED to the decoder input that
predicts step t's first token (the previous step's last token, or <bos> for the first step).

Decoder layout for a segment a_1..a_l (positions in one row):
    input : <bos>+o_1  a_1 tokens ... (last token of a_1)+o_2 ... (last token of a_l)+o_{l+1}
    target: a_1 tokens          a_2 tokens ...                          STOP
so log pi_E(a_1..a_l, STOP | tau, o) is a sum over one causal pass, and because the decoder is causal the
same pass over a longer window also gives every shorter segment starting at the same action: the
segment-scoring routine for the DP (paper Algorithm 2) reads, for each start k, the cumulative action
log-probability and the STOP log-probability at every step boundary of one window.

Observations: ``Observations(obs_feats (T, K, F), obs_mask (T, K) bool, state_feats (T, S))``, step t =
the observation before action t. A segment of l actions uses l + 1 observations (the last one is seen when
deciding STOP); pass T = n + 1 for a demonstration of n actions. When only n are given, the last one is
reused for the final STOP (the same rule in training, scoring and decoding).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from sl3.alfred.language import ActionSpec
from sl3.models.actions import (
    STOP_TEXT,
    ActionCodec,
    ActionVocab,
    CompactActionCodec,
    TextActionCodec,
    grammar_texts,
    step_text,
)
from sl3.models.backbones import Memory, TinyCache, build_backbone, build_tokenizer
from sl3.models.config import ExecutorConfig, resolve_obs_dims
from sl3.models.io import Saveable
from sl3.models.seq2seq import pad_batch
from sl3.models.tokenizer import TextTokenizer
from sl3.domain.observations import Observations


class ObservationEncoder(nn.Module):
    """Per-object MLP, masked mean and max over objects, state projection, linear map to d_model."""

    def __init__(self, obs_dim: int, state_dim: int, hidden: int, d_model: int):
        super().__init__()
        self.obs_dim, self.state_dim = obs_dim, state_dim
        parts = 0
        if obs_dim:
            self.obj = nn.Sequential(nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
            parts += 2 * hidden
        if state_dim:
            self.state = nn.Linear(state_dim, hidden)
            parts += hidden
        self.out = nn.Linear(parts, d_model) if parts else None
        if self.out is not None:
            # Small initial scale: a pretrained decoder first sees its inputs barely perturbed.
            nn.init.normal_(self.out.weight, std=0.02)
            nn.init.zeros_(self.out.bias)

    def forward(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor) -> Tensor:
        """(N, K, F), (N, K), (N, S) -> (N, d_model)."""
        n = obs_feats.shape[0]
        if self.out is None:
            return obs_feats.new_zeros((n, 0))
        parts = []
        if self.obs_dim:
            h = nn.functional.relu(self.obj(obs_feats.float()))
            m = obs_mask.bool()[..., None]
            count = m.sum(1).clamp(min=1)
            parts.append((h * m).sum(1) / count)
            if h.shape[1]:
                mx = h.masked_fill(~m, float("-inf")).max(1).values
                parts.append(torch.where(m.any(1), mx, torch.zeros_like(mx)))
            else:
                parts.append(h.new_zeros((n, h.shape[-1])))
        if self.state_dim:
            parts.append(self.state(state_feats.float()))
        return self.out(torch.cat(parts, dim=-1))


@dataclass
class StepOutput:
    """One decoded action step. ``stop``: the executor chose STOP. ``action``: the parsed ActionSpec (None
    for STOP or for text that parses to no action). ``log_prob``: log-probability of the step's tokens.
    ``log_probs``: log-probabilities of the step's first token (compact mode: over the action vocabulary,
    STOP at ``codec.stop_id``)."""

    action: ActionSpec | None
    stop: bool
    log_prob: float
    log_probs: Tensor
    tokens: tuple[int, ...]

    @property
    def valid(self) -> bool:
        return self.stop or self.action is not None


@dataclass
class ExecutorState:
    """Decoding state of one rollout (single use: Hugging Face caches are updated in place)."""

    memory: Memory
    cache: Any
    next_input: int
    steps: int


class Executor(Saveable):
    config_class = ExecutorConfig
    config: ExecutorConfig

    def __init__(
        self,
        config: ExecutorConfig,
        tokenizer: TextTokenizer | None = None,
        texts: Iterable[str] | None = None,
        specs: Iterable[ActionSpec] = (),
        action_vocab: ActionVocab | None = None,
        _saved_dir: Path | None = None,
    ):
        """``texts`` (descriptions) and ``specs`` (actions seen in training) build the tiny backbone's word
        vocabulary; ``specs`` (or ``action_vocab``) also build the compact action vocabulary."""
        super().__init__()
        config = resolve_obs_dims(config)
        config.validate()
        self.config = config
        specs = list(specs)
        if tokenizer is None:
            if texts is not None:
                texts = list(texts) + [step_text(s) for s in specs] + grammar_texts() + [STOP_TEXT]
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
            self.codec = TextActionCodec(tokenizer)
        self.obs_encoder = ObservationEncoder(config.obs_dim, config.state_dim, config.obs_hidden, d)

    @torch.no_grad()
    def _warm_start_actions(self, vocab: ActionVocab) -> None:
        # Start each compact action from the mean embedding of its words, so a pretrained backbone's
        # knowledge of "apple" or "fridge" carries over to the compact vocabulary.
        emb = self.action_embed.weight
        sample = self.backbone.embed_tokens(torch.arange(min(1000, self.tokenizer.vocab_size)))
        nn.init.normal_(emb, std=float(sample.std()) or 0.02)
        for i, spec in enumerate(vocab.specs):
            ids = self.tokenizer.encode(step_text(spec))[:-1]
            if ids:
                emb[i + vocab.N_SPECIAL] = self.backbone.embed_tokens(torch.tensor(ids)).mean(0)
        self.action_head.weight.copy_(emb)
        nn.init.zeros_(self.action_head.bias)

    @classmethod
    def _from_saved(cls, config, tokenizer, directory):
        vocab = ActionVocab.load(directory) if config.action_mode == "compact" else None
        return cls(config, tokenizer=tokenizer, action_vocab=vocab, _saved_dir=directory)

    def _save_extra(self, directory: Path) -> None:
        if isinstance(self.codec, CompactActionCodec):
            self.codec.vocab.save(directory)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # ------------------------------------------------------------------ pieces

    def encode_descriptions(self, descriptions: Sequence[str]) -> Memory:
        rows = [self.tokenizer.encode_source(t, self.config.max_description_len) for t in descriptions]
        ids, mask = pad_batch(rows, self.tokenizer.pad_id, self.device)
        return self.backbone.encode(ids, mask)

    def _embed_inputs(self, ids: Tensor) -> Tensor:
        return self.action_embed(ids) if self.config.action_mode == "compact" else self.backbone.embed_tokens(ids)

    def _logits(self, hidden: Tensor) -> Tensor:
        return self.action_head(hidden) if self.config.action_mode == "compact" else self.backbone.lm_logits(hidden)

    def embed_observations(self, obs: Observations) -> Tensor:
        """(T, K, F), (T, K), (T, S) -> (T, d_model) (zeros when the config has no observation inputs)."""
        obs = obs.to(self.device)
        e = self.obs_encoder(obs.obs_feats, obs.obs_mask, obs.state_feats)
        return e if e.shape[-1] else e.new_zeros((e.shape[0], self.backbone.d_model))

    def _window_rows(
        self, windows: Sequence[Sequence[tuple[int, ...]]]
    ) -> tuple[list[list[int]], list[list[int]], list[list[int]]]:
        """Decoder inputs, targets and step-start positions of each window of action steps."""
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

    def _decode_windows(
        self,
        memory: Memory,
        windows: Sequence[Sequence[tuple[int, ...]]],
        obs_embeds: Sequence[Tensor],
    ) -> tuple[Tensor, Tensor, Tensor, list[list[int]]]:
        """One teacher-forced decoder pass over windows of action steps.

        ``obs_embeds[b]``: (len(windows[b]) + 1, d) observation embeddings of the window's steps.
        Returns logits (B, T, V), targets (B, T), target mask (B, T) and the step-start positions.
        """
        inputs, targets, starts = self._window_rows(windows)
        inp, mask = pad_batch(inputs, self.codec.pad_id, self.device)
        tgt, _ = pad_batch(targets, self.codec.pad_id, self.device)
        x = self._embed_inputs(inp)
        rows = torch.cat([torch.full((len(s),), b, dtype=torch.long) for b, s in enumerate(starts)])
        pos = torch.cat([torch.as_tensor(s, dtype=torch.long) for s in starts])
        obs = torch.cat(list(obs_embeds), dim=0).to(x.dtype)
        x = x.index_put((rows.to(self.device), pos.to(self.device)), obs, accumulate=True)
        hidden, _ = self.backbone.decode(memory, inputs_embeds=x)
        return self._logits(hidden).float(), tgt, mask, starts

    def _segments_obs(self, observations: Sequence[Any], lengths: Sequence[int]) -> list[Tensor]:
        """Embeddings of the lengths[b] + 1 steps of each segment (the last observation reused if missing),
        computed in one batched call."""
        parts = [Observations.coerce(o).select(torch.arange(n + 1)) for o, n in zip(observations, lengths, strict=True)]
        joined = Observations.concat(parts)
        return list(self.embed_observations(joined).split([n + 1 for n in lengths]))

    # ------------------------------------------------------------------ training

    def token_log_probs(
        self,
        descriptions: Sequence[str],
        actions: Sequence[Sequence[ActionSpec]],
        observations: Sequence[Any],
    ) -> tuple[Tensor, Tensor]:
        """Teacher-forced log-probabilities of every target token (actions' tokens then STOP) -> (B, T), mask."""
        if not (len(descriptions) == len(actions) == len(observations)):
            raise ValueError("descriptions, actions and observations differ in length")
        memory = self.encode_descriptions(descriptions)
        windows = [[self.codec.step_tokens(a) for a in seg] for seg in actions]
        obs_e = self._segments_obs(observations, [len(seg) for seg in actions])
        logits, tgt, mask, _ = self._decode_windows(memory, windows, obs_e)
        lp = torch.log_softmax(logits, dim=-1).gather(-1, tgt[..., None]).squeeze(-1)
        return lp.masked_fill(~mask, 0.0), mask

    def log_likelihood(self, descriptions, actions, observations) -> Tensor:
        """log pi_E(a_1..a_l, STOP | tau, o) per segment -> (B,)."""
        lp, _ = self.token_log_probs(descriptions, actions, observations)
        return lp.sum(-1)

    def loss(self, descriptions, actions, observations) -> Tensor:
        """Mean NLL per target token (action tokens and STOP) over the batch (scalar)."""
        lp, mask = self.token_log_probs(descriptions, actions, observations)
        return -lp.sum() / mask.sum().clamp(min=1)

    # ------------------------------------------------------------------ scoring for the DP

    @torch.no_grad()
    def score_segments(
        self,
        descriptions: Sequence[str],
        actions: Sequence[ActionSpec],
        observations: Any,
        max_len: int | None = None,
        max_tokens: int | None = None,
    ) -> Tensor:
        """Segment scores of one demonstration for the segmentation DP (paper Algorithm 2).

        Returns S float32 (n, L, m): S[k, l, j] = log pi_E(a_{k+1}..a_{k+l+1}, STOP | tau_j, o) (actions
        1-based: the segment (k, k+l+1]), -inf where k + l + 1 > n. L = max_len or config.max_segment_len.
        One decoder pass per (start k, description j) over the window of the next L actions, batched in
        chunks of at most ``max_tokens`` decoder positions.
        """
        obs = Observations.coerce(observations)
        n, m = len(actions), len(descriptions)
        big_l = max_len or self.config.max_segment_len
        out = torch.full((n, big_l, m), float("-inf"))
        if n == 0 or m == 0:
            return out
        memory = self.encode_descriptions(descriptions)
        obs_all = self.embed_observations(obs.select(torch.arange(n + 1)))
        toks = [self.codec.step_tokens(a) for a in actions]
        vocab = self._logits(memory.hidden[:1, :1]).shape[-1]
        if max_tokens is None:
            # bound the float32 logits of one chunk to about 256 MB
            max_tokens = max(64, (1 << 26) // vocab)
        jobs = [(k, j) for k in range(n) for j in range(m)]
        win = {k: min(big_l, n - k) for k in range(n)}
        lens = {k: sum(len(t) for t in toks[k : k + win[k]]) + 1 for k in range(n)}
        i = 0
        while i < len(jobs):
            chunk = [jobs[i]]
            longest = lens[jobs[i][0]]
            i += 1
            while i < len(jobs) and (len(chunk) + 1) * max(longest, lens[jobs[i][0]]) <= max_tokens:
                longest = max(longest, lens[jobs[i][0]])
                chunk.append(jobs[i])
                i += 1
            self._score_chunk(chunk, memory, toks, obs_all, win, out)
        return out

    def _score_chunk(self, chunk, memory, toks, obs_all, win, out) -> None:
        ks = [k for k, _ in chunk]
        js = torch.tensor([j for _, j in chunk], dtype=torch.long, device=self.device)
        windows = [toks[k : k + win[k]] for k in ks]
        obs_e = [obs_all[k : k + win[k] + 1] for k in ks]
        logits, tgt, mask, starts = self._decode_windows(memory.index_select(js), windows, obs_e)
        lse = torch.logsumexp(logits, dim=-1)
        tgt_lp = (logits.gather(-1, tgt[..., None]).squeeze(-1) - lse).masked_fill(~mask, 0.0)
        stop_lp = logits[..., self.codec.stop_id] - lse
        cum = torch.cumsum(tgt_lp, dim=1)
        big_l = out.shape[1]
        widths = [len(st) - 1 for st in starts]
        end_idx = torch.tensor([st[1:] + [0] * (big_l - w) for st, w in zip(starts, widths)], dtype=torch.long)
        valid = torch.arange(big_l)[None, :] < torch.tensor(widths, dtype=torch.long)[:, None]
        end_idx = end_idx.to(self.device)
        # segment of s+1 actions: action tokens at positions < st[s+1], STOP predicted at st[s+1]
        act = torch.where(end_idx > 0, cum.gather(1, (end_idx - 1).clamp(min=0)), torch.zeros_like(cum[:, :1]))
        seg = (act + stop_lp.gather(1, end_idx)).cpu()
        seg = torch.where(valid, seg, torch.full_like(seg, float("-inf")))
        k_idx = torch.tensor(ks, dtype=torch.long)
        out[k_idx, :, js.cpu()] = seg

    # ------------------------------------------------------------------ incremental decoding

    @torch.no_grad()
    def start(self, description: str) -> ExecutorState:
        """Begin a rollout of one subtask description."""
        return ExecutorState(self.encode_descriptions([description]), None, self.codec.bos_id, 0)

    def _feed(self, state: ExecutorState, ids: Sequence[int], obs_embed: Tensor | None) -> tuple[Tensor, Any]:
        x = self._embed_inputs(torch.tensor([list(ids)], dtype=torch.long, device=self.device))
        if obs_embed is not None:
            x = x.clone()
            x[0, 0] = x[0, 0] + obs_embed.to(x.dtype)
        hidden, cache = self.backbone.decode(state.memory, inputs_embeds=x, cache=state.cache, use_cache=True)
        return torch.log_softmax(self._logits(hidden[0, -1]).float(), dim=-1), cache

    def _obs_embed(self, obs_feats: Tensor, obs_mask: Tensor, state_feats: Tensor) -> Tensor:
        return self.embed_observations(Observations.stack([(obs_feats, obs_mask, state_feats)]))[0]

    @torch.no_grad()
    def step(
        self,
        state: ExecutorState,
        obs_feats: Tensor,
        obs_mask: Tensor,
        state_feats: Tensor,
        greedy: bool = True,
        generator: torch.Generator | None = None,
    ) -> tuple[StepOutput, ExecutorState]:
        """Decode the next action step given the current observation (K, F), (K,), (S,).

        Costs one decoder position per token of the step (compact mode: one) thanks to the cache.
        ``greedy=False`` samples each token instead. The returned state replaces ``state``.
        """
        logp, cache = self._feed(state, [state.next_input], self._obs_embed(obs_feats, obs_mask, state_feats))
        first_logp = logp
        tokens: list[int] = []
        total = 0.0
        while True:
            tok = self._choose(logp, greedy, generator)
            tokens.append(tok)
            total += float(logp[tok])
            if tok == self.codec.stop_id or self.codec.terminator_id is None:
                break
            if tok == self.codec.terminator_id or len(tokens) >= self.config.max_action_tokens:
                break
            logp, cache = self._feed(dataclasses.replace(state, cache=cache), [tok], None)
        stop = tokens[0] == self.codec.stop_id
        action = None if stop else self.codec.parse(tokens)
        new_state = ExecutorState(state.memory, cache, tokens[-1], state.steps + 1)
        return StepOutput(action, stop, total, first_logp, tuple(tokens)), new_state

    def _choose(self, logp: Tensor, greedy: bool, generator: torch.Generator | None) -> int:
        masked = logp.clone()
        masked[list(self.codec.never_predict)] = float("-inf")
        if greedy:
            return int(masked.argmax())
        return int(torch.multinomial(masked.exp(), 1, generator=generator))

    def fork(self, state: ExecutorState) -> ExecutorState:
        """An independent copy of a rollout state (e.g. to try STOP and an action from the same prefix);
        Hugging Face caches are deep-copied, the tiny backbone's immutable caches are shared."""
        cache = state.cache if isinstance(state.cache, TinyCache) or state.cache is None else copy.deepcopy(state.cache)
        return ExecutorState(state.memory, cache, state.next_input, state.steps)

    @torch.no_grad()
    def force(
        self,
        state: ExecutorState,
        obs_feats: Tensor,
        obs_mask: Tensor,
        state_feats: Tensor,
        action: ActionSpec | None,
    ) -> tuple[float, ExecutorState]:
        """Teacher-force one step (an action, or None for STOP): its log-probability and the new state."""
        toks = (self.codec.stop_id,) if action is None else self.codec.step_tokens(action)
        ids = [state.next_input] + list(toks[:-1])
        x = self._embed_inputs(torch.tensor([ids], dtype=torch.long, device=self.device))
        x = x.clone()
        x[0, 0] = x[0, 0] + self._obs_embed(obs_feats, obs_mask, state_feats).to(x.dtype)
        hidden, cache = self.backbone.decode(state.memory, inputs_embeds=x, cache=state.cache, use_cache=True)
        logp = torch.log_softmax(self._logits(hidden[0]).float(), dim=-1)
        pos = torch.arange(len(toks), device=logp.device)
        lp = float(logp[pos, torch.tensor(toks, device=logp.device)].sum())
        return lp, ExecutorState(state.memory, cache, toks[-1], state.steps + 1)

    @torch.no_grad()
    def candidate_log_probs(
        self,
        state: ExecutorState,
        obs_feats: Tensor,
        obs_mask: Tensor,
        state_feats: Tensor,
        candidates: Sequence[ActionSpec | None],
    ) -> Tensor:
        """log pi_E of each candidate next step (an ActionSpec, or None for STOP) -> (len(candidates),).
        ``state`` stays usable (each candidate is scored on a fork)."""
        return torch.tensor([self.force(self.fork(state), obs_feats, obs_mask, state_feats, c)[0] for c in candidates])

    @torch.no_grad()
    def decode_segment(
        self, description: str, observations: Any, max_steps: int | None = None
    ) -> list[ActionSpec | None]:
        """Greedy actions until STOP given the gold observations (offline evaluation, DESIGN.md section 5).

        Step t sees observation t (the last one once the observations run out). The list ends early with
        None when a step's text parses to no action; it has ``max_steps`` entries when STOP never came.
        """
        obs = Observations.coerce(observations)
        max_steps = max_steps or self.config.max_steps
        state = self.start(description)
        out: list[ActionSpec | None] = []
        for t in range(max_steps):
            i = min(t, len(obs) - 1)
            res, state = self.step(state, obs.obs_feats[i], obs.obs_mask[i], obs.state_feats[i])
            if res.stop:
                break
            out.append(res.action)
            if res.action is None:
                break
        return out

    @torch.no_grad()
    def decode_segments(
        self, descriptions: Sequence[str], observations: Sequence[Any], max_steps: int | None = None
    ) -> list[list[ActionSpec | None]]:
        """decode_segment for many segments at once (batched in compact mode, where every rollout advances
        one token per step; one at a time in text mode, where steps differ in length)."""
        if len(descriptions) != len(observations):
            raise ValueError(f"{len(descriptions)} descriptions but {len(observations)} observation sequences")
        if self.config.action_mode != "compact" or not descriptions:
            return [self.decode_segment(d, o, max_steps) for d, o in zip(descriptions, observations, strict=True)]
        max_steps = max_steps or self.config.max_steps
        obs = [Observations.coerce(o) for o in observations]
        memory = self.encode_descriptions(descriptions)
        b = len(descriptions)
        prev = torch.full((b,), self.codec.bos_id, dtype=torch.long, device=self.device)
        out: list[list[ActionSpec | None]] = [[] for _ in range(b)]
        done = [False] * b
        cache = None
        banned = torch.zeros(len(self.codec.vocab), dtype=torch.bool, device=self.device)
        banned[list(self.codec.never_predict)] = True
        for t in range(max_steps):
            step_obs = Observations.concat([o.select(torch.tensor([t])) for o in obs])
            x = self.action_embed(prev)[:, None] + self.embed_observations(step_obs)[:, None]
            hidden, cache = self.backbone.decode(memory, inputs_embeds=x, cache=cache, use_cache=True)
            tok = self.action_head(hidden[:, -1]).float().masked_fill(banned, float("-inf")).argmax(-1)
            for i in range(b):
                if done[i]:
                    continue
                if int(tok[i]) == self.codec.stop_id:
                    done[i] = True
                else:
                    out[i].append(self.codec.vocab.decode(int(tok[i])))
            if all(done):
                break
            prev = tok
        return out
