"""The paper's experiments at a size that runs here (issue 14 part 3): the supervision curve (paper Figure 6)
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
from sl3.evaluate.tables import avg_rate, md_table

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


def experiments_for(pretrained_backbone: bool, fractions: Sequence[float] = FRACTIONS) -> list[Experiment]:
    """The supervision fractions, then the ablations (no-pretrain only where a pretrained backbone is used)."""
    out = [Experiment(_frac_name(f), f"sup-{f:g}", {"data.fraction": f}) for f in fractions]
    out += [Experiment("no-latent", "no-latent", {"data.fraction": 0.1, "algorithm.no_latent": True}),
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


def run_experiments(preset: str, out: Path, data: str | None, split: str, limit: int | None, seeds: int,
                    extra: dict[str, Any] | None = None, fractions: Sequence[float] = FRACTIONS) -> dict[str, Any]:
    """Train and evaluate every (experiment, seed); write experiments.md / .json and the curve; the summary."""
    from sl3.evaluate.report import Variant, evaluate_variant, train_variant
    from sl3.train.config import preset_config

    out = Path(out)
    pretrained = preset_config(preset).model.backbone != "tiny"
    obs_cache = out / "observations-train.npz"
    per_seed: dict[str, list[float]] = {}
    for e in experiments_for(pretrained, fractions):
        for seed in range(seeds):
            run_dir = train_variant(preset, Variant(e.name, e.key, e.overrides), out, data, seed, obs_cache, extra)
            key = e.key if seed == 0 else f"{e.key}-seed{seed}"
            res = evaluate_variant(run_dir, out, key, split, data, limit, ("offline",))
            v = offline_avg(res)
            if v is not None:
                per_seed.setdefault(e.name, []).append(v)
    stats = {name: seed_stats(v) for name, v in per_seed.items()}
    verdicts = [judge(c, stats) for c in claims_for(list(stats))]
    summary = {"preset": preset, "split": split, "limit": limit, "seeds": seeds, "metric": "offline Avg",
               "rows": stats, "claims": verdicts}
    (out / "experiments.json").write_text(json.dumps(summary, indent=1))
    write_experiments_report(out, summary)
    return summary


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
             md_table(["row", "mean", "sd", "spread", "seeds", "paper"], rows), "",
             "## The paper's orderings", "",
             "held: the mean is higher as the paper says; clear: every seed of the first above every seed of the "
             "second.", "", md_table(["claim", "source", "verdict", "clear", "difference (points)"], claims), ""]
    fig = write_supervision_seeds(summary, out / "supervision_seeds.png")
    if fig:
        lines += ["![supervision curve](supervision_seeds.png)", "",
                  "Mean over seeds (line), each seed (dots); the paper's Table 3 rows as diamonds where it has one.",
                  ""]
    path = out / "experiments.md"
    path.write_text("\n".join(lines))
    return path
