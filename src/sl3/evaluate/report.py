"""`sl3 reproduce`: train the variants of a preset, evaluate them, write report.md and its plots.

Every run lives in OUT/runs/NAME and every evaluation in OUT/eval/NAME.json, so a reproduce killed
halfway picks up where it stopped: finished runs are kept, unfinished ones are resumed.
"""

from __future__ import annotations

import itertools
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sl3.errors import UsageError
from sl3.evaluate import paper
from sl3.evaluate.config import SECTIONS
from sl3.evaluate.tables import (COLUMNS, FULL_HEADER, avg_rate, counts_row, ladder_table, md_table, mean_rate,
                                 online_note, pct, subtask_row_full)
from sl3.policies import policy_class
from sl3.train.rundir import RunState, how_started, read_metrics, training_seconds
from sl3.evaluate.agent import NAV_RETRIES
from sl3.train.config import TrainConfig
from sl3.io import atomic_write_text, make_dir


log = logging.getLogger(__name__)

# evaluated on this many trajectories of the split when --limit is not given (None: all of it)
DEFAULT_LIMITS = {"quick": 60, "micro": 8}
# what an online evaluation's rollouts are, in the "made_of" of every cached evaluation: pi_C goes on past pi_E's
# STOP until it ends its plan, a failed navigation step is run again up to NAV_RETRIES times, and a goal of several
# clauses is planned clause by clause. Caches of another protocol ("step", no retries, no composition, or none
# named: from before the keys) are evaluated again, never reused.
ONLINE_PROTOCOL = {"online_until": "plan", "nav_retries": NAV_RETRIES, "compose": True}
# what a flat policy does not have, so its caches hold whatever these are
_NOT_FLAT = ("nav_retries", "compose")


def online_protocol(run_dir: Path) -> dict[str, Any]:
    """ONLINE_PROTOCOL as it applies to `run_dir`'s policy: a flat policy has no navigation step to run again and
    does not compose its plans, so its cached evaluations hold whatever those are (they are not evaluated again
    when only those change)."""
    cfg = Path(run_dir) / "config.json"
    if cfg.exists() and policy_class(TrainConfig.load(cfg).algorithm.policy).flat:
        return {k: v for k, v in ONLINE_PROTOCOL.items() if k not in _NOT_FLAT}
    return dict(ONLINE_PROTOCOL)


def default_limit(preset: str) -> int | None:
    return DEFAULT_LIMITS.get(preset)


@dataclass(frozen=True)
class Variant:
    name: str  # row label
    key: str  # directory name
    overrides: dict[str, Any] = field(default_factory=dict)
    paper_row: str | None = None


NO_LATENT_EPOCH_SCALE = 10  # 1 / the annotated fraction the no-latent row updates on


def matched_no_latent(epochs: tuple[int, int], refit: int | None = None) -> dict[str, Any]:
    """The no-latent ablation at the (SL)^3 rows' update budget, for a preset's (pi_E, pi_C) epochs per update
    (and pi_E's `optim.refit_epochs` after the first update, where the preset sets it).

    It updates on the annotated tenth only, so at the same epochs it would take a tenth of the gradient steps
    (measured at quick: ~230 against ~2,400 for pi_E, and 3.7 offline Avg); it gets ten times the epochs and
    still stops early on its dev NLL (`optim.patience`)."""
    out = {"data.fraction": 0.1, "algorithm.no_latent": True,
           "optim.max_epochs": epochs[0] * NO_LATENT_EPOCH_SCALE,
           "optim.controller_epochs": epochs[1] * NO_LATENT_EPOCH_SCALE}
    if refit is not None:
        out["optim.refit_epochs"] = refit * NO_LATENT_EPOCH_SCALE
    return out


def no_latent_overrides(preset: str) -> dict[str, Any]:
    """`matched_no_latent` for the preset's own epochs."""
    from sl3.train.config import preset_config

    o = preset_config(preset).optim
    return matched_no_latent((o.max_epochs, o.controller_epochs), o.refit_epochs)


def variants_for(preset: str) -> list[Variant]:
    base = [
        Variant("(SL)^3 (10%)", "sl3-10", {"data.fraction": 0.1}, "(SL)^3 (10%)"),
        Variant("seq2seq", "seq2seq", {"algorithm.policy": "seq2seq", "data.fraction": 1.0}, "seq2seq"),
        Variant("seq2seq2seq", "seq2seq2seq", {"algorithm.policy": "seq2seq2seq", "data.fraction": 1.0},
                "seq2seq2seq"),
    ]
    if preset in ("quick", "micro"):
        return base
    return base + [
        Variant("(SL)^3 (100%)", "sl3-100", {"data.fraction": 1.0}, "(SL)^3 (100%)"),
        Variant("no-pretrain", "no-pretrain", {"data.fraction": 0.1, "model.pretrained": False}, "no-pretrain"),
        Variant("no-latent", "no-latent-matched", no_latent_overrides(preset), "no-latent"),
        Variant("(SL)^3 (ground-truth alignments)", "gold", {"data.fraction": 0.1, "algorithm.gold_alignments": True},
                "(SL)^3 (ground-truth alignments)"),
    ]


SUPERVISION_FRACTIONS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def _finished(run_dir: Path, cfg: TrainConfig) -> bool:
    from sl3.train.run import phases

    return phases(cfg)[-1] in RunState.load(run_dir).done


def seeded_key(key: str, seed: int) -> str:
    """The name of a variant's run directory and cached evaluation for one seed (seed 0 keeps the bare key)."""
    return key if seed == 0 else f"{key}-seed{seed}"


def seed_obs_cache(out: Path, seed: int) -> Path:
    """The train observations shared by every run of one seed: a seed draws its own subset of demos
    (`data.max_demos`), so seeds sharing one file would rebuild it in turn, and parallel jobs would race."""
    return Path(out) / ("observations-train.npz" if seed == 0 else f"observations-train-seed{seed}.npz")


def prepare_seed_caches(preset: str, out: Path, data: str | None, seeds: int) -> None:
    """Build every seed's train observations before parallel jobs start, so no two jobs replay the same ones."""
    from sl3.train.config import preset_config
    from sl3.train.run import run_domain
    from sl3.train.setup import subset_demos

    for seed in range(seeds):
        cfg = preset_config(preset, {"data.dir": data, "seed": seed})
        domain = run_domain(cfg)
        domain.observations(subset_demos(domain.demonstrations("train"), cfg.data.max_demos, seed),
                            seed_obs_cache(out, seed))


def train_variant(preset: str, v: Variant, out: Path, data: str | None, seed: int,
                  extra: dict[str, Any] | None = None) -> Path:
    from sl3.train.config import preset_config
    from sl3.train.run import train

    cfg = preset_config(preset, {"data.dir": data, "seed": seed, **(extra or {}), **v.overrides})
    run_dir = out / "runs" / seeded_key(v.key, seed)
    if (run_dir / "config.json").exists() and _finished(run_dir, cfg):
        log.info("[reproduce] %s: finished run found in %s", v.name, run_dir)
        return run_dir
    resume = (run_dir / "config.json").exists() and bool(RunState.load(run_dir).done)
    log.info("[reproduce] training %s (%s) in %s", v.name, how_started(run_dir, resume), run_dir)
    train(cfg, run_dir, resume=resume, obs_cache=seed_obs_cache(out, seed))
    return run_dir


def evaluate_variant(run_dir: Path, out: Path, key: str, split: str, data: str | None, limit: int | None,
                     sections: tuple[str, ...]) -> dict[str, Any]:
    from sl3.evaluate.config import EvalConfig
    from sl3.evaluate.runner import evaluate_run

    from sl3.evaluate.report_inputs import made_sections
    from sl3.io import read_json
    from sl3.train.rundir import models_fingerprint

    path = out / "eval" / f"{key}.json"
    made_of = {"models": models_fingerprint(run_dir), "limit": limit, **online_protocol(run_dir)}
    if path.exists():
        res = read_json(path, "a cached evaluation", "delete it and run the command again")
        had = res.get("made_of") if isinstance(res.get("made_of"), dict) else {}
        if ({k: had.get(k) for k in made_of} == made_of and set(sections) <= set(made_sections(res) or ())
                and res.get("split") == split):
            return res
        # a run trained again (or a cache from before fingerprints, another --limit, fewer sections) is never
        # reused: the experiments once reported a retrained run's figures from its predecessor's cache
        log.info("%s: not an evaluation of the models %s holds now with these settings; evaluating again",
                 path, run_dir)
    res = evaluate_run(run_dir, EvalConfig(split=split, data=data, limit=limit, sections=sections))
    res["made_of"] = {**made_of, "sections": list(sections)}
    atomic_write_text(path, json.dumps(res, indent=1))
    return res


def segmentation_curve(run_dir: Path) -> list[dict[str, Any]]:
    """Segmentation accuracy of the unannotated train demos after each iteration's segment phase."""
    rows = []
    for rec in read_metrics(run_dir):
        if rec.get("event") == "segmentation" and "unannotated" in rec:
            rows.append({"phase": rec["phase"], "accuracy": rec["unannotated"]["accuracy"],
                         "boundary_f1": rec["unannotated"]["boundary_f1"],
                         "segment_count_error": rec["unannotated"]["segment_count_error"],
                         "n_demos": rec["unannotated"]["n_demos"]})
    return rows


def train_and_evaluate(preset: str, v: Variant, seed: int, out: Path, data: str | None, split: str,
                       limit: int | None, extra: dict[str, Any] | None, sections: tuple[str, ...]
                       ) -> tuple[str, Path, dict[str, Any]]:
    """Train (or reuse, or resume) one (variant, seed) and evaluate it: (its run's key, run dir, result)."""
    run_dir = train_variant(preset, v, out, data, seed, extra)
    key = seeded_key(v.key, seed)
    return key, run_dir, evaluate_variant(run_dir, out, key, split, data, limit, sections)


def report_runs(preset: str) -> tuple[list[Variant], list[Variant]]:
    """The preset's report variants and its supervision curve's runs (none at quick and micro)."""
    sup = [] if preset in ("quick", "micro") else [Variant(f"(SL)^3 ({f:.0%})", f"sup-{f:g}", {"data.fraction": f})
                                                   for f in SUPERVISION_FRACTIONS]
    return variants_for(preset), sup


def reproduce(preset: str, out: Path, data: str | None = None, split: str = "valid_seen", limit: int | None = None,
              seeds: int = 1, extra: dict[str, Any] | None = None, jobs: int = 1,
              runs: Sequence[str] | None = None, also: Sequence[tuple[str, int | None]] = ()) -> dict[str, Any]:
    """Train every variant of the preset (resuming unfinished runs), evaluate each on `split`, write the
    report. `extra`: config overrides applied to every run (e.g. fewer epochs). `jobs`: runs trained and
    evaluated at once, each in its own process (`sl3.evaluate.jobs`); the longest, (SL)^3's, starts first.
    `runs`: only the runs of these keys (`report_runs`; `--runs`), the report holding their rows alone.
    `also`: more (split, limit) each variant is evaluated on with `comparison.COMPARISON_SECTIONS`
    (OUT/eval/KEY@SPLIT.json; limit None: the report's) for the report's side by side of (SL)^3 and the flat
    policies on every split (`sl3.evaluate.comparison`)."""
    from sl3.evaluate.jobs import run_jobs

    t0 = time.time()
    variants, sup = report_runs(preset)
    if runs is not None:
        unknown = [k for k in runs if k not in {v.key for v in variants + sup}]
        if unknown:
            raise UsageError(f"--runs {unknown[0]}: the {preset} report's runs are "
                             f"{', '.join(v.key for v in variants + sup)}")
        if not any(v.key in runs for v in variants):
            raise UsageError(f"--runs: name at least one of the {preset} report's variants "
                             f"({', '.join(v.key for v in variants)}), not only supervision runs")
        variants, sup = [v for v in variants if v.key in runs], [v for v in sup if v.key in runs]
    out = make_dir(out)
    if limit is None:
        limit = default_limit(preset)
    tasks = [(seeded_key(v.key, seed), (preset, v, seed, out, data, split, limit, extra, SECTIONS))
             for v in variants for seed in range(seeds)]
    tasks += [(v.key, (preset, v, 0, out, data, split, limit, extra, ("offline",))) for v in sup]
    # by run key: a supervision run may bear a report variant's name ("(SL)^3 (10%)"), never its key
    done: dict[str, tuple[Path, dict[str, Any]]] = {}
    if jobs > 1:
        prepare_seed_caches(preset, out, data, seeds)
    run_jobs(jobs, train_and_evaluate, tasks, lambda r: done.__setitem__(r[0], (r[1], r[2])))
    results: dict[str, list[dict[str, Any]]] = {}
    curves: dict[str, list[dict[str, Any]]] = {}
    run_dirs: dict[str, Path] = {}
    for v in variants:  # the report's order, whatever order the jobs finished in
        for seed in range(seeds):
            run_dir, res = done[seeded_key(v.key, seed)]
            run_dirs.setdefault(v.name, run_dir)
            results.setdefault(v.name, []).append(res)
            if policy_class(v.overrides.get("algorithm.policy", "sl3")).segments:
                curves.setdefault(v.name, segmentation_curve(run_dir))
    supervision = {float(v.overrides["data.fraction"]): done[v.key][1]["offline"] for v in sup}
    compared = {split: results, **evaluate_also(variants, seeds, done, out, also, data, limit, jobs)}
    wall = time.time() - t0
    report = write_report(out, preset, split, results, curves, supervision, run_dirs, wall, seeds, data, jobs,
                          runs=None if runs is None else [v.key for v in variants + sup], compared=compared)
    return {"report": str(report), "wall_s": round(wall, 1), "variants": list(results)}


def evaluate_also(variants: Sequence[Variant], seeds: int, done: dict[str, tuple[Path, dict[str, Any]]], out: Path,
                  also: Sequence[tuple[str, int | None]], data: str | None, limit: int | None, jobs: int
                  ) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """Every (variant, seed) evaluated on each (split, its limit or else `limit`) of `also` with the comparison's
    sections, `jobs` at a time: {split: {variant name: [result per seed]}}."""
    from sl3.evaluate.comparison import COMPARISON_SECTIONS
    from sl3.evaluate.jobs import run_jobs
    from sl3.evaluate.report_inputs import also_key

    tasks = []
    for (split, n), v, seed in itertools.product(also, variants, range(seeds)):
        run = seeded_key(v.key, seed)
        key = also_key(run, split)
        tasks.append((key, (done[run][0], out, key, split, data, limit if n is None else n, COMPARISON_SECTIONS)))
    got: dict[str, dict[str, Any]] = {}
    run_jobs(jobs, evaluate_keyed, tasks, lambda r: got.__setitem__(r[0], r[1]))
    return {split: {v.name: [got[also_key(seeded_key(v.key, seed), split)] for seed in range(seeds)]
                    for v in variants} for split, _ in also}


def evaluate_keyed(run_dir: Path, out: Path, key: str, split: str, data: str | None, limit: int | None,
                   sections: tuple[str, ...]) -> tuple[str, dict[str, Any]]:
    """`evaluate_variant` with its key, for `run_jobs`'s workers."""
    return key, evaluate_variant(run_dir, out, key, split, data, limit, sections)


def _timing_lines(results: dict[str, list[dict[str, Any]]], run_dirs: dict[str, Path], wall: float,
                  jobs: int = 1) -> list[str]:
    """Where the time went: each run's training wall time (its metrics' end event) and evaluation time,
    and this invocation's wall time, which is shorter when finished runs or evaluations were reused or `jobs`
    runs went at once."""
    rows, train_total, eval_total = [], 0.0, 0.0
    for name, run_dir in run_dirs.items():
        t_train, invocations = training_seconds(read_metrics(run_dir))
        t_eval = sum(float(v) for v in (results[name][0].get("wall_s") or {}).values())
        train_total += t_train or 0.0
        eval_total += t_eval
        rows.append([name, "–" if t_train is None else f"{t_train / 60:.1f}" + (
            f" ({invocations} invocations, a killed one to its last record)" if invocations > 1 else ""),
                     f"{t_eval / 60:.1f}"])
    return [f"Wall time on this machine: training {train_total / 60:.1f} min and evaluation {eval_total / 60:.1f} min "
            f"in all; this invocation took {wall / 60:.1f} min with {jobs} run{'s' if jobs > 1 else ''} at a time "
            f"(less when finished runs or evaluations were reused).", "",
            md_table(["model", "training (min)", "evaluation (min)"], rows), ""]


def write_report(out: Path, preset: str, split: str, results: dict[str, list[dict[str, Any]]],
                 curves: dict[str, list[dict[str, Any]]], supervision: dict[float, dict[str, Any]],
                 run_dirs: dict[str, Path], wall: float, seeds: int, data: str | None = None,
                 jobs: int = 1, runs: Sequence[str] | None = None,
                 compared: dict[str, dict[str, list[dict[str, Any]]]] | None = None) -> Path:
    """OUT/report.md and its figures. `compared`: {split: {variant name: [result per seed]}} for the side by side
    of (SL)^3 and the flat policies (`sl3.evaluate.comparison`), also written to OUT/comparison.json."""
    from sl3.evaluate import plots
    from sl3.evaluate.comparison import compare, comparison_lines

    first = {k: v[0] for k, v in results.items()}
    any_res = next(iter(first.values()))
    seeds_note = "" if seeds >= 3 else f" **{seeds} seed{'s' if seeds != 1 else ''} per row (fewer than 3): no spread reported.**"
    lines = [
        f"# sl3 reproduction report — preset `{preset}`", "",
        f"Evaluation split: **{split}** ({any_res['trajectories']} trajectories, one annotation each). "
        f"Training: ALFRED train (dev floor plans held out for early stopping). valid_unseen is never used."
        f"{seeds_note}", "",
        *([] if runs is None else [f"Only these runs of the `{preset}` report (`--runs`): {', '.join(runs)}.", ""]),
        *_timing_lines(results, run_dirs, wall, jobs),
        "The paper's figures are on real ALFRED with ResNet image observations in AI2-THOR; ours come from sl3's "
        "symbolic simulator rebuilt from the same floor plans and task instances. They are references, not "
        "like-for-like comparisons.", "",
    ]
    # Table 2a
    rows = []
    for name, res in first.items():
        rows.append(subtask_row_full(f"ours: {name}", res.get("online")))
        prow = paper.TABLE_2A.get(name)
        if prow:
            rows.append([f"paper: {name}", f"{prow['Avg']:.0f}", "–"] + [f"{prow[c]:.0f}" for c in COLUMNS])
    lines += [f"## Table 2a — online subtask success rate (%), {split}", "",
              "Avg: the mean of the eight per-type rates, as in the paper (95% MOVER-Wilson interval: the per-type "
              "Wilson intervals combined); pooled: over every subtask, so GoTo, the largest type, dominates it "
              "(95% Wilson interval). n: subtask episodes.", "",
              md_table(FULL_HEADER, rows), ""]
    n_line = counts_row(any_res.get("online"))
    lines += [f"Subtask episodes per type: {n_line}.", ""]
    note = online_note(any_res.get("online"))
    if note:
        lines += [note, ""]
    # Table 2b
    rows = []
    for name, res in first.items():
        for key, label in (("end_to_end", name), ("end_to_end_planner", name.replace("(SL)^3", "(SL)^3+planner"))):
            e = res.get(key) or {}
            if "success_rate" in e:
                avg = avg_rate(e["by_task_type"]) if e.get("by_task_type") else None
                a = e.get("alfred") or {}
                rows.append([f"ours: {label}", pct(avg), pct(e["success_rate"]),
                             *(pct(a.get(k), n=False) for k in ("gc", "plw_sr", "plw_gc")),
                             _fmt_paper(paper.TABLE_2B.get(label))])
    lines += [f"## Table 2b — end-to-end task success rate (%), {split}", "",
              "Avg: the mean over the task types (95% MOVER-Wilson interval); pooled: over every episode, as the "
              "paper reports it (95% Wilson interval). n: episodes. GC, PLW-SR, PLW-GC: ALFRED's leaderboard "
              "metrics (goal conditions met of the total, pooled; success and GC weighted by the expert's path "
              "length over the agent's, docs/evaluation.md), 95% bootstrap intervals over episodes.", "",
              md_table(["model", "ours Avg [95% CI] (n)", "ours pooled [95% CI] (n)", "GC [95% CI]", "PLW-SR [95% CI]",
                        "PLW-GC [95% CI]", "paper SR"], rows), ""]
    skipped = (any_res.get("end_to_end") or {}).get("skipped_goal_at_start")
    if skipped:
        lines += [f"Not scored: {skipped} episode{'s' if skipped != 1 else ''} whose goal already holds in the "
                  "simulator's initial state (a reconstruction error; any policy would succeed there).", ""]
    if compared:
        side = compare(compared)
        lines += comparison_lines(side)
        atomic_write_text(out / "comparison.json", json.dumps(side, indent=1))
    # Table 3
    rows = []
    for name in first:
        offs = [r.get("offline", {}) for r in results[name]]
        avg = mean_rate([avg_rate(o["by_type"]) if "by_type" in o else None for o in offs])
        rows.append([name, pct(avg), pct(mean_rate([o.get("mean") for o in offs])),
                     _fmt_paper(paper.TABLE_3.get(name))])
    lines += [f"## Table 3 — offline subtask accuracy (%), {split}", "",
              "Avg: the mean of the per-type rates, as the paper averages (95% MOVER-Wilson interval); pooled: over "
              "every subtask, GoTo, the largest type, dominating it (95% Wilson interval). n: subtasks.", "",
              md_table(["model", "ours Avg [95% CI] (n)", "ours pooled [95% CI] (n)", "paper Avg"], rows), ""]
    off_rows = [subtask_row_full(n, r.get("offline")) for n, r in first.items()]
    lines += ["Offline accuracy by subtask type (Avg and pooled as in Table 3 above):",
              "", md_table(FULL_HEADER, off_rows), "", f"Subtasks per type: {counts_row(any_res.get('offline'))}.", ""]
    # plans and segmentation
    rows = []
    for name, res in first.items():
        p = res.get("plan", {})
        if "step" in p:
            sub = p.get("against_subgoals", {})
            rows.append([name, pct(p["step"]), pct(p["plan"]), pct(sub.get("interaction_step")),
                         pct(sub.get("interaction_plan")), pct(sub.get("navigation_step"))])
    if rows:
        lines += [f"## Controller plan accuracy, {split}", "",
                  "Exact: the text of the gold step (after the navigation abstraction). Against ALFRED's subgoals: "
                  "an interaction step asks for the gold subgoal's type and object (sl3.alfred.skills.step_matches); "
                  "the plan's interaction steps all do, in order; a navigation step names the gold place (the first "
                  "place is where the object happens to be, which the goal text cannot tell).", "",
                  md_table(["model", "exact step", "exact plan", "interaction step", "interaction plan",
                            "navigation step"], rows), ""]
    for name, res in first.items():
        lad = res.get("ladder") or {}
        if lad.get("rows"):
            lines += [f"## The evaluation ladder — {name}, end-to-end success (%), {split}", "",
                      "Each row replaces components by their oracle (gold plan; expert navigation = the shortest path "
                      "to the pose where the expert's own navigation segment ended; expert interactions = the "
                      "expert's class-level actions). Rows with pi_C and pi_E only read nothing of the episode's "
                      "plan, route or actions; the gold subgoals are read after each step only to name the first "
                      "failing step (docs/evaluation.md).", "", ladder_table(lad), ""]
    rows = []
    for name, curve in curves.items():
        for c in curve:
            rows.append([name, c["phase"], f"{100 * c['accuracy']:.1f}", f"{100 * c['boundary_f1']:.1f}",
                         f"{c['segment_count_error']:.2f}", str(c["n_demos"])])
    if rows:
        lines += ["## Segmentation of the unannotated train demonstrations after each iteration (against gold)", "",
                  f"Paper: HMM initialisation {paper.HMM_INIT_ACCURACY}% action-level accuracy on ALFRED train.", "",
                  md_table(["model", "phase", "accuracy", "boundary F1", "segment count error", "demos"], rows), ""]
    rows = []
    for name, res in first.items():
        s = res.get("segmentation", {})
        if "accuracy" in s:
            rows.append([name, f"{100 * s['accuracy']:.1f}", f"{100 * s['boundary_f1']:.1f}", str(s["n_demos"])])
    if rows:
        lines += [f"Trained executor's DP segmentation of {split} (gold descriptions given):", "",
                  md_table(["model", "accuracy", "boundary F1", "demos"], rows), ""]
    # figures
    figs = plots.make_plots(out, first, supervision, run_dirs, data)
    if supervision:
        rows = [[f"{f:.0%}", pct(s.get("mean"))] for f, s in sorted(supervision.items())]
        lines += [f"## Figure 6 — supervision curve (offline accuracy vs fraction annotated), {split}", "",
                  md_table(["annotated", "offline accuracy"], rows), ""]
    for f in figs:
        lines += [f"### {f.title}", "", f"![{f.title}]({f.path.name})", "", f.caption, ""]
    report = out / "report.md"
    atomic_write_text(report, "\n".join(lines))
    return report


def _fmt_paper(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"
