"""Segment scores of one demonstration for the segmentation DP (paper Algorithm 2, section 3).

The DP (`sl3.segmentation.dp`) needs S[k, l, j] = log pi_E(a_{k+1}..a_{k+l+1}, STOP | tau_j, o) for every
segment start k, length l + 1 <= L and description j: about n L m segments. Because the decoder is causal,
one teacher-forced pass over the window of the L actions after k gives every segment starting at k at
once: the cumulative action log-probability up to each step boundary plus the STOP log-probability read
at that boundary. So the cost is n m passes (not n L m), batched in chunks bounded by decoder positions.

With ``feasible_only`` (what the DP asks for) the passes that no monotonic alignment of all m
descriptions can use are skipped, and each window stops where the remaining descriptions would no longer
fit: segment j (0-based) can start at k only if the j segments before it fit in k actions (j <= k <= jL)
and the m - j from it in the other n - k (m - j <= n - k <= (m - j)L), and it is at most
n - k - (m - j - 1) actions long. The decoder is causal, so a shorter window leaves the scores it does
compute unchanged; the skipped entries stay -inf, where the DP could never read them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from sl3.interface.actions import ActionSpec
from sl3.interface.observations import Observations
from sl3.models.backbones import Memory
from sl3.models.executor.model import ExecutorModel, StepTokens

Job = tuple[int, int]  # (segment start k, description j)


def feasible_jobs(n: int, m: int, max_len: int) -> dict[Job, int]:
    """{(k, j): longest usable window} for the segment starts k and descriptions j that some monotonic
    alignment of n actions to m descriptions, every segment 1..max_len actions, can use (module docstring)."""
    out: dict[Job, int] = {}
    for j in range(m):
        rest = m - j  # descriptions j .. m-1
        for k in range(max(j, n - rest * max_len), min(j * max_len, n - rest) + 1):
            out[(k, j)] = min(max_len, n - k - (rest - 1))
    return out


def plan_chunks(jobs: Sequence[Job], lengths: dict[Job, int], max_tokens: int) -> list[list[Job]]:
    """Group consecutive jobs into chunks whose padded size (jobs x longest window, in decoder positions)
    stays within ``max_tokens``; a chunk always holds at least one job. ``lengths[job]``: decoder length of
    the job's window."""
    chunks: list[list[Job]] = []
    i = 0
    while i < len(jobs):
        chunk = [jobs[i]]
        longest = lengths[jobs[i]]
        i += 1
        while i < len(jobs) and (len(chunk) + 1) * max(longest, lengths[jobs[i]]) <= max_tokens:
            longest = max(longest, lengths[jobs[i]])
            chunk.append(jobs[i])
            i += 1
        chunks.append(chunk)
    return chunks


class SegmentScoring(ExecutorModel):
    """`score_segments` on top of the executor's teacher-forced decoder pass."""

    @torch.no_grad()
    def score_segments(
        self,
        descriptions: Sequence[str],
        actions: Sequence[ActionSpec],
        observations: Any,
        max_len: int | None = None,
        max_tokens: int | None = None,
        feasible_only: bool = False,
    ) -> Tensor:
        """Segment scores of one demonstration for the segmentation DP (paper Algorithm 2).

        Returns S float32 (n, L, m) on the CPU: S[k, l, j] = log pi_E(a_{k+1}..a_{k+l+1}, STOP | tau_j, o)
        (actions 1-based: the segment (k, k+l+1]), -inf where k + l + 1 > n. L = max_len or
        config.max_segment_len. ``observations``: T = n + 1 steps (T = n reuses the last for the final
        STOP). One decoder pass per (start k, description j) over the window of the next L actions, batched
        in chunks of at most ``max_tokens`` decoder positions (default: float32 logits of a chunk <= 256 MB).
        ``feasible_only``: only the (k, j) and lengths a monotonic alignment of all m descriptions can use
        (`feasible_jobs`); the rest stay -inf.
        """
        obs = Observations.coerce(observations)
        n, m = len(actions), len(descriptions)
        big_l = max_len or self.config.max_segment_len
        out = torch.full((n, big_l, m), float("-inf"))
        if n == 0 or m == 0:
            return out
        memory = self.encode_descriptions(descriptions)
        steps = obs.select(torch.arange(n + 1)).to(self.device)
        queries = self.goal_queries(memory)
        if queries is None:  # the same embeddings under every description
            obs_all = self.embed_observations(steps).expand(m, -1, -1)
        else:  # the objects encoded once, pooled under each description (goal match)
            obs_all = self.obs_encoder.forward_queries(steps.obs_feats, steps.obs_mask, steps.state_feats, queries)
        toks = [self.codec.step_tokens(a) for a in actions]
        vocab = self.logits(memory.hidden[:1, :1]).shape[-1]
        if max_tokens is None:
            # bound the float32 logits of one chunk to about 256 MB
            max_tokens = max(64, (1 << 26) // vocab)
        if feasible_only:
            # k-major order, as below: neighbouring jobs have windows of similar length
            win = dict(sorted(feasible_jobs(n, m, big_l).items()))
        else:
            win = {(k, j): min(big_l, n - k) for k in range(n) for j in range(m)}
        jobs = list(win)
        lens = {job: sum(len(t) for t in toks[job[0] : job[0] + w]) + 1 for job, w in win.items()}
        for chunk in plan_chunks(jobs, lens, max_tokens):
            self._score_chunk(chunk, memory, toks, obs_all, win, out)
        return out

    def _score_chunk(
        self,
        chunk: Sequence[Job],
        memory: Memory,
        toks: Sequence[StepTokens],
        obs_all: Tensor,
        win: dict[Job, int],
        out: Tensor,
    ) -> None:
        """Fill out[k, :, j] for the chunk's jobs from one teacher-forced pass over their windows.

        obs_all: (m, n + 1, d_model) observation embeddings of the demonstration under each description;
        win[(k, j)]: actions in the job's window (<= L).
        """
        ks = [k for k, _ in chunk]
        js = torch.tensor([j for _, j in chunk], dtype=torch.long, device=self.device)
        windows = [toks[k : k + win[job]] for job, k in zip(chunk, ks)]
        obs_e = [obs_all[j, k : k + win[job] + 1] for job, k, j in zip(chunk, ks, js.tolist())]
        logits, tgt, mask, starts = self.decode_windows(memory.index_select(js), windows, obs_e)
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
