"""Algorithm 1 of the paper, whole: (SL)^3 training by block coordinate ascent on eq. 2-4.

Phases, each followed by an atomic checkpoint (so `sl3 train --resume RUN` continues a killed run):

    it1.segment   first segmentation: the HMM (Appendix B); annotated demos are cut into exactly K segments
    init_q        initialise q on the annotated demos (Algorithm 1, "Initialization")
    it1.label     label the unannotated segments with q's argmax (§3 "Labeling")
    it1.update    fit pi_C, pi_E and q to convergence, early stopping on the dev floor plans (§3 "Param update")
    it2.segment   the DP of Algorithm 2 with pi_E's segment scores, on annotated and unannotated demos
    it2.label, it2.update, ...

(The first segmentation comes before q's initialisation because q is fit to the annotated demos' segments.)
Inside a phase, the update's fits checkpoint every epoch (`sl3.train.epoch_checkpoint`) and the DP and
labelling record every finished demo or batch (`sl3.train.phase_progress`), so a kill loses little work.
Each phase reseeds every RNG from (seed, phase), so a resumed run reaches the same models as an
uninterrupted one. Variants and ablations (paper §4) are flags of the same run: --no-latent,
--gold-alignments, --no-pretrain; the baselines seq2seq and seq2seq2seq train in `sl3.train.whole_demo`.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import torch
from tqdm.auto import tqdm

from sl3.domain import Demonstration
from sl3.policies import Policy
from sl3.segment.boundary_model import BoundaryModel, BoundarySettings, fit_boundary_model
from sl3.segment.io import Segmentation, read_segmentations, segmentation_from_json, write_segmentations
from sl3.segment.metrics import segmentation_metrics
from sl3.train.align import dp_align
from sl3.train.checkpoint import MetricsLog, RunState
from sl3.train.distributed import World, all_reduce_sum, barrier, shard, unshard
from sl3.train.epoch_checkpoint import EpochCheckpoints
from sl3.train.examples import (
    gold_segmentation,
    plan_example,
    proposal_examples,
    relabel,
    segment_examples,
)
from sl3.train.fit import FitSettings, fit
from sl3.train.label_quality import label_quality
from sl3.train.labelling import item_key, label_segments, per_demo, segment_items
from sl3.train.likelihoods import controller_ll, executor_ll, proposal_ll
from sl3.train.phase_progress import PhaseProgress, fingerprint
from sl3.train.precision import autocast
from sl3.train.seeding import phase_seed, seed_everything
from sl3.train.setup import RunData

log = logging.getLogger(__name__)


class StopAfterPhase(Exception):
    """Raised (for tests of resumption) after the checkpoint of a chosen phase."""


def sl3_phases(iterations: int) -> list[str]:
    phases = ["it1.segment", "init_q", "it1.label", "it1.update"]
    for t in range(2, iterations + 1):
        phases += [f"it{t}.segment", f"it{t}.label", f"it{t}.update"]
    return phases


@dataclass
class SL3Trainer:
    data: RunData
    policy: Policy
    run_dir: Path
    world: World
    log: MetricsLog
    segs: dict[str, Segmentation] = field(default_factory=dict)

    @staticmethod
    def phases(cfg: Any) -> list[str]:
        return sl3_phases(cfg.algorithm.iterations)

    @property
    def cfg(self):  # noqa: ANN201
        return self.data.config

    # ------------------------------------------------------------------ bookkeeping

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
        if self.world.is_main:
            if phase.endswith((".segment", ".label")):
                order = [d.demo_id for d in self.data.all_demos if d.demo_id in self.segs]
                write_segmentations(self.seg_path(phase), (self.segs[i] for i in order))
            if wrote_models:
                self.policy.save(self.run_dir)
            state.done.append(phase)
            state.save(self.run_dir)
        barrier(self.world)
        self.epoch_checkpoints(phase).clear()  # the phase's own checkpoint holds everything now

    def epoch_checkpoints(self, phase: str) -> EpochCheckpoints:
        return EpochCheckpoints(self.run_dir / "checkpoints" / phase, self.world)

    def fit_settings(self, seed: int, epochs: int | None = None) -> FitSettings:
        c = self.cfg.optim
        return FitSettings(lr=c.lr, weight_decay=c.weight_decay, batch_size=c.batch_size,
                           max_epochs=epochs or c.max_epochs, patience=c.patience, seed=seed,
                           bucket_by_length=c.bucket_by_length, precision=c.precision)

    # ------------------------------------------------------------------ phases

    def segment(self, it: int, phase: str) -> None:
        d = self.data
        if self.cfg.algorithm.gold_alignments:
            new = {x.demo_id: gold_segmentation(x, with_labels=x.demo_id in d.annotated_ids) for x in d.all_demos}
            for x in d.all_demos:
                if x.demo_id not in d.annotated_ids and x.demo_id in self.segs:
                    new[x.demo_id] = relabel(new[x.demo_id], self.segs[x.demo_id].labels
                                             if self.segs[x.demo_id].num_segments == new[x.demo_id].num_segments
                                             else None)
            self.segs = new
        elif it == 1:
            from sl3.train.initial import first_segmentation

            self.segs = first_segmentation(d, self.world, self.log, phase)
        else:
            self.segs = self.dp_segment(phase)
        self.log_segmentation(phase)

    def dp_targets(self) -> list[Demonstration]:
        d = self.data
        pool = d.all_demos if self.cfg.algorithm.dp_dev else d.train_demos
        return [x for x in pool if x.demo_id in d.annotated_ids or not self.cfg.algorithm.no_latent]

    def align(self, demo: Demonstration, labels: Sequence[str]) -> tuple[float, tuple[int, ...] | None]:
        with autocast(self.cfg.optim.precision, self.cfg.device):
            return dp_align(self.policy.executor, demo, labels, self.data.store.demo(demo.episode_id),
                            self.cfg.model.max_segment_len)

    def plan_candidates(self, demos: Sequence[Demonstration]) -> dict[str, list[str]]:
        """pi_C's greedy plan for each demo's goal."""
        ctl = self.policy.controller
        out: dict[str, list[str]] = {}
        if ctl is None or not demos:
            return out
        ctl.eval()
        bs = 64
        with torch.no_grad():
            for i in range(0, len(demos), bs):
                chunk = demos[i : i + bs]
                plans = ctl.plans([x.goal for x in chunk])
                for x, p in zip(chunk, plans):
                    out[x.demo_id] = p
        return out

    def dp_segment(self, phase: str) -> dict[str, Segmentation]:
        """Segment every demo by Algorithm 2 under pi_E's segment scores.

        Annotated demos are aligned to their given descriptions. An unannotated demo is aligned to its
        current labels and, when `relabel_with_plans` is set and pi_C's plan for its goal has another number
        of steps, also to that plan; the
        (labels, alignment) pair with the higher joint log-likelihood log pi_C(tau | g) + log pi_E(a | tau)
        (paper eq. 1) is kept. That is still coordinate ascent on eq. 2 (a better tau and alpha are never
        rejected), and it lets the number of segments of an unannotated demo move away from the HMM's.

        With `segment_count` "model" or "model_dp" (sl3's choice beside the paper's), the annotated demos
        are aligned first, a boundary model is fit to their new segmentations
        (`sl3.segment.boundary_model`), and it gives each unannotated demo its number of segments and
        boundaries ("model"); "model_dp" lets pi_E's DP place the boundaries wherever the model's count
        equals that of the demo's labels. The label phase that follows labels the new segments.
        """
        ex = self.policy.executor
        assert ex is not None
        ex.eval()
        targets = self.dp_targets()
        new = dict(self.segs)
        a = self.cfg.algorithm
        by_model = a.segment_count != "labels" and not a.no_latent
        if not by_model:
            new.update({s.demo_id: s for s in self.dp_demos(targets, phase)})
            return new
        annotated = [x for x in targets if x.demo_id in self.data.annotated_ids]
        new.update({s.demo_id: s for s in self.dp_demos(annotated, phase, "dp_annotated")})
        train_ids = {x.demo_id for x in self.data.train_demos}
        fit_on = [x for x in annotated if x.demo_id in train_ids] or annotated
        model = self.boundary_model(fit_on, new, phase)
        unannotated = [x for x in targets if x.demo_id not in self.data.annotated_ids]
        new.update({s.demo_id: s for s in self.count_segment(unannotated, model, a.segment_count == "model_dp",
                                                              phase)})
        return new

    def progress(self, phase: str, unit: str, parts: Sequence[str]) -> PhaseProgress:
        """This rank's record of the finished items of `unit` in `phase` (`sl3.train.phase_progress`)."""
        return PhaseProgress(self.run_dir / "checkpoints" / phase, unit, self.world.rank,
                             fingerprint([phase, unit, f"{self.world.rank}/{self.world.size}", *parts]))

    def dp_demos(self, targets: Sequence[Demonstration], phase: str, unit: str = "dp") -> list[Segmentation]:
        """Algorithm 2 for each target (see `dp_segment`), sharded over the ranks; in the targets' order.

        Each finished demo is recorded (`progress`), so a killed phase resumes after its last one."""
        mine = shard(targets, self.world)
        parts = [f"{x.demo_id}\t{chr(31).join(self.segs[x.demo_id].labels or ())}" for x in mine]
        out: list[Segmentation] = []
        switched = 0
        with self.progress(phase, unit, parts) as prog:
            # every unannotated demo's plan, finished or not: batches as in an uninterrupted run, same plans
            unann = [x for x in mine if x.demo_id not in self.data.annotated_ids]
            cands = self.plan_candidates(unann) if self.cfg.algorithm.relabel_with_plans else {}
            for demo in tqdm(mine, desc=f"{phase} {unit}", file=sys.stderr, disable=not self.world.is_main,
                             unit="demo"):
                rec = self.reuse(prog, demo.demo_id)
                if rec is not None:
                    out.append(rec[0])
                    switched += rec[1]
                    continue
                seg, by_plan = self.dp_demo(demo, cands.get(demo.demo_id))
                prog.record(demo.demo_id, {"segmentation": seg.to_json(), "flag": by_plan})
                out.append(seg)
                switched += by_plan
        merged = unshard(out, len(targets), self.world)
        self.log.log(phase=phase if unit == "dp" else f"{phase} annotated", event="dp", demos=len(targets),
                     relabelled_with_plan=int(all_reduce_sum(switched, self.world)))
        return merged

    @staticmethod
    def reuse(prog: PhaseProgress, demo_id: str) -> tuple[Segmentation, bool] | None:
        """The (segmentation, flag) an earlier attempt of the phase recorded for `demo_id`, if it is sound."""
        rec = prog.done.get(demo_id)
        if rec is None:
            return None
        try:
            seg = segmentation_from_json(rec["segmentation"])
        except (ValueError, KeyError, TypeError):
            log.warning("%s: the record of %s is not a segmentation; it is recomputed", prog.path, demo_id)
            return None
        return (seg, bool(rec.get("flag"))) if seg.demo_id == demo_id else None

    def dp_demo(self, demo: Demonstration, plan: Sequence[str] | None) -> tuple[Segmentation, bool]:
        """One demo's Algorithm 2 alignment to its labels, or to pi_C's `plan` where that explains it better
        (`dp_segment`); and whether the plan was taken."""
        old = self.segs[demo.demo_id]
        annotated = demo.demo_id in self.data.annotated_ids
        labels = tuple(demo.descriptions if annotated else old.labels or ())
        score, bounds = self.align(demo, labels)
        by_plan = False
        # Only a plan with another number of steps is tried: with as many steps as the current labels it
        # rarely moves a boundary, and each try costs a second scoring of the demo.
        if not annotated and plan and len(plan) != len(labels):
            p_score, p_bounds = self.align(demo, plan)
            with torch.no_grad():
                lc = self.policy.controller.log_likelihood([demo.goal, demo.goal], [list(labels), list(plan)])
            if p_bounds is not None and float(lc[1]) + p_score > float(lc[0]) + score:
                labels, score, bounds, by_plan = tuple(plan), p_score, p_bounds, True
        if bounds is None:  # no alignment (n < m): keep the previous segmentation
            return relabel(old, labels or None, "dp"), by_plan
        return Segmentation(demo.demo_id, len(demo.actions), bounds, labels, "dp"), by_plan

    def boundary_model(self, demos: Sequence[Demonstration], segs: dict[str, Segmentation],
                       phase: str) -> BoundaryModel:
        """Fit the boundary model to the annotated demos' current segmentations (every rank alike)."""
        settings = BoundarySettings(d=self.cfg.model.d_model, seed=phase_seed(self.cfg.seed, phase))
        model, losses = fit_boundary_model([x.actions for x in demos], [segs[x.demo_id].boundaries for x in demos],
                                           settings)
        self.log.log(phase=phase, event="boundary_model", demos=len(demos), epoch_loss=[round(v, 5) for v in losses])
        return model

    def count_segment(self, targets: Sequence[Demonstration], model: BoundaryModel, dp: bool,
                      phase: str) -> list[Segmentation]:
        """The boundary model's segmentation of each unannotated target (with `dp`, pi_E's DP where the
        model's count equals the labels'), sharded over the ranks; in the targets' order. With `dp` each
        finished demo is recorded (`progress`), as in `dp_demos`."""
        mine = shard(targets, self.world)
        predicted = model.boundaries([x.actions for x in mine])
        out: list[Segmentation] = []
        changed = aligned = 0
        parts = [f"{x.demo_id}\t{chr(31).join(self.segs[x.demo_id].labels or ())}\t{b}"
                 for x, b in zip(mine, predicted)]
        with self.progress(phase, "boundary_model", parts if dp else []) as prog:
            for demo, bounds in tqdm(list(zip(mine, predicted)), desc=f"{phase} boundary model", file=sys.stderr,
                                     disable=not self.world.is_main, unit="demo"):
                old = self.segs[demo.demo_id]
                labels = tuple(old.labels or ())
                if dp and len(bounds) + 1 == len(labels):
                    rec = self.reuse(prog, demo.demo_id)
                    if rec is None:
                        _, dp_bounds = self.align(demo, labels)
                        seg = None if dp_bounds is None else Segmentation(demo.demo_id, len(demo.actions), dp_bounds,
                                                                          labels, "dp")
                        rec = (seg or old, seg is not None)
                        prog.record(demo.demo_id, {"segmentation": rec[0].to_json(), "flag": rec[1]})
                    if rec[1]:
                        out.append(rec[0])
                        aligned += 1
                        continue
                changed += len(bounds) + 1 != old.num_segments
                keep = labels if labels and len(bounds) + 1 == len(labels) else None  # the label phase labels new ones
                out.append(Segmentation(demo.demo_id, len(demo.actions), tuple(bounds), keep, "boundary_model"))
        merged = unshard(out, len(targets), self.world)
        self.log.log(phase=phase, event="boundary_segmentation", demos=len(targets),
                     count_changed=int(all_reduce_sum(changed, self.world)),
                     dp_aligned=int(all_reduce_sum(aligned, self.world)))
        return merged

    def label(self, phase: str) -> None:
        """q's argmax description for every segment of the unannotated demos (§3 "Labeling")."""
        q = self.policy.proposal
        assert q is not None
        q.eval()
        d = self.data
        targets = [x for x in d.all_demos if x.demo_id not in d.annotated_ids and not self.cfg.algorithm.no_latent]
        mine = shard(targets, self.world)
        out: list[Segmentation] = []
        a = self.cfg.algorithm
        items, where = segment_items(mine, self.segs)
        # pi_E can weigh q's candidates only once it has been trained (from the first update on)
        rerank = a.label_rerank and not phase.startswith("it1.") and self.policy.executor is not None
        if rerank:
            self.policy.executor.eval()
        parts = [f"batch 64 beam {a.label_beam} rerank {rerank}", *(item_key(it) for it in items)]
        with autocast(self.cfg.optim.precision, self.cfg.device), self.progress(phase, "labels", parts) as prog:
            texts = label_segments(q, items, 64, a.label_beam, self.policy.executor if rerank else None, d.store,
                                   desc=f"{phase} q", show=self.world.is_main, progress=prog)
        for x, lab in zip(mine, per_demo(mine, self.segs, where, texts)):
            out.append(relabel(self.segs[x.demo_id], lab))
        merged = unshard(out, len(targets), self.world)
        self.segs.update({s.demo_id: s for s in merged})
        for x in d.all_demos:  # annotated demos keep their given descriptions
            if x.demo_id in d.annotated_ids:
                self.segs[x.demo_id] = relabel(self.segs[x.demo_id], x.descriptions)
        self.log.log(phase=phase, event="label", demos=len(targets), segments=len(items), beam=a.label_beam,
                     reranked=rerank)
        self.log_label_quality(phase)

    def log_label_quality(self, phase: str) -> None:
        """q's labels of the unannotated train demos against their held-back human descriptions."""
        d = self.data
        demos = [x for x in d.train_demos if x.demo_id not in d.annotated_ids]
        if not demos or self.cfg.algorithm.no_latent:
            return
        rec = label_quality(demos, self.segs, getattr(d.domain, "skill_of", None))
        self.log.log(phase=phase, event="label_quality", unannotated=rec)
        log.info("[%s] q's labels vs the held-back descriptions: %s", phase,
                 ", ".join(f"{k} {v}" for k, v in rec.items()))

    def examples(self, demos: Sequence[Demonstration]) -> tuple[list[Any], list[Any], list[Any]]:
        plans, segs, props = [], [], []
        for x in demos:
            s = self.segs.get(x.demo_id)
            if s is None or s.labels is None:
                continue
            plans.append(plan_example(x, s))
            segs.extend(segment_examples(x, s))
            props.extend(proposal_examples(x, s))
        return plans, segs, props

    def update_demos(self, pool: Sequence[Demonstration]) -> list[Demonstration]:
        if self.cfg.algorithm.no_latent:
            return [x for x in pool if x.demo_id in self.data.annotated_ids]
        return list(pool)

    def init_q(self, phase: str, seed: int) -> None:
        d = self.data
        train = [x for x in d.train_demos if x.demo_id in d.annotated_ids]
        dev = [x for x in d.dev_demos if x.demo_id in d.annotated_ids]
        _, _, props = self.examples(train)
        _, _, dev_props = self.examples(dev)
        fit(self.policy.proposal, proposal_ll, props, dev_props, self.fit_settings(seed, self.cfg.optim.q_init_epochs),
            "q", self.log, self.world, phase, self.epoch_checkpoints(phase))

    def update(self, phase: str, seed: int) -> None:
        d = self.data
        plans, segs, props = self.examples(self.update_demos(d.train_demos))
        dplans, dsegs, dprops = self.examples(self.update_demos(d.dev_demos))
        store = d.store
        ck = self.epoch_checkpoints(phase)
        fit(self.policy.controller, controller_ll, plans, dplans,
            self.fit_settings(seed + 1, self.cfg.optim.controller_epochs), "pi_C", self.log, self.world, phase, ck)
        fit(self.policy.executor, executor_ll(store), segs, dsegs, self.fit_settings(seed + 2), "pi_E",
            self.log, self.world, phase, ck)
        if phase == f"it{self.cfg.algorithm.iterations}.update" and not self.cfg.algorithm.final_q_update:
            self.log.log(phase=phase, model="q", event="skipped", reason="final_q_update is off")
            return
        fit(self.policy.proposal, proposal_ll, props, dprops, self.fit_settings(seed + 3, self.cfg.optim.q_epochs),
            "q", self.log, self.world, phase, ck)

    def log_segmentation(self, phase: str) -> None:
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
        parts = [f"{k} acc {v['accuracy']:.3f} ({v['n_demos']} demos)" for k, v in rec.items() if isinstance(v, dict)]
        log.info("[%s] segmentation vs gold: %s", phase, "; ".join(parts))

    # ------------------------------------------------------------------ driver

    def run(self, state: RunState, stop_after: str | None = None) -> None:
        phases = sl3_phases(self.cfg.algorithm.iterations)
        self.restore(state.done)
        for phase in phases:
            if phase in state.done:
                continue
            seed = phase_seed(self.cfg.seed, phase)
            seed_everything(seed)
            log.info("== phase %s", phase)
            self.log.log(phase=phase, event="start")
            it = int(phase.split(".")[0][2:]) if phase.startswith("it") else 0
            wrote = False
            if phase == "init_q":
                self.init_q(phase, seed)
                wrote = True
            elif phase.endswith(".segment"):
                self.segment(it, phase)
            elif phase.endswith(".label"):
                self.label(phase)
            elif phase.endswith(".update"):
                self.update(phase, seed)
                wrote = True
            self.checkpoint(phase, state, wrote)
            self.log.log(phase=phase, event="done")
            if stop_after == phase:
                raise StopAfterPhase(phase)


__all__ = ["SL3Trainer", "StopAfterPhase", "sl3_phases"]
