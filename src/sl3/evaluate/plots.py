"""The report's figures (PNG, drawn on matplotlib Figures with the Agg canvas, never through pyplot, so that
importing sl3 leaves a notebook's backend alone): per-type bars of online subtask success with the
paper's figures as markers (Table 2a), the supervision curve (paper Figure 6), and a few demonstrations'
inferred segmentations against gold (paper Figure 5, drawn by sl3.evaluate.segfigure)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sl3.evaluate import paper
from sl3.evaluate.metrics import type_mean
from sl3.evaluate.segfigure import Panel, Row, draw_segmentations
from sl3.evaluate.tables import COLUMNS, avg_rate, with_ci
from sl3.io import save_figure

DPI = 110


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report: its heading, file and the sentence under it."""

    title: str
    path: Path
    caption: str


def subtask_bars_figure(results: dict[str, dict[str, Any]], section: str = "online") -> Figure | None:
    """Grouped bars, one group per column (Avg = the per-type mean, then the eight types), one bar per
    model with its 95% Wilson interval; the paper's figure for the same model and column as a diamond
    on the bar. None when no model has per-type results."""
    names = [n for n, r in results.items() if (r.get(section) or {}).get("by_type")]
    if not names:
        return None
    cols = ["Avg", *COLUMNS]
    # width from the number of bars (each about 0.22 in), height fixed: legible at 110 dpi for 1-7 models
    fig = Figure(figsize=(min(15.0, 1.0 + len(cols) * (0.35 + 0.22 * len(names))), 4.4), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    width = 0.8 / len(names)
    colours = matplotlib.colormaps["tab10"].colors
    marked = False
    for i, n in enumerate(names):
        by = results[n][section]["by_type"]
        rates = [avg_rate(by)] + [with_ci(by.get(c)) for c in COLUMNS]
        xs = [x - 0.4 + width * (i + 0.5) for x in range(len(cols))]
        vals = [100 * (r["rate"] or 0.0) if r else 0.0 for r in rates]
        err = [[max(0.0, v - 100 * r["ci95"][0]) if r and r.get("ci95") else 0.0 for v, r in zip(vals, rates)],
               [max(0.0, 100 * r["ci95"][1] - v) if r and r.get("ci95") else 0.0 for v, r in zip(vals, rates)]]
        ax.bar(xs, vals, width * 0.92, color=colours[i % 10], label=f"ours: {n}", yerr=err,
               error_kw={"elinewidth": 0.8, "capsize": 2, "ecolor": "0.25"})
        prow = paper.TABLE_2A.get(n) if section == "online" else None
        if prow:
            ax.scatter(xs, [prow[c] for c in cols], marker="D", s=34, facecolor="white", edgecolor="black",
                       linewidth=1.2, zorder=4, label=None if marked else "paper (Sharma et al. 2022), same model")
            marked = True
    counts = _counts(results, names, section)
    ax.set_xticks(range(len(cols)), [f"{c}\n{counts.get(c, '')}" for c in cols], fontsize=9)
    ax.axvline(0.5, color="0.7", lw=0.8)  # Avg is a summary, not a type
    ax.set_xlim(-0.5, len(cols) - 0.5)
    ax.set_ylim(0, 105)
    ax.set_ylabel(f"{section} subtask success (%)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    ax.set_title(f"{section.capitalize()} subtask success by type (Avg: mean of the per-type rates; "
                 "whiskers: 95% intervals)", fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda k: labels[k].startswith("paper"))  # ours first, then the paper
    ax.legend([handles[k] for k in order], [labels[k] for k in order], fontsize=8, loc="upper center",
              bbox_to_anchor=(0.5, -0.16), ncol=min(5, len(names) + int(marked)), frameon=False)
    fig.tight_layout()
    return fig


def _counts(results: dict[str, dict[str, Any]], names: Sequence[str], section: str) -> dict[str, str]:
    """'n=83' under each column (a range when the models' counts differ)."""
    out = {}
    for c in ["Avg", *COLUMNS]:
        ns = [(type_mean(results[n][section]["by_type"]) if c == "Avg" else results[n][section]["by_type"].get(c, {}))
              .get("n") for n in names]
        ns = [x for x in ns if x is not None]
        if ns:
            out[c] = f"n={min(ns)}" if min(ns) == max(ns) else f"n={min(ns)}–{max(ns)}"
    return out


def supervision_curve_figure(supervision: dict[float, dict[str, Any]]) -> Figure | None:
    """Offline accuracy against the annotated fraction: Avg (per-type mean, as the paper's Table 3) and
    pooled, each with its 95% band."""
    fs = sorted(f for f, s in supervision.items() if (s.get("mean") or {}).get("rate") is not None)
    if not fs:
        return None
    fig = Figure(figsize=(5.8, 3.9), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    xs = [100 * f for f in fs]
    series = [("ours Avg (per-type mean)", [avg_rate(supervision[f]["by_type"]) if supervision[f].get("by_type")
                                            else None for f in fs]),
              ("ours pooled", [with_ci(supervision[f]["mean"]) for f in fs])]
    for label, rs in series:
        if not all(r and r.get("rate") is not None for r in rs):
            continue
        line, = ax.plot(xs, [100 * r["rate"] for r in rs], marker="o", label=label)
        if all(r.get("ci95") for r in rs):
            ax.fill_between(xs, [100 * r["ci95"][0] for r in rs], [100 * r["ci95"][1] for r in rs],
                            color=line.get_color(), alpha=0.18, lw=0)
    ax.set_xscale("log")
    ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ax.minorticks_off()
    ax.set_ylim(0, 100)
    ax.set_xlabel("annotated training demonstrations (%)")
    ax.set_ylabel("offline subtask accuracy (%)")
    ax.set_title("Supervision curve (paper Fig. 6); bands: 95% intervals", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


# -- the segmentation figure's data: a run's segmentations of unannotated train demonstrations -------------

_NAV = {"MoveAhead": "ahead", "RotateLeft": "left", "RotateRight": "right", "LookUp": "up", "LookDown": "down"}
_VERB = {"PickupObject": "pick", "OpenObject": "open", "CloseObject": "close", "ToggleObjectOn": "on",
         "ToggleObjectOff": "off", "SliceObject": "slice"}


def abbreviate(spec: Any) -> str:
    """Short action name for the figure: 'ahead', 'pick Pen', 'put Pen→Plate' (classes as ALFRED spells them)."""
    if spec.action in _NAV:
        return _NAV[spec.action]
    if spec.action == "PutObject":
        return f"put {spec.object_class}→{spec.receptacle_class}"
    return f"{_VERB.get(spec.action, spec.action)} {spec.object_class or ''}".strip()


def _rows_agree(pred: Row, gold: Row, n: int) -> float:
    """Fraction of actions in the same-numbered segment in both rows (the action-level accuracy)."""
    def index(row: Row) -> list[int]:
        return [j for j, (a, b) in enumerate(row.segments) for _ in range(a, b)]
    p, g = index(pred), index(gold)
    return sum(x == y for x, y in zip(p, g)) / n if n else 0.0


def segmentation_panels(run_dir: Path, data: str | None = None, count: int = 3) -> tuple[list[Panel], str]:
    """Up to `count` unannotated train demonstrations of the run's last labelled segmentation (of different
    task types, 5-9 segments, short ones first so the figure stays readable), and the iteration's name."""
    from sl3.alfred.data import load_split
    from sl3.alfred.demos import build_demonstrations
    from sl3.alfred.paths import resolve_data_dir
    from sl3.io import read_json
    from sl3.segmentation.io import read_segmentations

    segdir = Path(run_dir) / "segmentations"
    files = sorted(segdir.glob("it*.jsonl")) if segdir.exists() else []
    files = [f for f in files if f.name.count(".") == 1]  # it{t}.jsonl: after labelling
    if not files:
        return [], ""
    fix = "train the run again (or leave it out of the report)"
    manifest = read_json(Path(run_dir) / "manifest.json", "the run's split manifest", fix)
    unann = set(manifest.get("unannotated") or ())
    segs = [s for s in read_segmentations(files[-1]) if s.demo_id in unann and s.labels]
    if not segs:
        return [], ""
    cfg = read_json(Path(run_dir) / "config.json", "the run's config", fix)
    cfg_data = cfg.get("data", {}).get("dir") if isinstance(cfg.get("data"), dict) else cfg.get("data")
    trajs = {t.task_id: t for t in load_split(resolve_data_dir(data or cfg_data), "train").trajectories}
    ranked = sorted(segs, key=lambda s: (not 5 <= s.num_segments <= 9, s.n_actions > 60, abs(s.n_actions - 40),
                                          s.demo_id))
    panels: list[Panel] = []
    seen_types: set[str] = set()
    for s in ranked:
        t = trajs.get(s.demo_id.split(":")[0])
        if t is None or t.task_type in seen_types:
            continue
        demo = next((d for d in build_demonstrations([t]) if d.demo_id == s.demo_id), None)
        if demo is None or len(demo.actions) != s.n_actions:
            continue
        seen_types.add(t.task_type)
        edges = [0, *demo.gold_boundaries, s.n_actions]
        gold = Row(tuple(zip(edges[:-1], edges[1:])), tuple(demo.descriptions))
        pred = Row(tuple(s.segments()), tuple(s.labels or ()))
        agree = _rows_agree(pred, gold, s.n_actions)
        panels.append(Panel(f"goal: “{demo.goal}”", tuple(abbreviate(a) for a in demo.actions), pred, gold,
                            note=f"{s.demo_id}, {t.task_type}, {s.n_actions} actions; {100 * agree:.0f}% of the "
                                 "actions in the gold segment of the same number"))
        if len(panels) == count:
            break
    return panels, files[-1].stem.replace("it", "iteration ")


def _save(fig: Figure | None, path: Path) -> Path | None:
    if fig is None:
        return None
    save_figure(fig, path, dpi=DPI)
    return path


BARS_CAPTION = ("Bars: ours, whiskers their 95% intervals (Wilson; MOVER-Wilson for Avg); white diamonds: the "
                "paper's figure for the same model (Table 2a; AI2-THOR with images, so a reference, not "
                "like-for-like). n under each type: subtask episodes.")
CURVE_CAPTION = ("Offline subtask accuracy against the fraction of annotated training demonstrations: Avg "
                 "(per-type mean, 95% MOVER-Wilson band) and pooled (95% Wilson band).")
LADDER_CAPTION = ("End-to-end success with each component of the agent replaced in turn by its oracle (gold plan, "
                  "the expert's navigation end pose, the expert's interactions; dark: the rows with no oracle, the "
                  "paper's end-to-end figures), and, for the failed episodes, what their first failing step failed at "
                  "(docs/evaluation.md, the ladder).")
CURVES_CAPTION = ("Left: each model's train (dashed) and dev (solid) negative log-likelihood per epoch, the update "
                  "phases laid end to end. Middle: segmentation accuracy of the unannotated train demos after each "
                  "iteration's segmentation (the HMM, then the latent loop's). Right: how often q's labels of those "
                  "demos name the same skill (subgoal type and object), type, object, or exact text as the held-back human "
                  "description of the gold segment they overlap most.")
SEGMENTS_CAPTION = ("Unannotated train demonstrations after {when}: the top row of each panel is (SL)^3's "
                    "segmentation and its generated labels, the row under it the gold segments with the human step "
                    "descriptions (never seen in training); segments of the same number share a colour. Beneath: "
                    "each action (grey: navigation), dotted lines at the gold cuts.")


def make_plots(out: Path, results: dict[str, dict[str, Any]], supervision: dict[float, dict[str, Any]],
               run_dirs: dict[str, Path], data: str | None = None) -> list[ReportFigure]:
    """Write the report's PNGs into `out`; the figures written, in the report's order."""
    figs: list[ReportFigure] = []
    p = _save(subtask_bars_figure(results), out / "subtask_success.png")
    if p:
        figs.append(ReportFigure("Online subtask success by type", p, BARS_CAPTION))
    p = _save(supervision_curve_figure(supervision), out / "supervision_curve.png")
    if p:
        figs.append(ReportFigure("Supervision curve", p, CURVE_CAPTION))
    from sl3.evaluate.ladder_plot import ladder_figure

    with_ladder = [(n, r["ladder"]) for n, r in results.items() if (r.get("ladder") or {}).get("rows")]
    if with_ladder:
        name, lad = with_ladder[0]
        p = _save(ladder_figure(lad), out / "ladder.png")
        if p:
            figs.append(ReportFigure(f"The evaluation ladder, {name}", p, LADDER_CAPTION))
    sl3_runs = [d for n, d in run_dirs.items() if n.startswith("(SL)^3")]
    if sl3_runs:
        panels, when = segmentation_panels(sl3_runs[0], data)
        figs += run_figures(sl3_runs[0], out, "(SL)^3", panels, when,
                            "Inferred segmentations and labels (paper Figure 5)", CURVES_CAPTION, SEGMENTS_CAPTION)
    return figs


def run_figures(run: Path, out: Path, name: str, panels: list[Any], when: str, segments_title: str,
                curves_caption: str, segments_caption: str) -> list[ReportFigure]:
    """One (SL)^3 run's figures of a report, written into `out`: its training curves and, where `panels`
    (its segmentation examples, drawn after `when`) has any, the segmentation example; each report
    (ALFRED's, a closed-loop domain's) words the captions for its data."""
    from sl3.evaluate.training_curves import write_curves

    figs: list[ReportFigure] = []
    p = write_curves(run, out / "training_curves.png")
    if p:
        figs.append(ReportFigure(f"Training curves of the {name} run", p, curves_caption))
    if panels:
        path = out / "segmentation_example.png"
        draw_segmentations(panels, path)
        figs.append(ReportFigure(segments_title, path, segments_caption.format(when=when)))
    return figs


def rate_bars_figure(rates: dict[str, dict[str, Any] | None], ylabel: str, title: str,
                     references: dict[str, float] | None = None, reference_label: str = "published") -> Figure | None:
    """One bar per entry of `rates` (name -> a rate record: rate, n, ci95), whiskers its 95% interval and n under
    its name; `references` (name -> a figure in %) drawn as white diamonds on the bars they belong to. None when
    no entry has a rate. The report's success per policy and success per step type."""
    names = [n for n, r in rates.items() if r and r.get("rate") is not None]
    if not names:
        return None
    fig = Figure(figsize=(max(4.2, 1.2 + 1.05 * len(names)), 3.9), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    colours = matplotlib.colormaps["tab10"].colors
    recs = [with_ci(rates[n]) or rates[n] for n in names]
    vals = [100 * r["rate"] for r in recs]
    err = [[max(0.0, v - 100 * r["ci95"][0]) if r.get("ci95") else 0.0 for v, r in zip(vals, recs)],
           [max(0.0, 100 * r["ci95"][1] - v) if r.get("ci95") else 0.0 for v, r in zip(vals, recs)]]
    xs = list(range(len(names)))
    bars = ax.bar(xs, vals, 0.62, color=[colours[i % 10] for i in xs], yerr=err,
                  error_kw={"elinewidth": 0.9, "capsize": 3, "ecolor": "0.25"})
    for bar, v in zip(bars, vals):
        ax.annotate(f"{v:.1f}", (bar.get_x() + bar.get_width() / 2, v), textcoords="offset points", xytext=(9, 2),
                    fontsize=8)
    refs = [(x, references[n]) for x, n in zip(xs, names) if references and n in references]
    if refs:
        ax.scatter([x for x, _ in refs], [v for _, v in refs], marker="D", s=38, facecolor="white",
                   edgecolor="black", linewidth=1.2, zorder=4, label=reference_label)
        ax.legend(fontsize=8, loc="upper right")
    ax.set_xticks(xs, [f"{n}\nn={r['n']}" for n, r in zip(names, recs)], fontsize=9)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylim(0, 105)
    ax.set_ylabel(ylabel, fontsize=10)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    fig.tight_layout()
    return fig
