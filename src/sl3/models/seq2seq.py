"""Text in, text out: the machinery shared by the controller pi_C and the proposal model q.

``Seq2SeqModel`` wraps a backbone and its tokenizer: teacher-forced token log-probabilities of target
texts (each target ends with the tokenizer's EOS), a mean-token-NLL loss, and greedy (KV-cached) or beam
generation. Scores are sums of token log-probabilities (argmax decoding, no length normalisation).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import torch
from torch import Tensor

from sl3.models.backbones import Memory, build_backbone, build_tokenizer
from sl3.models.config import Seq2SeqConfig
from sl3.models.io import Saveable
from sl3.models.tokenizer import TextTokenizer


def pad_batch(rows: Sequence[Sequence[int]], pad: int, device: torch.device) -> tuple[Tensor, Tensor]:
    """Right-pad id lists -> ids (B, T) long, mask (B, T) bool."""
    t = max(1, max((len(r) for r in rows), default=1))
    ids = torch.full((len(rows), t), pad, dtype=torch.long)
    mask = torch.zeros((len(rows), t), dtype=torch.bool)
    for i, r in enumerate(rows):
        ids[i, : len(r)] = torch.as_tensor(list(r), dtype=torch.long)
        mask[i, : len(r)] = True
    return ids.to(device), mask.to(device)


class Seq2SeqModel(Saveable):
    config_class = Seq2SeqConfig

    def __init__(
        self,
        config: Seq2SeqConfig,
        tokenizer: TextTokenizer | None = None,
        texts: Iterable[str] | None = None,
        _saved_dir: Path | None = None,
    ):
        super().__init__()
        config.validate()
        self.config = config
        if tokenizer is None:
            texts = None if texts is None else list(texts) + self.template_texts()
            tokenizer = build_tokenizer(config.backbone, texts)
        self.tokenizer = tokenizer
        self.backbone = build_backbone(config.backbone, tokenizer, _saved_dir)

    @classmethod
    def template_texts(cls) -> list[str]:
        """Words of the source templates, added to a tiny backbone's vocabulary."""
        return []

    @classmethod
    def _from_saved(cls, config, tokenizer, directory):
        return cls(config, tokenizer=tokenizer, _saved_dir=directory)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # ------------------------------------------------------------------ teacher forcing

    def encode_sources(self, sources: Sequence[str]) -> Memory:
        rows = [self.tokenizer.encode_source(s, self.config.max_source_len) for s in sources]
        ids, mask = pad_batch(rows, self.tokenizer.pad_id, self.device)
        return self.backbone.encode(ids, mask)

    def target_ids(self, text: str) -> list[int]:
        """Target token ids: the text's tokens (truncated) then EOS; '' is EOS alone."""
        return self.tokenizer.encode(text)[: self.config.max_target_len - 1] + [self.tokenizer.eos_id]

    def token_log_probs(self, sources: Sequence[str], targets: Sequence[str]) -> tuple[Tensor, Tensor]:
        """log p(y_t | y_<t, x) for every target token -> (B, T) and its mask (B, T)."""
        if len(sources) != len(targets):
            raise ValueError(f"{len(sources)} sources but {len(targets)} targets")
        memory = self.encode_sources(sources)
        tgt_rows = [self.target_ids(t) for t in targets]
        tgt, mask = pad_batch(tgt_rows, self.tokenizer.pad_id, self.device)
        bos = torch.full((len(targets), 1), self.tokenizer.bos_id, dtype=torch.long, device=self.device)
        inp = torch.cat([bos, tgt[:, :-1]], dim=1)
        hidden, _ = self.backbone.decode(memory, input_ids=inp)
        logp = torch.log_softmax(self.backbone.lm_logits(hidden).float(), dim=-1)
        lp = logp.gather(-1, tgt[..., None]).squeeze(-1)
        return lp.masked_fill(~mask, 0.0), mask

    def text_log_likelihood(self, sources: Sequence[str], targets: Sequence[str]) -> Tensor:
        """log p(target | source) summed over tokens (EOS included) -> (B,)."""
        lp, _ = self.token_log_probs(sources, targets)
        return lp.sum(-1)

    def text_loss(self, sources: Sequence[str], targets: Sequence[str]) -> Tensor:
        """Mean negative log-likelihood per target token (scalar)."""
        lp, mask = self.token_log_probs(sources, targets)
        return -lp.sum() / mask.sum().clamp(min=1)

    # ------------------------------------------------------------------ generation

    def _next_log_probs(self, hidden_last: Tensor) -> tuple[Tensor, Tensor]:
        """(log-probs, log-probs with never-generated tokens at -inf) of the next token, (B, V)."""
        logp = torch.log_softmax(self.backbone.lm_logits(hidden_last).float(), dim=-1)
        banned = {self.tokenizer.pad_id, self.tokenizer.bos_id} - {self.tokenizer.eos_id}
        choose = logp.clone()
        choose[:, sorted(banned)] = float("-inf")
        return logp, choose

    @torch.no_grad()
    def generate_with_scores(
        self, sources: Sequence[str], beam_size: int = 1, max_len: int | None = None
    ) -> list[tuple[str, float]]:
        """Greedy (beam_size 1) or beam-search argmax decoding -> [(text, log p(text | source))]."""
        if not sources:
            return []
        max_len = max_len or self.config.max_target_len
        memory = self.encode_sources(sources)
        if beam_size <= 1:
            rows = self._greedy(memory, max_len)
        else:
            rows = self._beam(memory, max_len, beam_size)
        return [(self.tokenizer.decode(ids), score) for ids, score in rows]

    def generate(self, sources: Sequence[str], beam_size: int = 1, max_len: int | None = None) -> list[str]:
        return [t for t, _ in self.generate_with_scores(sources, beam_size, max_len)]

    def _greedy(self, memory: Memory, max_len: int) -> list[tuple[list[int], float]]:
        b = memory.hidden.shape[0]
        eos = self.tokenizer.eos_id
        cur = torch.full((b, 1), self.tokenizer.bos_id, dtype=torch.long, device=self.device)
        out: list[list[int]] = [[] for _ in range(b)]
        scores = [0.0] * b
        done = [False] * b
        cache = None
        for _ in range(max_len):
            hidden, cache = self.backbone.decode(memory, input_ids=cur, cache=cache, use_cache=True)
            logp, choose = self._next_log_probs(hidden[:, -1])
            nxt = choose.argmax(-1)
            for i in range(b):
                if not done[i]:
                    tok = int(nxt[i])
                    scores[i] += float(logp[i, tok])
                    out[i].append(tok)
                    done[i] = tok == eos
            if all(done):
                break
            cur = nxt[:, None]
        return [(ids, s) for ids, s in zip(out, scores, strict=True)]

    def _beam(self, memory: Memory, max_len: int, beam: int) -> list[tuple[list[int], float]]:
        # Every live hypothesis has the same length at each step, so the decoder runs on one unpadded
        # batch without a cache (targets are short; re-running the prefix is cheaper than reordering
        # in-place Hugging Face caches).
        b = memory.hidden.shape[0]
        eos, bos = self.tokenizer.eos_id, self.tokenizer.bos_id
        live: list[list[tuple[list[int], float]]] = [[([], 0.0)] for _ in range(b)]
        finished: list[list[tuple[list[int], float]]] = [[] for _ in range(b)]
        for step in range(max_len):
            rows = [(i, h) for i in range(b) for h in live[i]]
            if not rows:
                break
            src = torch.tensor([i for i, _ in rows], dtype=torch.long, device=self.device)
            inp = torch.tensor([[bos] + h[0] for _, h in rows], dtype=torch.long, device=self.device)
            hidden, _ = self.backbone.decode(memory.index_select(src), input_ids=inp)
            logp, choose = self._next_log_probs(hidden[:, -1])
            top_lp, top_id = choose.topk(beam, dim=-1)
            cand: list[list[tuple[float, list[int], float]]] = [[] for _ in range(b)]
            for r, (i, (ids, score)) in enumerate(rows):
                for lp_c, tok in zip(top_lp[r].tolist(), top_id[r].tolist(), strict=True):
                    if lp_c == float("-inf"):
                        continue
                    s = score + float(logp[r, tok])
                    cand[i].append((s, ids + [tok], s))
            last = step == max_len - 1
            for i in range(b):
                new_live = []
                for s, ids, _ in sorted(cand[i], key=lambda c: -c[0])[:beam]:
                    if ids[-1] == eos or last:
                        finished[i].append((ids, s))
                    else:
                        new_live.append((ids, s))
                best_done = max((s for _, s in finished[i]), default=float("-inf"))
                best_live = max((s for _, s in new_live), default=float("-inf"))
                # log-probabilities only decrease as hypotheses grow, so a finished one that beats every
                # live one cannot be overtaken.
                live[i] = [] if best_done >= best_live else new_live
        return [max(f, key=lambda h: h[1]) if f else ([], float("-inf")) for f in finished]
