"""The report's figures (PNG, matplotlib's Agg backend): the supervision curve (paper Figure 6), per-type
bars of online subtask success (Table 2a), and one demonstration's inferred segmentation and labels drawn
as in the paper's Figure 5."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sl3.evaluate.tables import COLUMNS  # noqa: E402


def subtask_bars(results: dict[str, dict[str, Any]], path: Path) -> Path | None:
    names = [n for n, r in results.items() if r.get("online", {}).get("by_type")]
    if not names:
        return None
    fig, ax = plt.subplots(figsize=(10, 4))
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        by = results[n]["online"]["by_type"]
        vals = [100 * (by.get(c, {}).get("rate") or 0.0) for c in COLUMNS]
        ax.bar([x + i * width for x in range(len(COLUMNS))], vals, width, label=n)
    ax.set_xticks([x + width * (len(names) - 1) / 2 for x in range(len(COLUMNS))], COLUMNS)
    ax.set_ylabel("online subtask success (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    ax.set_title("Online subtask success by type")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def supervision_curve(supervision: dict[float, dict[str, Any]], path: Path) -> Path | None:
    pts = sorted((f, s["mean"]["rate"]) for f, s in supervision.items() if s.get("mean", {}).get("rate") is not None)
    if not pts:
        return None
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot([100 * f for f, _ in pts], [100 * v for _, v in pts], marker="o")
    ax.set_xscale("log")
    ax.set_xlabel("annotated demonstrations (%)")
    ax.set_ylabel("offline subtask accuracy (%)")
    ax.set_title("Supervision curve (paper Fig. 6)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def segmentation_figure(run_dir: Path, path: Path, data: str | None = None) -> Path | None:
    """One unannotated train demonstration: its inferred segments (colours), labels, and the gold cuts."""
    from sl3.alfred.language import action_text
    from sl3.segment.io import read_segmentations
    from sl3.train.checkpoint import RunState

    segdir = Path(run_dir) / "segmentations"
    files = sorted(segdir.glob("it*.jsonl")) if segdir.exists() else []
    files = [f for f in files if f.name.count(".") == 1]  # it{t}.jsonl: after labelling
    if not files:
        return None
    import json

    manifest = json.loads((Path(run_dir) / "manifest.json").read_text())
    unann = set(manifest["unannotated"])
    segs = [s for s in read_segmentations(files[-1]) if s.demo_id in unann and s.labels]
    if not segs:
        return None
    seg = sorted(segs, key=lambda s: (abs(s.num_segments - 7), s.demo_id))[0]
    from sl3.alfred.data import load_split
    from sl3.alfred.demos import build_demonstrations
    from sl3.alfred.paths import resolve_data_dir

    cfg = json.loads((Path(run_dir) / "config.json").read_text())
    res = load_split(resolve_data_dir(data or cfg.get("data", {}).get("dir") if isinstance(cfg.get("data"), dict) else cfg.get("data")), "train")
    task = seg.demo_id.split(":")[0]
    demo = next(d for d in build_demonstrations(t for t in res.trajectories if t.task_id == task)
                if d.demo_id == seg.demo_id)
    texts = [action_text(a) for a in demo.actions]
    n = len(texts)
    fig, ax = plt.subplots(figsize=(12, 2.2 + 0.12 * n))
    colors = plt.cm.tab10.colors
    for j, (a, b) in enumerate(seg.segments()):
        ax.barh(0, b - a, left=a, color=colors[j % 10], alpha=0.8, height=0.6)
        ax.text((a + b) / 2, 0.45, seg.labels[j], ha="center", va="bottom", fontsize=7, rotation=25)
    for g in demo.gold_boundaries:
        ax.axvline(g, color="black", ls="--", lw=1)
    ax.set_xlim(0, n)
    ax.set_ylim(-0.6, 2.0)
    ax.set_yticks([])
    ax.set_xticks(range(n), texts, rotation=90, fontsize=6)
    ax.set_title(f"Inferred segments and labels of unannotated demo {seg.demo_id} ({RunState.load(run_dir).done[-1]})"
                 f" — goal: {demo.goal}  (dashed: gold boundaries)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_plots(out: Path, results: dict[str, dict[str, Any]], supervision: dict[float, dict[str, Any]],
               run_dirs: dict[str, Path]) -> dict[str, Path]:
    figs: dict[str, Path] = {}
    p = subtask_bars(results, out / "subtask_success.png")
    if p:
        figs["Online subtask success by type"] = p
    p = supervision_curve(supervision, out / "supervision_curve.png")
    if p:
        figs["Supervision curve"] = p
    sl3_runs = [d for n, d in run_dirs.items() if n.startswith("(SL)^3")]
    if sl3_runs:
        p = segmentation_figure(sl3_runs[0], out / "segmentation_example.png")
        if p:
            figs["An inferred segmentation (paper Figure 5)"] = p
    return figs
