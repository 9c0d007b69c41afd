"""Algorithm 2 for one demonstration under a trained executor: the max-probability monotonic alignment of
its actions to a sequence of descriptions (paper §3 "Segmentation", eq. 5)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sl3.alfred.demos import Demonstration
from sl3.segment.dp import max_alignment
from sl3.segment.io import Segmentation
from sl3.train.examples import demo_specs


def dp_align(executor: Any, demo: Demonstration, labels: Sequence[str], obs: Any, max_len: int
             ) -> tuple[float, tuple[int, ...] | None]:
    """(max log pi_E(a, STOP... | labels), boundaries), or (-inf, None) when n < m.

    A demo that cannot be cut into m segments of at most `max_len` actions gets the exact DP without the
    length bound (O(n^2 m) for that demo only) rather than being left out.
    """
    n, m = len(demo.actions), len(labels)
    if n < m or m == 0:
        return float("-inf"), None
    length = max_len if n <= m * max_len else n - m + 1
    scores = executor.score_segments(list(labels), list(demo_specs(demo)), obs, max_len=length)
    ali = max_alignment(scores[None], [n], [m], max_len=length)
    if not bool(ali.feasible[0]):
        return float("-inf"), None
    return float(ali.score[0]), tuple(ali.boundaries(0))


def load_segmenter(run: str | Path) -> Callable[[Sequence[Demonstration]], list[Segmentation]]:
    """`sl3 segment --method dp --run RUN`: align each demonstration to its own (gold) descriptions with the
    run's trained executor."""
    import torch

    from sl3.evaluate.runner import cache_dir, load_agent

    agent, cfg = load_agent(Path(run))

    def segment(demos: Sequence[Demonstration]) -> list[Segmentation]:
        import hashlib

        from sl3.alfred.paths import resolve_data_dir
        from sl3.train.observations import build_store

        ids = "".join(sorted({d.trajectory.task_id for d in demos}))
        split = demos[0].trajectory.split if demos else "split"
        path = cache_dir() / f"obs-{split}-{hashlib.sha256(ids.encode()).hexdigest()[:12]}.npz"
        store = build_store({d.trajectory.task_id: d.trajectory for d in demos}.values(), resolve_data_dir(cfg.data), path)
        out = []
        with torch.no_grad():
            for d in demos:
                _, b = dp_align(agent.executor, d, d.descriptions, store.demo(d.trajectory.task_id), cfg.max_segment_len)
                out.append(Segmentation(d.demo_id, len(d.actions), b or (), tuple(d.descriptions), "dp"))
        return out

    return segment
