"""Readable tables of evaluation results (markdown, so the same text serves the terminal and report.md)."""

from __future__ import annotations

from typing import Any, Sequence

from sl3.evaluate.metrics import SUBTASK_COLUMNS, type_mean

COLUMNS = list(SUBTASK_COLUMNS.values())


def pct(r: dict[str, Any] | None) -> str:
    """'12.3 [8.1–17.9] (n=59)': the rate, its 95% Wilson interval when known, its count (in %)."""
    if not r or r.get("rate") is None:
        return "–"
    ci = r.get("ci95")
    band = f" [{100 * ci[0]:.1f}–{100 * ci[1]:.1f}]" if ci else ""
    spread = f" ±{100 * r['spread'] / 2:.1f} over seeds" if r.get("spread") is not None else ""
    return f"{100 * r['rate']:.1f}{band}{spread} (n={r['n']})"


def pct_short(r: dict[str, Any] | None) -> str:
    if not r or r.get("rate") is None:
        return "–"
    return f"{100 * r['rate']:.0f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


SUBTASK_HEADER = ["model", "Avg", "All"] + COLUMNS


def subtask_row(name: str, res: dict[str, Any] | None) -> list[str]:
    """A row under SUBTASK_HEADER: Avg = the mean of the per-type rates (paper Table 2a's "Avg"),
    All = pooled over every subtask, then each type."""
    if not res or "mean" not in res:
        return [name, "–", "–"] + ["–"] * len(COLUMNS)
    by = res.get("by_type", {})
    return [name, pct_short(type_mean(by)), pct_short(res["mean"])] + [pct_short(by.get(c)) for c in COLUMNS]


def counts_row(res: dict[str, Any] | None) -> str:
    if not res or "by_type" not in res:
        return ""
    return ", ".join(f"{c} {res['by_type'][c]['n']}" for c in COLUMNS if c in res["by_type"])


def render_evaluation(r: dict[str, Any]) -> str:
    out = [f"# {r['variant']} run {r['run']} on {r['split']} ({r['trajectories']} trajectories, "
           f"{r['demonstrations']} demonstrations)", ""]
    for key, title in (("offline", "Offline subtask accuracy (%)"), ("online", "Online subtask success (%)")):
        if key in r and "mean" in r[key]:
            out += [f"## {title}", md_table(SUBTASK_HEADER, [subtask_row(r["variant"], r[key])]),
                    f"subtasks per type: {counts_row(r[key])}", ""]
    if "plan" in r:
        p = r["plan"]
        if "step" in p:
            out += ["## Plan accuracy (controller, greedy)",
                    md_table(["exact step", "exact plan", "skill step", "skill plan"],
                             [[pct(p["step"]), pct(p["plan"]), pct(p["skill_step"]), pct(p["skill_plan"])]]), ""]
        else:
            out += [f"## Plan accuracy: {p.get('note')}", ""]
    if "segmentation" in r:
        s = r["segmentation"]
        if "accuracy" in s:
            out += ["## Segmentation by the trained executor's DP (against gold)",
                    md_table(["accuracy", "boundary F1", "F1 (tol 1)", "segment count error", "demos"],
                             [[f"{100 * s['accuracy']:.1f}", f"{100 * s['boundary_f1']:.1f}",
                               f"{100 * s['boundary_f1_tol1']:.1f}", f"{s['segment_count_error']:.2f}",
                               str(s["n_demos"])]]), ""]
    for key, title in (("end_to_end", "End-to-end task success"), ("end_to_end_planner", "End-to-end, planner navigation")):
        if key in r and "success_rate" in r[key]:
            e = r[key]
            skipped = e.get("skipped_goal_at_start", 0)
            note = f" ({skipped} not scored: goal already met at the start)" if skipped else ""
            out += [f"## {title}: {pct(e['success_rate'])}{note}",
                    md_table(["task type", "success"], [[k, pct(v)] for k, v in e["by_task_type"].items()]), ""]
    return "\n".join(out)
