"""The paper's experiments at a size that runs here: the supervision curve (paper Figure 6)
and the ablations of Table 3, each trained with several seeds; mean and spread over seeds; each ordering the
paper claims marked held or not held.

`sl3 reproduce --preset quick --experiments --seeds 3` trains every (variant, seed) into OUT/runs/KEY-seedS
(resuming unfinished runs, reusing finished ones), evaluates each offline on the split (cached in
OUT/eval/KEY-seedS.json) and writes OUT/experiments.md and OUT/experiments.json with the curve's figure.
The metric is Table 3's: offline subtask accuracy, Avg over the subtask types (the per-type mean).
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from sl3.evaluate import paper
from sl3.evaluate.jobs import run_jobs
from sl3.evaluate.tables import avg_rate, md_table
from sl3.io import atomic_write_text, make_dir

FRACTIONS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


@dataclass(frozen=True)
class Experiment:
    name: str  # row label, as in the paper's Table 3 where it has a row there
    key: str  # run directory name
    overrides: dict[str, Any]


@dataclass(frozen=True)
class Claim:
    """The paper says `better` scores higher than `worse` (offline Avg)."""

    better: str
    worse: str
    source: str


def experiments_for(pretrained_backbone: bool, fractions: Sequence[float] = FRACTIONS,
                    epochs: tuple[int, int] = (3, 8), refit: int | None = None) -> list[Experiment]:
    """The supervision fractions, then the ablations (no-pretrain only where a pretrained backbone is used).

    ``epochs``: the preset's (pi_E, pi_C) epochs per update, ``refit`` its pi_E epochs after the first update
    (`optim.refit_epochs`); no-latent trains at the latent rows' update budget
    (`sl3.evaluate.report.matched_no_latent`)."""
    from sl3.evaluate.report import matched_no_latent

    out = [Experiment(_frac_name(f), f"sup-{f:g}", {"data.fraction": f}) for f in fractions]
    out += [Experiment("no-latent", "no-latent-matched", matched_no_latent(epochs, refit)),
            Experiment("(SL)^3 (ground-truth alignments)", "gold",
                       {"data.fraction": 0.1, "algorithm.gold_alignments": True})]
    if pretrained_backbone:
        out.append(Experiment("no-pretrain", "no-pretrain", {"data.fraction": 0.1, "model.pretrained": False}))
    return out


def _frac_name(f: float) -> str:
    return f"(SL)^3 ({100 * f:g}%)"


def claims_for(names: Sequence[str]) -> list[Claim]:
    """The paper's orderings among the rows present: Table 3 (100% > 10% > no-latent, no-pretrain; ground-truth
    alignments > 10%) and Figure 6 (more annotation, higher accuracy: 1% < 10% < 100%)."""
    ten, full, one = _frac_name(0.1), _frac_name(1.0), _frac_name(0.01)
    cands = [Claim(full, ten, "Table 3"), Claim("(SL)^3 (ground-truth alignments)", ten, "Table 3"),
             Claim(ten, "no-latent", "Table 3"), Claim(ten, "no-pretrain", "Table 3"),
             Claim(ten, one, "Figure 6")]
    return [c for c in cands if c.better in names and c.worse in names]


def seed_stats(values: Sequence[float]) -> dict[str, Any]:
    """Mean, sample standard deviation (None for one seed), min and max of per-seed rates."""
    vals = list(values)
    return {"mean": statistics.fmean(vals), "sd": statistics.stdev(vals) if len(vals) > 1 else None,
            "min": min(vals), "max": max(vals), "seeds": len(vals), "values": vals}


def judge(claim: Claim, stats: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """held: the claimed row's mean is higher; clear: also every seed of it above every seed of the other."""
    b, w = stats[claim.better], stats[claim.worse]
    held = b["mean"] > w["mean"]
    return {"claim": f"{claim.better} > {claim.worse}", "source": claim.source, "held": held,
            "clear": held and b["min"] > w["max"], "difference": b["mean"] - w["mean"]}


def offline_avg(result: dict[str, Any]) -> float | None:
    by_type = (result.get("offline") or {}).get("by_type")
    return avg_rate(by_type).get("rate") if by_type else None


def run_key(e: Experiment, seed: int) -> str:
    """The name of an (experiment, seed)'s run directory and cached evaluation."""
    from sl3.evaluate.report import seeded_key

    return seeded_key(e.key, seed)


def run_one(preset: str, e: Experiment, seed: int, out: Path, data: str | None, split: str, limit: int | None,
            extra: dict[str, Any] | None) -> tuple[str, int, float | None]:
    """Train (or reuse, or resume) one (experiment, seed) and score it offline: (row name, seed, offline Avg)."""
    from sl3.evaluate.report import Variant, evaluate_variant, train_variant

    run_dir = train_variant(preset, Variant(e.name, e.key, e.overrides), out, data, seed, extra)
    res = evaluate_variant(run_dir, out, run_key(e, seed), split, data, limit, ("offline",))
    return e.name, seed, offline_avg(res)


def run_experiments(preset: str, out: Path, data: str | None, split: str, limit: int | None, seeds: int,
                    extra: dict[str, Any] | None = None, fractions: Sequence[float] = FRACTIONS,
                    jobs: int = 1) -> dict[str, Any]:
    """Train and evaluate every (experiment, seed), `jobs` at a time; write experiments.md / .json and the
    curve after every finished run (so a long run stopped halfway leaves the seeds it has); the summary.

    Runs go seed by seed (every experiment of seed 0 first), so the table is whole for the first seeds early.
    With jobs > 1 each job is a spawned process with cores // jobs torch threads (`sl3.evaluate.jobs`).
    """
    from sl3.train.config import preset_config

    out = make_dir(out)
    base = preset_config(preset, extra or {})
    exps = experiments_for(base.model.backbone != "tiny", fractions,
                           (base.optim.max_epochs, base.optim.controller_epochs), base.optim.refit_epochs)
    todo = [(e, seed) for seed in range(seeds) for e in exps]
    found: dict[str, dict[int, float]] = {}
    summary: dict[str, Any] = {}

    def record(name: str, seed: int, value: float | None) -> None:
        if value is not None:
            found.setdefault(name, {})[seed] = value
        summary.clear()
        summary.update(summarise(preset, split, limit, seeds, exps, found))
        atomic_write_text(out / "experiments.json", json.dumps(summary, indent=1))
        write_experiments_report(out, summary)

    if jobs > 1:
        from sl3.evaluate.report import prepare_seed_caches

        prepare_seed_caches(preset, out, data, seeds)
    run_jobs(jobs, run_one, [(run_key(e, seed), (preset, e, seed, out, data, split, limit, extra)) for e, seed in todo],
             lambda r: record(*r))
    return summary


def summarise(preset: str, split: str, limit: int | None, seeds: int, exps: Sequence[Experiment],
              found: dict[str, dict[int, float]]) -> dict[str, Any]:
    """The rows (in the plan's order, seeds in order) and the verdicts of the runs finished so far."""
    stats = {e.name: seed_stats([found[e.name][s] for s in sorted(found[e.name])]) for e in exps if e.name in found}
    verdicts = [judge(c, stats) for c in claims_for(list(stats))]
    complete = all(len(found.get(e.name, {})) == seeds for e in exps)
    return {"preset": preset, "split": split, "limit": limit, "seeds": seeds, "metric": "offline Avg",
            "complete": complete, "rows": stats, "claims": verdicts}


def write_experiments_report(out: Path, summary: dict[str, Any]) -> Path:
    from sl3.evaluate.experiments_plot import write_supervision_seeds

    def f(x: float | None) -> str:
        return "–" if x is None else f"{100 * x:.1f}"

    rows = [[name, f(s["mean"]), f(s["sd"]), f"{f(s['min'])}–{f(s['max'])}", str(s["seeds"]),
             "–" if paper.TABLE_3.get(name) is None else f"{paper.TABLE_3[name]:.0f}"]
            for name, s in summary["rows"].items()]
    claims = [[c["claim"], c["source"], "held" if c["held"] else "not held",
               "yes" if c["clear"] else "no", f"{100 * c['difference']:+.1f}"] for c in summary["claims"]]
    lines = [f"# The paper's experiments at the `{summary['preset']}` scale, {summary['split']}", "",
             f"Offline subtask accuracy, Avg over the subtask types (Table 3's metric), "
             f"{summary['seeds']} seed(s) per row; spread = min–max over seeds.", "",
             md_table(["row", "mean", "sd", "spread", "seeds", "paper"], rows), ""]
    if not summary.get("complete", True):
        lines += ["**Partial:** not every row has all its seeds yet; the same command continues (finished runs "
                  "are reused, an unfinished one resumes).", ""]
    lines += ["## The paper's orderings", "",
              "held: the mean is higher as the paper says; clear: every seed of the first above every seed of "
              "the second.", "", md_table(["claim", "source", "verdict", "clear", "difference (points)"], claims),
              ""]
    fig = write_supervision_seeds(summary, out / "supervision_seeds.png")
    if fig:
        lines += ["![supervision curve](supervision_seeds.png)", "",
                  "Mean over seeds (line), each seed (dots); the paper's Table 3 rows as diamonds where it has one.",
                  ""]
    path = out / "experiments.md"
    atomic_write_text(path, "\n".join(lines))
    return path
