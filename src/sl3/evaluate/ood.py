"""Out-of-distribution goals (paper Appendix A): novel subtask orders and combinations, novel objects and
verbs, and impossible goals. A plan is well formed when every step parses to a known skill."""

from __future__ import annotations

from typing import Any

from sl3.evaluate.skills import parse_skill

OOD_PROMPTS: dict[str, list[str]] = {
    "novel order": ["Slice a heated apple.", "Heat an apple, then slice it.", "Put a sliced and cooled tomato on the table."],
    "novel combination": ["Clean and cool an apple.", "Clean a mug and heat it.", "Cool a potato and put it in the microwave."],
    "novel object": ["Put a carrot in the fridge.", "Heat a carrot.", "Put a mask on the sofa."],
    "novel verb": ["Scrub the plate and put it on the counter.", "Squash the tomato."],
    "impossible": ["Clean the bowl and then slice it."],
    "long": ["Slice a potato, then clean it, then heat it, then cool it and put it on the table."],
}


def well_formed(plan: list[str]) -> tuple[bool, list[str | None]]:
    skills = [parse_skill(s) for s in plan]
    shown = [None if k is None else f"{k.kind}({k.object_class})" for k in skills]
    return bool(plan) and all(k is not None for k in skills), shown


def ood_report(controller: Any) -> dict[str, Any]:
    rows = []
    for category, prompts in OOD_PROMPTS.items():
        plans = controller.plans(prompts)
        for goal, plan in zip(prompts, plans):
            ok, skills = well_formed(plan)
            rows.append({"category": category, "goal": goal, "plan": plan, "skills": skills, "well_formed": ok})
    return {"prompts": len(rows), "well_formed": sum(r["well_formed"] for r in rows), "plans": rows}


def render_ood(r: dict[str, Any]) -> str:
    lines = [f"{r['well_formed']} of {r['prompts']} plans well formed (every step parses to a known skill)", ""]
    for row in r["plans"]:
        lines.append(f"[{row['category']}] {row['goal']}  ->  {'ok' if row['well_formed'] else 'NOT well formed'}")
        for step, sk in zip(row["plan"], row["skills"]):
            lines.append(f"    - {step}    [{sk or 'unparsed'}]")
    return "\n".join(lines)
