"""The supervision curve over seeds (`sl3.evaluate.experiments`): mean per fraction, every seed as a dot."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sl3.evaluate import paper
from sl3.io import save_figure

_FRACTION = re.compile(r"^\(SL\)\^3 \(([\d.]+)%\)$")


def write_supervision_seeds(summary: dict[str, Any], path: Path) -> Path | None:
    points = sorted((float(m.group(1)), name) for name in summary["rows"] if (m := _FRACTION.match(name)))
    if not points:
        return None
    fig = Figure(figsize=(5.8, 3.9), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    xs = [x for x, _ in points]
    ax.plot(xs, [100 * summary["rows"][n]["mean"] for _, n in points], "-o", label="ours: mean over seeds")
    labelled = False
    for x, n in points:
        vals = summary["rows"][n]["values"]
        ax.scatter([x] * len(vals), [100 * v for v in vals], s=12, color="k", alpha=0.5, zorder=3)
        if n in paper.TABLE_3:
            ax.scatter([x], [paper.TABLE_3[n]], marker="D", color="w", edgecolor="k", zorder=4,
                       label=None if labelled else "paper (Table 3)")
            labelled = True
    ax.set_xscale("log")
    ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ax.minorticks_off()
    ax.set_ylim(0, 100)
    ax.set(xlabel="annotated training demonstrations (%)", ylabel="offline subtask accuracy, Avg (%)",
           title=f"Supervision curve, {_seeds_per_point(summary, [n for _, n in points])} seed(s) per point")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)
    return path


def _seeds_per_point(summary: dict[str, Any], names: list[str]) -> str:
    """The seeds behind the points as drawn ("1-3" while a partial run has fewer for some), not the seeds asked."""
    got = sorted({summary["rows"][n]["seeds"] for n in names})
    return str(got[0]) if len(got) == 1 else f"{got[0]}-{got[-1]}"
