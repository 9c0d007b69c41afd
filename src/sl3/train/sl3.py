"""Algorithm 1 of the paper, whole: (SL)^3 training by block coordinate ascent on eq. 2-4.

`SL3Trainer.run` reads as the algorithm runs; each phase ends with an atomic checkpoint (so
`sl3 train --resume RUN` continues a killed run):

    it1.segment   first segmentation: the HMM (Appendix B); annotated demos are cut into exactly K segments
    init_q        initialise the proposal model q on the annotated demos (Algorithm 1, "Initialization")
    it1.label     label the unannotated segments with q's argmax (§3 "Labeling")
    it1.update    fit pi_C, pi_E and q to convergence, early stopping on the dev floor plans (§3 "Param update")
    it2.segment   the DP of Algorithm 2 with pi_E's segment scores, on annotated and unannotated demos
    it2.label, it2.update, ... up to T = `algorithm.iterations`

(The first segmentation comes before q's initialisation because q is fit to the annotated demos' segments.)
Inside a phase, the update's fits checkpoint every epoch and the DP and labelling record every finished demo
or batch (`sl3.train.rundir`), so a kill loses little work. Each phase reseeds every RNG from (seed, phase),
so a resumed run reaches the same models as an uninterrupted one. The ablations (paper §4) are flags of the
same run: --no-latent, --gold-alignments, --no-pretrain; the baselines seq2seq and seq2seq2seq train in
`sl3.train.whole_demo`.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import torch

from sl3.errors import UsageError
from sl3.interface import ActionSpec, Demonstration
from sl3.logs import progress, summary
from sl3.policies import Policy
from sl3.segmentation.boundary_model import BoundaryModel, BoundarySettings, fit_boundary_model
from sl3.segmentation.dp import max_alignment
from sl3.segmentation.hmm import PAPER, ActionKinds, HMMConfig, HMMSegmenter
from sl3.segmentation.io import Segmentation, read_segmentations, segmentation_from_json, write_segmentations
from sl3.segmentation.metrics import segmentation_metrics
from sl3.train.config import HMM_CONFIGS
from sl3.train.distributed import World, all_reduce_sum, barrier, shard, unshard
from sl3.train.examples import (
    ViewsOf,
    controller_ll,
    executor_ll,
    gold_segmentation,
    plan_example,
    proposal_examples,
    proposal_inputs,
    proposal_ll,
    q_views,
    relabel,
    segment_examples,
)
from sl3.train.fit import FitSettings, autocast, fit, fits_summary
from sl3.train.rundir import (
    EpochCheckpoints,
    MetricsLog,
    PhaseProgress,
    RunState,
    fingerprint,
    phase_seed,
    seed_everything,
)
from sl3.train.setup import RunData
from sl3.train.stop import deferred_signals

log = logging.getLogger(__name__)


class StopAfterPhase(Exception):
    """Raised (for tests of resumption) after the checkpoint of a chosen phase."""


# ------------------------------------------------------------------------------------------ the HMM start


def hmm_config(name: str, seed: int) -> HMMConfig:
    """'default': sl3's tuned HMM (docs/segmentation.md, 93% on train); 'paper': the paper's plain 3-state
    HMM over the 12 action symbols with a boundary at every change of state (Appendix B)."""
    if name == "default":
        return HMMConfig(seed=seed)
    if name == "paper":
        return dataclasses.replace(PAPER, seed=seed)
    raise UsageError(f"hmm_config {name!r}: expected one of {', '.join(HMM_CONFIGS)}")


def adjust_to_count(boundaries: Sequence[int], n: int, k: int) -> list[int]:
    """Boundaries of exactly k segments (1 <= k <= n) derived from `boundaries`: while there are too many,
    the adjacent pair whose merge is shortest is merged; while too few, the longest segment is split in two at
    its middle. No gold boundary is used."""
    if not 1 <= k <= n:
        raise ValueError(f"cannot cut {n} actions into {k} non-empty segments")
    cuts = [0, *sorted(set(boundaries)), n]
    while len(cuts) - 1 > k:
        # merge the adjacent pair of segments with the shortest combined length (earliest on ties)
        j = min(range(1, len(cuts) - 1), key=lambda i: (cuts[i + 1] - cuts[i - 1], i))
        del cuts[j]
    while len(cuts) - 1 < k:
        j = max(range(len(cuts) - 1), key=lambda i: (cuts[i + 1] - cuts[i], -i))
        mid = (cuts[j] + cuts[j + 1]) // 2
        cuts.insert(j + 1, mid)
    return cuts[1:-1]


def hmm_segmentation(data: RunData, metrics: MetricsLog, phase: str) -> dict[str, Segmentation]:
    """The first segmentation (Algorithm 1, t = 1): an HMM fitted by Baum-Welch (paper Appendix B).

    The HMM is fitted, unsupervised, on the action sequences of the run's train demonstrations. Unannotated
    demos take its segmentation as it is (their number of segments is then inferred, not given). An annotated
    demo comes with K descriptions and no alignment, so its HMM segmentation is adjusted to exactly K segments
    (`adjust_to_count`)."""
    cfg = data.config
    hcfg = hmm_config(cfg.algorithm.hmm, cfg.seed)
    demos = data.all_demos
    # One fit per run, on its train demos' action sequences (each episode once).
    seen: dict[str, list[str]] = {}
    for d in data.train_demos:
        seen.setdefault(d.episode_id, [a.action for a in d.actions])
    # the annotated demos' description counts choose among the Baum-Welch restarts (HMMSegmenter.fit)
    counts = [([a.action for a in d.actions], len(d.descriptions)) for d in data.train_demos
              if d.demo_id in data.annotated_ids]
    segmenter = HMMSegmenter(hcfg, kinds=ActionKinds.of(data.domain.language)).fit(list(seen.values()), counts)
    free = segmenter.segment_many([[a.action for a in d.actions] for d in demos])
    out: dict[str, Segmentation] = {}
    adjusted = 0
    for d, b in zip(demos, free):
        n = len(d.actions)
        if d.demo_id in data.annotated_ids:
            k = len(d.descriptions)
            bb = adjust_to_count(b, n, k)
            adjusted += len(bb) != len(b)
            out[d.demo_id] = Segmentation(d.demo_id, n, tuple(bb), tuple(d.descriptions), "hmm")
        else:
            out[d.demo_id] = Segmentation(d.demo_id, n, tuple(b), None, "hmm")
    metrics.log(phase=phase, event="hmm", config=hcfg.to_json(), demos=len(demos), annotated_adjusted=adjusted,
                restarts=segmenter.restarts)
    return out


# ------------------------------------------------------------------------------------------ segment


def dp_align(executor: Any, demo: Demonstration, labels: Sequence[str], obs: Any, max_len: int
             ) -> tuple[float, tuple[int, ...] | None]:
    """Algorithm 2 for one demonstration under a trained executor: the max-probability monotonic alignment of
    its actions to `labels` (paper §3 "Segmentation", eq. 5) -> (max log pi_E(a, STOP... | labels),
    boundaries), or (-inf, None) when n < m.

    A demo that cannot be cut into m segments of at most `max_len` actions gets the exact DP without the
    length bound (O(n^2 m) for that demo only) rather than being left out.
    """
    n, m = len(demo.actions), len(labels)
    if n < m or m == 0:
        return float("-inf"), None
    length = max_len if n <= m * max_len else n - m + 1
    scores = executor.score_segments(list(labels), list(demo.actions), obs, max_len=length, feasible_only=True)
    ali = max_alignment(scores[None], [n], [m], max_len=length)
    if not bool(ali.feasible[0]):
        return float("-inf"), None
    return float(ali.score[0]), tuple(ali.boundaries(0))


# ------------------------------------------------------------------------------------------ label

# (goal, segment actions, next segment actions, episode id, segment start, view where it ends or None)
Item = tuple[str, tuple[ActionSpec, ...], tuple[ActionSpec, ...] | None, str, int, str | None]
LABEL_BATCH = 64
# what the label phase's progress fingerprint says of its work besides the items: q's greedy argmax in batches
# of LABEL_BATCH items of similar length (the records of runs that batched in item order are not reused)
LABEL_WORK = f"batch {LABEL_BATCH} beam 1 rerank False by length"


def segment_items(demos: Sequence[Demonstration], segs: dict[str, Segmentation], views: ViewsOf | None = None
                  ) -> tuple[list[Item], list[tuple[int, int]]]:
    """The labelling items of every segment of `demos` under `segs`, and each item's (demo index, segment);
    ``views``: what q reads of the observations where it reads them (`sl3.train.examples.q_views`)."""
    items: list[Item] = []
    where: list[tuple[int, int]] = []
    for i, x in enumerate(demos):
        s = segs[x.demo_id]
        for j, ((g, seg, nxt, view), (start, _)) in enumerate(zip(proposal_inputs(x, s, views), s.segments())):
            items.append((g, seg, nxt, x.episode_id, start, view))
            where.append((i, j))
    return items, where


def per_demo(demos: Sequence[Demonstration], segs: dict[str, Segmentation], where: Sequence[tuple[int, int]],
             texts: Sequence[str]) -> list[list[str]]:
    """`texts` (one per item of `segment_items`) regrouped as each demo's labels, in segment order."""
    labels = [[""] * segs[x.demo_id].num_segments for x in demos]
    for (i, j), t in zip(where, texts):
        labels[i][j] = t
    return labels


def label_segments(q: Any, items: Sequence[Item], batch: int = LABEL_BATCH, desc: str = "q", show: bool = True,
                   progress_record: PhaseProgress | None = None) -> list[str]:
    """q's argmax description of each item (§3 "Labeling"), greedy, `batch` items at a time, in the items'
    order. Batches hold items of similar length (segment, then next segment): less padding; on the default
    run's 117,592 unannotated train segments 272 s against 383 s in item order, every label the same
    (docs/experiments/2026-12-21-default-refit-epochs.md).

    With `progress_record` (open on this work), each finished batch is recorded under the index of its first
    item and the batches an earlier attempt finished are reused."""
    order = sorted(range(len(items)), key=lambda i: (len(items[i][1]), -1 if items[i][2] is None else len(items[i][2]), i))
    out = [""] * len(items)  # every slot filled once: `order` is a permutation of the items
    with torch.no_grad():
        for k in progress(range(0, len(items), batch), desc=desc, disable=not show, unit="batch"):
            ids = order[k : k + batch]
            chunk = [items[i] for i in ids]
            done = progress_record.done.get(str(ids[0])) if progress_record is not None else None
            if isinstance(done, list) and len(done) == len(chunk) and all(isinstance(t, str) for t in done):
                texts = done
            else:
                views = None if all(c[5] is None for c in chunk) else [c[5] for c in chunk]
                texts = list(q.propose([c[0] for c in chunk], [list(c[1]) for c in chunk],
                                       [None if c[2] is None else list(c[2]) for c in chunk], views=views))
                if progress_record is not None:
                    progress_record.record(str(ids[0]), texts)
            for i, t in zip(ids, texts):
                out[i] = t
    return out


def item_key(item: Item) -> str:
    """What identifies an item's labelling input in a progress fingerprint: its episode, start and length
    (the actions are the episode's), its goal."""
    return f"{item[3]}:{item[4]}:{len(item[1])}:{item[2] is not None and len(item[2])}:{item[0]}"


# How good q's labels are: each labelled segment of an unannotated demonstration against the human description
# that demonstration has but training never sees (paper §3 "Labeling"). A labelled segment is compared with
# the description of the gold segment that overlaps it most (segments come from the HMM or the DP, so they
# rarely coincide with the gold ones). Two agreements: `exact`, the same text after lower-casing and dropping
# punctuation and extra spaces; `skill`, the domain reads both texts as the same skill (`Domain.skill_of`, e.g.
# ALFRED's subgoal type and object class), with `kind` and `object` for the two halves of a skill that is a
# pair. `skill` needs the domain to have `skill_of`; without it only `exact` is reported.

SkillOf = Callable[[str], Hashable | None]


def normalise(text: str) -> str:
    return " ".join(re.sub(r"[^\w\s]", " ", text.lower()).split())


def gold_description_of(demo: Demonstration, start: int, end: int) -> str | None:
    """The description of the gold segment covering most of actions [start, end) (the first on ties)."""
    if not demo.gold_segments or not demo.descriptions:
        return None
    counts: dict[int, int] = {}
    for g in demo.gold_segments[start:end]:
        counts[g] = counts.get(g, 0) + 1
    if not counts:
        return None
    best = max(counts, key=lambda g: (counts[g], -g))
    return demo.descriptions[best] if 0 <= best < len(demo.descriptions) else None


def label_quality(demos: Sequence[Demonstration], segs: dict[str, Segmentation],
                  skill_of: SkillOf | None = None) -> dict[str, Any]:
    """Agreement of the segmentations' labels with the demos' own descriptions, over labelled segments.

    Returns {"segments": N, "exact": fraction, and with `skill_of`: "skill", "kind", "object",
    "parsed": fraction of gold descriptions the domain reads as a skill, "by_kind": {gold kind: {"segments",
    "kind", "object"}} (where the skills are (kind, object) pairs: which kinds of step q names wrongly)};
    fractions are None when N = 0.
    """
    n = exact = skill = kind = obj = parsed = 0
    per: dict[str, list[int]] = {}  # gold kind -> [segments, kind right, object right]
    for d in demos:
        s = segs.get(d.demo_id)
        if s is None or s.labels is None:
            continue
        for (a, b), label in zip(s.segments(), s.labels):
            gold = gold_description_of(d, a, b)
            if gold is None:
                continue
            n += 1
            exact += normalise(label) == normalise(gold)
            if skill_of is None:
                continue
            want, got = skill_of(gold), skill_of(label)
            if want is None:
                continue
            parsed += 1
            skill += got == want
            if isinstance(want, tuple) and len(want) == 2:
                row = per.setdefault(str(want[0]), [0, 0, 0])
                row[0] += 1
                if isinstance(got, tuple) and len(got) == 2:
                    kind += got[0] == want[0]
                    obj += got[1] == want[1]
                    row[1] += got[0] == want[0]
                    row[2] += got[1] == want[1]
    out: dict[str, Any] = {"segments": n, "exact": round(exact / n, 4) if n else None}
    if skill_of is not None:
        out["parsed"] = round(parsed / n, 4) if n else None
        for name, v in (("skill", skill), ("kind", kind), ("object", obj)):
            out[name] = round(v / parsed, 4) if parsed else None
        out["by_kind"] = {k: {"segments": r[0], "kind": round(r[1] / r[0], 4), "object": round(r[2] / r[0], 4)}
                          for k, r in sorted(per.items())}
    return out


def _percent(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


# ------------------------------------------------------------------------------------------ Algorithm 1


@dataclass
class SL3Trainer:
    data: RunData
    policy: Policy
    run_dir: Path
    world: World
    log: MetricsLog
    segs: dict[str, Segmentation] = field(default_factory=dict)

    @property
    def cfg(self):  # noqa: ANN201
        return self.data.config

    def run(self, state: RunState, stop_after: str | None = None) -> None:
        """Algorithm 1: initialise, then T iterations of segment, label, update. The phases the run's
        state.json lists as done are skipped (their segmentations and models are reloaded)."""

        def phase(name: str, step: Callable[[str], str], saves_models: bool = False) -> None:
            self.run_phase(state, name, step, saves_models, stop_after)

        self.restore(state.done)
        phase("it1.segment", self.first_segmentation)
        phase("init_q", self.init_q, saves_models=True)
        phase("it1.label", self.label)
        phase("it1.update", self.update, saves_models=True)
        for t in range(2, self.cfg.algorithm.iterations + 1):
            phase(f"it{t}.segment", self.segment)
            phase(f"it{t}.label", self.label)
            phase(f"it{t}.update", self.update, saves_models=True)

    # ---------------------------------------------------------------- init

    def first_segmentation(self, phase: str) -> str:
        """t = 1: the HMM's segmentation (Appendix B), or the gold one with --gold-alignments."""
        self.segs = self.gold_segmentation() if self.cfg.algorithm.gold_alignments else \
            hmm_segmentation(self.data, self.log, phase)
        return self.log_segmentation(phase)

    def init_q(self, phase: str) -> str:
        """q's initialisation on the annotated demos' segments and descriptions (Algorithm 1, "Initialization").
        A run with nothing to label (every demonstration annotated, or no_latent) has no use for q: it is
        dropped untrained, and the run saves none (`sl3 segment` then keeps pi_C's steps as labels)."""
        if not self.to_label:
            self.policy.proposal = None
            reason = "no_latent: q labels nothing" if self.cfg.algorithm.no_latent else \
                "every demonstration is annotated: q labels nothing"
            self.log.log(phase=phase, model="q", event="skipped", reason=reason)
            return f"q not trained ({reason})"
        d = self.data
        train = [x for x in d.train_demos if x.demo_id in d.annotated_ids]
        dev = [x for x in d.dev_demos if x.demo_id in d.annotated_ids]
        _, _, props = self.examples(train)
        _, _, dev_props = self.examples(dev)
        seed = phase_seed(self.cfg.seed, phase)
        done = fit(self.policy.proposal, proposal_ll, props, dev_props,
                   self.fit_settings(seed, self.cfg.optim.q_init_epochs), "q", self.log, self.world, phase,
                   self.epoch_checkpoints(phase))
        return fits_summary([done])

    # ---------------------------------------------------------------- segment

    def segment(self, phase: str) -> str:
        """t > 1: Algorithm 2 under pi_E's segment scores (`dp_segment`), or the gold segmentation."""
        self.segs = self.gold_segmentation() if self.cfg.algorithm.gold_alignments else self.dp_segment(phase)
        return self.log_segmentation(phase)

    def gold_segmentation(self) -> dict[str, Segmentation]:
        """The domain's gold segments (the gold-alignments ablation, Table 3); unannotated demos keep the labels
        they have where the count agrees."""
        d = self.data
        new = {x.demo_id: gold_segmentation(x, with_labels=x.demo_id in d.annotated_ids) for x in d.all_demos}
        for x in d.all_demos:
            if x.demo_id not in d.annotated_ids and x.demo_id in self.segs:
                new[x.demo_id] = relabel(new[x.demo_id], self.segs[x.demo_id].labels
                                         if self.segs[x.demo_id].num_segments == new[x.demo_id].num_segments
                                         else None)
        return new

    def dp_targets(self) -> list[Demonstration]:
        d = self.data
        pool = d.all_demos if self.cfg.algorithm.dp_dev else d.train_demos
        return [x for x in pool if x.demo_id in d.annotated_ids or not self.cfg.algorithm.no_latent]

    def dp_segment(self, phase: str) -> dict[str, Segmentation]:
        """Segment every demo by Algorithm 2 under pi_E's segment scores.

        Annotated demos are aligned to their given descriptions, an unannotated demo to its current labels:
        coordinate ascent on eq. 2 over the alignments alpha.

        With `segment_count` "model" (sl3's choice beside the paper's), the annotated demos are aligned first,
        a boundary model is fit to their new segmentations (`sl3.segmentation.boundary_model`), and it gives
        each unannotated demo its number of segments and boundaries; the label phase that follows labels the
        new segments.
        """
        ex = self.policy.executor
        assert ex is not None
        ex.eval()
        targets = self.dp_targets()
        new = dict(self.segs)
        a = self.cfg.algorithm
        if a.segment_count == "labels" or a.no_latent:
            new.update({s.demo_id: s for s in self.dp_demos(targets, phase)})
            return new
        annotated = [x for x in targets if x.demo_id in self.data.annotated_ids]
        new.update({s.demo_id: s for s in self.dp_demos(annotated, phase, "dp_annotated")})
        train_ids = {x.demo_id for x in self.data.train_demos}
        fit_on = [x for x in annotated if x.demo_id in train_ids] or annotated
        model = self.boundary_model(fit_on, new, phase)
        unannotated = [x for x in targets if x.demo_id not in self.data.annotated_ids]
        new.update({s.demo_id: s for s in self.count_segment(unannotated, model, phase)})
        return new

    def align(self, demo: Demonstration, labels: Sequence[str]) -> tuple[float, tuple[int, ...] | None]:
        with autocast(self.cfg.optim.precision, self.cfg.device):
            return dp_align(self.policy.executor, demo, labels, self.data.store.demo(demo.episode_id),
                            self.cfg.model.max_segment_len)

    def dp_demos(self, targets: Sequence[Demonstration], phase: str, unit: str = "dp") -> list[Segmentation]:
        """Algorithm 2 for each target, sharded over the ranks; in the targets' order. A demo with fewer
        actions than labels (no alignment) keeps its previous boundaries.

        Each finished demo is recorded (`progress_record`), so a killed phase resumes after its last one."""
        mine = shard(targets, self.world)
        parts = [f"{x.demo_id}\t{chr(31).join(self.segs[x.demo_id].labels or ())}" for x in mine]
        out: list[Segmentation] = []
        with self.progress_record(phase, unit, parts) as prog:
            for demo in progress(mine, desc=f"{phase} {unit}", disable=not self.world.is_main, unit="demo"):
                seg = self.reuse(prog, demo.demo_id)
                if seg is None:
                    old = self.segs[demo.demo_id]
                    annotated = demo.demo_id in self.data.annotated_ids
                    labels = tuple(demo.descriptions if annotated else old.labels or ())
                    _, bounds = self.align(demo, labels)
                    seg = relabel(old, labels or None, "dp") if bounds is None else \
                        Segmentation(demo.demo_id, len(demo.actions), bounds, labels, "dp")
                    prog.record(demo.demo_id, {"segmentation": seg.to_json()})
                out.append(seg)
        merged = unshard(out, len(targets), self.world)
        self.log.log(phase=phase if unit == "dp" else f"{phase} annotated", event="dp", demos=len(targets))
        return merged

    @staticmethod
    def reuse(prog: PhaseProgress, demo_id: str) -> Segmentation | None:
        """The segmentation an earlier attempt of the phase recorded for `demo_id`, if it is sound."""
        rec = prog.done.get(demo_id)
        if rec is None:
            return None
        try:
            seg = segmentation_from_json(rec["segmentation"])
        except (ValueError, KeyError, TypeError):
            log.warning("%s: the record of %s is not a segmentation; it is recomputed", prog.path, demo_id)
            return None
        return seg if seg.demo_id == demo_id else None

    def boundary_model(self, demos: Sequence[Demonstration], segs: dict[str, Segmentation],
                       phase: str) -> BoundaryModel:
        """Fit the boundary model to the annotated demos' current segmentations (every rank alike)."""
        settings = BoundarySettings(d=self.cfg.model.d_model, seed=phase_seed(self.cfg.seed, phase))
        model, losses = fit_boundary_model([x.actions for x in demos], [segs[x.demo_id].boundaries for x in demos],
                                           settings)
        self.log.log(phase=phase, event="boundary_model", demos=len(demos), epoch_loss=[round(v, 5) for v in losses])
        return model

    def count_segment(self, targets: Sequence[Demonstration], model: BoundaryModel,
                      phase: str) -> list[Segmentation]:
        """The boundary model's segmentation of each unannotated target, sharded over the ranks; in the
        targets' order. A demo keeps its labels where their number is the model's count (else the label
        phase labels its new segments). One fast pass of the model: nothing to record for a resume."""
        mine = shard(targets, self.world)
        predicted = model.boundaries([x.actions for x in mine])
        out: list[Segmentation] = []
        changed = 0
        for demo, bounds in progress(list(zip(mine, predicted)), desc=f"{phase} boundary model",
                                     disable=not self.world.is_main, unit="demo"):
            old = self.segs[demo.demo_id]
            labels = tuple(old.labels or ())
            changed += len(bounds) + 1 != old.num_segments
            keep = labels if labels and len(bounds) + 1 == len(labels) else None
            out.append(Segmentation(demo.demo_id, len(demo.actions), tuple(bounds), keep, "boundary_model"))
        merged = unshard(out, len(targets), self.world)
        self.log.log(phase=phase, event="boundary_segmentation", demos=len(targets),
                     count_changed=int(all_reduce_sum(changed, self.world)))
        return merged

    def log_segmentation(self, phase: str) -> str:
        """Segmentation accuracy against gold (docs/design.md §5): the evidence that latent inference works."""
        d = self.data
        groups = {
            "unannotated": [x for x in d.train_demos if x.demo_id not in d.annotated_ids],
            "annotated": [x for x in d.train_demos if x.demo_id in d.annotated_ids],
        }
        rec: dict[str, Any] = {"phase": phase, "event": "segmentation"}
        for name, demos in groups.items():
            demos = [x for x in demos if x.demo_id in self.segs]
            if not demos:
                continue
            m = segmentation_metrics([self.segs[x.demo_id].boundaries for x in demos],
                                     [x.gold_boundaries for x in demos], [len(x.actions) for x in demos])
            rec[name] = {k: round(v, 4) if isinstance(v, float) else v for k, v in m.items()}
        self.log.log(**rec)
        parts = [f"{k} segmentation {_percent(v['accuracy'])} ({v['n_demos']} demos)" for k, v in rec.items()
                 if isinstance(v, dict)]
        return ", ".join([f"{len(self.segs)} demos", *parts])

    # ---------------------------------------------------------------- label

    def label(self, phase: str) -> str:
        """q's argmax description for every segment of the unannotated demos (§3 "Labeling")."""
        d = self.data
        targets = self.to_label
        items: list[Item] = []
        if targets:
            q = self.policy.proposal
            assert q is not None
            q.eval()
            mine = shard(targets, self.world)
            items, where = segment_items(mine, self.segs, self.q_views)
            parts = [LABEL_WORK, *(item_key(it) for it in items)]
            with autocast(self.cfg.optim.precision, self.cfg.device), \
                    self.progress_record(phase, "labels", parts) as prog:
                texts = label_segments(q, items, LABEL_BATCH, desc=f"{phase} q", show=self.world.is_main,
                                       progress_record=prog)
            out = [relabel(self.segs[x.demo_id], lab) for x, lab in zip(mine, per_demo(mine, self.segs, where, texts))]
            merged = unshard(out, len(targets), self.world)
            self.segs.update({s.demo_id: s for s in merged})
        for x in d.all_demos:  # annotated demos keep their given descriptions
            if x.demo_id in d.annotated_ids:
                self.segs[x.demo_id] = relabel(self.segs[x.demo_id], x.descriptions)
        self.log.log(phase=phase, event="label", demos=len(targets), segments=len(items))
        text = f"q labelled {len(items)} segments of {len(targets)} demos"
        quality = self.log_label_quality(phase)
        return text if quality is None else f"{text}; vs the held-back descriptions: {quality}"

    @cached_property
    def to_label(self) -> list[Demonstration]:
        """The demonstrations q labels: the unannotated ones, train and dev (none under no_latent)."""
        if self.cfg.algorithm.no_latent:
            return []
        return [x for x in self.data.all_demos if x.demo_id not in self.data.annotated_ids]

    def log_label_quality(self, phase: str) -> str | None:
        """q's labels of the unannotated train demos against their held-back human descriptions."""
        d = self.data
        demos = [x for x in d.train_demos if x.demo_id not in d.annotated_ids]
        if not demos or self.cfg.algorithm.no_latent:
            return None
        rec = label_quality(demos, self.segs, getattr(d.domain, "skill_of", None))
        self.log.log(phase=phase, event="label_quality", unannotated=rec)
        return ", ".join(f"{k} {_percent(rec[k])}" for k in ("exact", "skill") if k in rec)

    @cached_property
    def q_views(self) -> ViewsOf | None:
        """What q reads of the observations (`model.q_view`): the view where each segment ends; else None.
        One reader for the run, so that each segment end is described once."""
        return q_views(self.cfg.model, self.data.store, self.data.domain)

    # ---------------------------------------------------------------- update

    def update(self, phase: str) -> str:
        """Fit pi_C, pi_E and q to the current segmentations and labels (§3 "Param update")."""
        d = self.data
        seed = phase_seed(self.cfg.seed, phase)
        plans, segs, props = self.examples(self.update_demos(d.train_demos))
        dplans, dsegs, dprops = self.examples(self.update_demos(d.dev_demos))
        ck = self.epoch_checkpoints(phase)
        fits = [fit(self.policy.controller, controller_ll, plans, dplans,
                    self.fit_settings(seed + 1, self.cfg.optim.controller_epochs), "pi_C", self.log, self.world,
                    phase, ck),
                fit(self.policy.executor, executor_ll(d.store), segs, dsegs,
                    self.fit_settings(seed + 2, self.executor_epochs(phase)), "pi_E", self.log, self.world, phase,
                    ck)]
        if self.policy.proposal is None or not self.to_label:
            self.log.log(phase=phase, model="q", event="skipped", reason="q labels nothing in this run")
            return fits_summary(fits) + "; no q (it labels nothing in this run)"
        if phase == f"it{self.cfg.algorithm.iterations}.update" and not self.cfg.algorithm.final_q_update:
            self.log.log(phase=phase, model="q", event="skipped", reason="final_q_update is off")
            return fits_summary(fits) + "; q not refit (final_q_update is off)"
        fits.append(fit(self.policy.proposal, proposal_ll, props, dprops,
                        self.fit_settings(seed + 3, self.cfg.optim.q_epochs), "q", self.log, self.world, phase, ck))
        return fits_summary(fits)

    def executor_epochs(self, phase: str) -> int:
        """pi_E's epochs in `phase`: max_epochs in the first update; refit_epochs (when set) in the later ones,
        whose fit starts from the model the previous iteration left."""
        c = self.cfg.optim
        return c.refit_epochs if c.refit_epochs is not None and phase != "it1.update" else c.max_epochs

    def update_demos(self, pool: Sequence[Demonstration]) -> list[Demonstration]:
        if self.cfg.algorithm.no_latent:
            return [x for x in pool if x.demo_id in self.data.annotated_ids]
        return list(pool)

    def examples(self, demos: Sequence[Demonstration]) -> tuple[list[Any], list[Any], list[Any]]:
        """The labelled demos' examples of pi_C, pi_E and q."""
        plans, segs, props = [], [], []
        views = self.q_views
        for x in demos:
            s = self.segs.get(x.demo_id)
            if s is None or s.labels is None:
                continue
            plans.append(plan_example(x, s))
            segs.extend(segment_examples(x, s))
            props.extend(proposal_examples(x, s, views))
        return plans, segs, props

    def fit_settings(self, seed: int, epochs: int | None = None) -> FitSettings:
        c = self.cfg.optim
        return FitSettings(lr=c.lr, weight_decay=c.weight_decay, batch_size=c.batch_size,
                           max_epochs=epochs or c.max_epochs, patience=c.patience, seed=seed,
                           bucket_by_length=c.bucket_by_length, precision=c.precision,
                           checkpoint_minutes=c.checkpoint_minutes)

    # ---------------------------------------------------------------- phases and their records

    def run_phase(self, state: RunState, phase: str, step: Callable[[str], str], saves_models: bool,
                  stop_after: str | None) -> None:
        """One phase: skipped when state.json lists it; else every RNG reseeded from (seed, phase), `step`
        run, the phase's checkpoint written and its summary logged."""
        if phase in state.done:
            return
        seed_everything(phase_seed(self.cfg.seed, phase))
        log.info("phase %s", phase)
        self.log.log(phase=phase, event="start")
        text = step(phase)
        self.checkpoint(phase, state, saves_models)
        self.log.log(phase=phase, event="done")
        summary(log, f"{phase}: {text}")
        if stop_after == phase:
            raise StopAfterPhase(phase)

    def seg_path(self, phase: str) -> Path:
        it, step = phase.split(".")
        name = f"{it}.jsonl" if step == "label" else f"{it}.{step}.jsonl"
        return self.run_dir / "segmentations" / name

    def restore(self, done: Sequence[str]) -> None:
        """Reload the latest segmentations written by the completed phases."""
        for phase in reversed(done):
            if phase.endswith((".segment", ".label")) and self.seg_path(phase).exists():
                self.segs = {s.demo_id: s for s in read_segmentations(self.seg_path(phase))}
                return

    def checkpoint(self, phase: str, state: RunState, wrote_models: bool) -> None:
        # one commit: a signal waits for its end (sl3.train.stop), so a stop never leaves a model directory
        # swapped out halfway or a phase's records without its state
        with deferred_signals():
            if self.world.is_main:
                if phase.endswith((".segment", ".label")):
                    order = [d.demo_id for d in self.data.all_demos if d.demo_id in self.segs]
                    write_segmentations(self.seg_path(phase), (self.segs[i] for i in order),
                                        self.data.segmentations_header)
                if wrote_models:
                    self.policy.save(self.run_dir)
                state.done.append(phase)
                state.save(self.run_dir)
            barrier(self.world)
            self.epoch_checkpoints(phase).clear()  # the phase's own checkpoint holds everything now

    def epoch_checkpoints(self, phase: str) -> EpochCheckpoints:
        return EpochCheckpoints(self.run_dir / "checkpoints" / phase, self.world)

    def progress_record(self, phase: str, unit: str, parts: Sequence[str]) -> PhaseProgress:
        """This rank's record of the finished items of `unit` in `phase` (`sl3.train.rundir.PhaseProgress`)."""
        return PhaseProgress(self.run_dir / "checkpoints" / phase, unit, self.world.rank,
                             fingerprint([phase, unit, f"{self.world.rank}/{self.world.size}", *parts]))


__all__ = ["SL3Trainer", "StopAfterPhase", "adjust_to_count", "dp_align", "hmm_config", "label_quality",
           "label_segments"]
