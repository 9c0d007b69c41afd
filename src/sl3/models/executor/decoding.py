"""Rollouts of the executor: pi_E(a_t | a_<t, o_<=t, tau) one action step at a time (paper eq. 1, section 4).

Every rollout path runs on one step function. `_advance` is the only incremental decoder call: it embeds
the codec ids that follow the cached positions, adds the current observation's embedding to the first of
them (the input that predicts the step's first token, as in training) and returns next-token
log-probabilities. `_decode_step` decodes one action step of B rollouts with it: one token in compact
mode, tokens up to the '.' terminator (or STOP) in text mode. On top of those:

- `start` / `step`: one online rollout (the environment supplies each observation), B = 1;
- `decode_segment`: `step` until STOP with the gold observations (offline evaluation);
- `decode_segments`: `_decode_step` over B rollouts at once in compact mode, where every rollout advances
  one token per step (text-mode steps differ in length, so there it is `decode_segment` per segment);
- `force` / `candidate_log_probs`: teacher-forced steps through `_advance`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from sl3.interface.actions import ActionSpec
from sl3.interface.observations import Observations
from sl3.models.backbones import Memory, TinyCache
from sl3.models.executor.model import ExecutorModel


@dataclass
class StepOutput:
    """One decoded action step. ``stop``: the executor chose STOP. ``action``: the parsed ActionSpec (None
    for STOP or for text that parses to no action). ``log_prob``: log-probability of the step's tokens.
    ``log_probs``: (V,) log-probabilities of the step's first token (compact mode: over the action
    vocabulary, STOP at ``codec.stop_id``)."""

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


class Decoding(ExecutorModel):
    """Incremental decoding of action steps on top of the executor's network."""

    # ------------------------------------------------------------------ the one step function

    def _advance(self, memory: Memory, cache: Any, ids: Tensor, obs_embed: Tensor | None) -> tuple[Tensor, Any]:
        """Feed codec ids (B, T) after the cached positions; ``obs_embed`` (B, d_model) is added to the input
        at position 0. Returns float32 next-token log-probabilities (B, T, V) and the extended cache."""
        x = self.embed_inputs(ids)
        if obs_embed is not None:
            x = x.clone()
            x[:, 0] = x[:, 0] + obs_embed.to(x.dtype)
        hidden, cache = self.backbone.decode(memory, inputs_embeds=x, cache=cache, use_cache=True)
        return torch.log_softmax(self.logits(hidden).float(), dim=-1), cache

    def _choose(self, logp: Tensor, greedy: bool, generator: torch.Generator | None,
                banned: Tensor | None = None) -> Tensor:
        """Next token of each row of logp (B, V) -> (B,): argmax or a sample, never a codec-banned id nor
        one of ``banned`` (V,) bool."""
        masked = logp.clone()
        masked[:, list(self.codec.never_predict)] = float("-inf")
        if banned is not None:
            masked[:, banned.to(masked.device)] = float("-inf")
        if greedy:
            return masked.argmax(-1)
        return torch.multinomial(masked.exp(), 1, generator=generator)[:, 0]

    def _decode_step(
        self,
        memory: Memory,
        cache: Any,
        prev: Tensor,
        obs_embed: Tensor,
        greedy: bool = True,
        generator: torch.Generator | None = None,
        banned: Tensor | None = None,
    ) -> tuple[list[StepOutput], Any]:
        """Decode the next action step of B rollouts sharing ``cache``.

        ``memory``: B rows; ``prev`` (B,): each rollout's last token (<bos> at the start); ``obs_embed``
        (B, d_model): the current observations. Costs one decoder position per token of the step. Text-mode
        steps end at different tokens, so there B must be 1.
        """
        b = int(prev.shape[0])
        several_tokens = self.codec.terminator_id is not None
        if several_tokens and b != 1:
            raise ValueError(f"text-mode action steps differ in length: decode one rollout at a time, not {b}")
        logp, cache = self._advance(memory, cache, prev[:, None], obs_embed)
        logp = logp[:, -1]
        first = logp
        tokens: list[list[int]] = [[] for _ in range(b)]
        totals = [0.0] * b
        while True:
            tok = self._choose(logp, greedy, generator, banned)
            for i in range(b):
                t = int(tok[i])
                tokens[i].append(t)
                totals[i] += float(logp[i, t])
            if not several_tokens:
                break
            last = tokens[0][-1]
            if last in (self.codec.stop_id, self.codec.terminator_id) or len(tokens[0]) >= self.config.max_action_tokens:
                break
            logp, cache = self._advance(memory, cache, tok[:, None], None)
            logp = logp[:, -1]
        outs = []
        for i in range(b):
            stop = tokens[i][0] == self.codec.stop_id
            action = None if stop else self.codec.parse(tokens[i])
            outs.append(StepOutput(action, stop, totals[i], first[i], tuple(tokens[i])))
        return outs, cache

    # ------------------------------------------------------------------ online rollouts

    @torch.no_grad()
    def start(self, description: str) -> ExecutorState:
        """Begin a rollout of one subtask description."""
        return ExecutorState(self.encode_descriptions([description]), None, self.codec.bos_id, 0)

    @torch.no_grad()
    def step(
        self,
        state: ExecutorState,
        obs_feats: Tensor,
        obs_mask: Tensor,
        state_feats: Tensor,
        greedy: bool = True,
        generator: torch.Generator | None = None,
        allowed: Callable[[ActionSpec | None], bool] | None = None,
    ) -> tuple[StepOutput, ExecutorState]:
        """Decode the next action step given the current observation (K, F), (K,), (S,).

        Costs one decoder position per token of the step (compact mode: one) thanks to the cache.
        ``greedy=False`` samples each token instead. ``allowed``: the actions the agent can take from here
        (e.g. only objects in view, as ALFRED's pointing interface; the domain's filter): in compact mode
        the others are never chosen, STOP included when ``allowed(None)`` is False; text mode decodes
        without it. A filter with a ``mask(specs)`` method (a bool array equal to ``[allowed(s) for s in
        specs]``) is asked once per step for the whole vocabulary. The returned state
        replaces ``state``.
        """
        prev = torch.tensor([state.next_input], dtype=torch.long, device=self.device)
        obs = self.embed_step(obs_feats, obs_mask, state_feats, state.memory)
        (out,), cache = self._decode_step(state.memory, state.cache, prev, obs, greedy, generator,
                                          self._banned(allowed))
        return out, ExecutorState(state.memory, cache, out.tokens[-1], state.steps + 1)

    def _banned(self, allowed: Callable[[ActionSpec | None], bool] | None) -> Tensor | None:
        """(V,) bool: the compact action ids ``allowed`` rules out; None without a filter or in text mode
        (there an action is several tokens, and a mask per token cannot say which actions it completes)."""
        vocab = getattr(self.codec, "vocab", None)
        if allowed is None or vocab is None:
            return None
        banned = torch.zeros(self.codec.size, dtype=torch.bool)
        span = slice(vocab.N_SPECIAL, vocab.N_SPECIAL + len(vocab.specs))
        mask = getattr(allowed, "mask", None)  # a filter's answer for a whole vocabulary (`sl3.sim.grounding`)
        if callable(mask):
            banned[span] = ~torch.as_tensor(mask(vocab.specs), dtype=torch.bool)
        else:
            banned[span] = torch.tensor([not allowed(spec) for spec in vocab.specs], dtype=torch.bool)
        banned[vocab.STOP] = not allowed(None)  # asked about STOP as None
        return banned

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
        ids = torch.tensor([[state.next_input, *toks[:-1]]], dtype=torch.long, device=self.device)
        obs = self.embed_step(obs_feats, obs_mask, state_feats, state.memory)
        logp, cache = self._advance(state.memory, state.cache, ids, obs)
        pos = torch.arange(len(toks), device=logp.device)
        lp = float(logp[0, pos, torch.tensor(toks, device=logp.device)].sum())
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

    # ------------------------------------------------------------------ offline decoding

    @torch.no_grad()
    def decode_segment(
        self, description: str, observations: Any, max_steps: int | None = None,
        state: ExecutorState | None = None,
    ) -> list[ActionSpec | None]:
        """Greedy actions until STOP given the gold observations (offline evaluation, docs/design.md §5).

        Step t sees observation t (the last one once the observations run out). The list ends early with
        None when a step's text parses to no action; it has ``max_steps`` entries when STOP never came.
        ``state``: continue that rollout (e.g. one teacher-forced on a prefix with `force`) instead of
        ``start(description)``; it is used up.
        """
        obs = Observations.coerce(observations)
        max_steps = max_steps or self.config.max_steps
        state = self.start(description) if state is None else state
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
        for t in range(max_steps):
            step_obs = Observations.concat([o.select(torch.tensor([t])) for o in obs])
            steps, cache = self._decode_step(memory, cache, prev,
                                            self.embed_observations(step_obs, self.goal_queries(memory)))
            for i, res in enumerate(steps):
                if done[i]:
                    continue
                if res.stop:
                    done[i] = True
                    continue
                out[i].append(res.action)
                done[i] = res.action is None  # as decode_segment: a step that is no action ends the list
            if all(done):
                break
            prev = torch.tensor([res.tokens[-1] for res in steps], dtype=torch.long, device=self.device)
        return out
