"""The evaluation ladder (sl3.evaluate.ladder) as a figure (its table: sl3.evaluate.tables.ladder_table).

The figure has one row per rung, learned components marked: on the left the success rate with its 95%
interval, on the right what the failed episodes failed at first (the share of each reason), so the
component that costs the most is the longest bar of its colour.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


# colours by component, so controller / navigation / interaction failures read apart at a glance
REASON_COLOURS = {
    "controller: wrong skill/object": "#d62728", "controller: ended the plan early": "#ff9896",
    "controller: plan too long": "#e377c2", "navigation: did not reach": "#1f77b4",
    "interaction: refused": "#2ca02c", "interaction: wrong STOP": "#98df8a", "interaction: step limit": "#bcbd22",
    "episode: refused-action limit": "#7f7f7f", "episode: step limit": "#c7c7c7",
    "goal not met after the plan": "#9467bd", "executor: stopped before the goal": "#8c564b",
}


def rung_label(row: dict[str, Any]) -> str:
    return f"{row['controller']} plan · {row['navigation']} nav · {row['interactions']} interact"


def ladder_figure(res: dict[str, Any]) -> Figure | None:
    """Success per rung with its interval, and the mix of first-failure reasons of its failed episodes."""
    if not res.get("rows"):
        return None
    rows = res["rows"]
    n = len(rows)
    height = 0.42 * n + 1.9  # inches: the rows, then the axis labels and a two-line legend underneath
    fig = Figure(figsize=(12.5, height))
    ax_s, ax_f = fig.subplots(1, 2, sharey=True, gridspec_kw={"width_ratios": [1, 1.3]})
    ys = list(range(n))[::-1]
    for y, r in zip(ys, rows):
        sr = r["success_rate"]
        rate = 100 * (sr["rate"] or 0.0)
        lo, hi = (100 * sr["ci95"][0], 100 * sr["ci95"][1]) if sr.get("ci95") else (rate, rate)
        learned = r["controller"] == "pi_C" and r["interactions"] == "pi_E" and r["navigation"] != "expert"
        ax_s.barh(y, rate, color="#444" if learned else "#9ecae1", height=0.7)
        ax_s.errorbar(rate, y, xerr=[[rate - lo], [hi - rate]], fmt="none", ecolor="black", capsize=2, lw=0.8)
        ax_s.text(hi + 1.5, y, f"{rate:.1f}%  (n={sr['n']})", va="center", fontsize=8)
        fails = sum(r["failure_reasons"].values())
        left = 0.0
        for reason, count in r["failure_reasons"].items():
            share = 100 * count / fails
            ax_f.barh(y, share, left=left, color=REASON_COLOURS.get(reason, "#17becf"), height=0.7,
                      label=reason)
            left += share
    ax_s.set_yticks(ys, [rung_label(r) for r in rows], fontsize=8)
    ax_s.set_xlim(0, 135)
    ax_s.set_xticks(range(0, 101, 20))
    ax_s.set_xlabel("end-to-end task success (%), 95% interval")
    ax_s.set_title("success (dark: no oracle)", fontsize=9)
    ax_f.set_xlim(0, 100)
    ax_f.set_xlabel("first failing step of the failed episodes (% of them)")
    ax_f.set_title("why episodes failed", fontsize=9)
    handles, labels = ax_f.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    fig.legend(unique.values(), unique.keys(), fontsize=7.5, loc="lower center", ncol=4, frameon=False)
    fig.subplots_adjust(left=0.22, right=0.98, top=1 - 0.35 / height, bottom=1.25 / height, wspace=0.04)
    return fig
