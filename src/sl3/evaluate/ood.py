"""Out-of-distribution goals (paper Appendix A): novel subtask orders and combinations, novel objects and
verbs, and impossible goals. A plan is well formed when every step parses to a known skill and none is
runaway decoding."""

from __future__ import annotations

from collections import Counter
from typing import Any

from sl3.alfred.skills import mentioned_objects, parse_skill, same_object

OOD_PROMPTS: dict[str, list[str]] = {
    "novel order": ["Slice a heated apple.", "Heat an apple, then slice it.", "Put a sliced and cooled tomato on the table."],
    "novel combination": ["Clean and cool an apple.", "Clean a mug and heat it.", "Cool a potato and put it in the microwave."],
    "novel object": ["Put a carrot in the fridge.", "Heat a carrot.", "Put a mask on the sofa."],
    "novel verb": ["Scrub the plate and put it on the counter.", "Squash the tomato."],
    "impossible": ["Clean the bowl and then slice it."],
    "long": ["Slice a potato, then clean it, then heat it, then cool it and put it on the table."],
}


# What each prompt's plan must do to be correct, not only well formed: (subgoal type, a class the step must
# name or None where the object is not an ALFRED class), in this order (a plan may do more between them).
# The novel verb "squash" and the impossible goal have no correct plan to check against.
OOD_REQUIREMENTS: dict[str, tuple[tuple[str, str | None], ...] | None] = {
    "Slice a heated apple.": (("HeatObject", "Apple"), ("SliceObject", "Apple")),
    "Heat an apple, then slice it.": (("HeatObject", "Apple"), ("SliceObject", "Apple")),
    "Put a sliced and cooled tomato on the table.": (("SliceObject", "Tomato"), ("CoolObject", "Tomato"),
                                                     ("PutObject", "DiningTable")),
    "Clean and cool an apple.": (("CleanObject", "Apple"), ("CoolObject", "Apple")),
    "Clean a mug and heat it.": (("CleanObject", "Mug"), ("HeatObject", "Mug")),
    "Cool a potato and put it in the microwave.": (("CoolObject", "Potato"), ("PutObject", "Microwave")),
    "Put a carrot in the fridge.": (("PutObject", "Fridge"),),
    "Heat a carrot.": (("HeatObject", None),),
    "Put a mask on the sofa.": (("PutObject", "Sofa"),),
    "Scrub the plate and put it on the counter.": (("CleanObject", "Plate"), ("PutObject", "CounterTop")),
    "Squash the tomato.": None,
    "Clean the bowl and then slice it.": None,
    "Slice a potato, then clean it, then heat it, then cool it and put it on the table.": (
        ("SliceObject", "Potato"), ("CleanObject", "Potato"), ("HeatObject", "Potato"), ("CoolObject", "Potato"),
        ("PutObject", "DiningTable")),
}


def correct(plan: list[str], requirements: tuple[tuple[str, str | None], ...]) -> bool:
    """Whether the plan's steps do the required skills in order (an ordered subsequence: each required
    (type, class) met by a later step than the one before, the class among the classes the step names)."""
    i = 0
    for step in plan:
        if i == len(requirements):
            break
        kind, cls = requirements[i]
        sk = parse_skill(step)
        if sk is not None and sk.kind == kind and (cls is None or any(same_object(cls, c) for c in mentioned_objects(step))):
            i += 1
    return i == len(requirements)


# Degenerate decoding ("open the apple and open the apple and ...") still parses to a skill. Of ALFRED
# train's 141,026 step descriptions none has more than 52 words and none repeats a word trigram more
# than 4 times, so a step beyond either bound is not one a person would write.
MAX_STEP_WORDS = 60
MAX_TRIGRAM_REPEATS = 4


def degenerate(step: str) -> bool:
    """Whether a plan step is runaway decoding: too long, or one word trigram repeated over and over."""
    words = step.lower().replace(",", " ").replace(".", " ").split()
    if len(words) > MAX_STEP_WORDS:
        return True
    counts = Counter(tuple(words[i : i + 3]) for i in range(len(words) - 2))
    return max(counts.values(), default=0) > MAX_TRIGRAM_REPEATS


def well_formed(plan: list[str]) -> tuple[bool, list[str | None]]:
    """(every step parses to a known skill and none is degenerate, the skill shown for each step:
    "Kind(Object)", "degenerate: Kind(Object)", or None when it names no known skill)."""
    skills = [parse_skill(s) for s in plan]
    runaway = [degenerate(s) for s in plan]
    shown = [None if k is None else ("degenerate: " if bad else "") + f"{k.kind}({k.object_class})"
             for k, bad in zip(skills, runaway)]
    ok = bool(plan) and all(k is not None and not bad for k, bad in zip(skills, runaway))
    return ok, shown


def ood_report(controller: Any) -> dict[str, Any]:
    rows = []
    for category, prompts in OOD_PROMPTS.items():
        plans = controller.plans(prompts)
        for goal, plan in zip(prompts, plans):
            ok, skills = well_formed(plan)
            reqs = OOD_REQUIREMENTS.get(goal)
            rows.append({"category": category, "goal": goal, "plan": plan, "skills": skills, "well_formed": ok,
                         "requires": None if reqs is None else [f"{k}({c})" for k, c in reqs],
                         "correct": None if reqs is None else ok and correct(plan, reqs)})
    checked = [r for r in rows if r["correct"] is not None]
    return {"prompts": len(rows), "well_formed": sum(r["well_formed"] for r in rows),
            "checked": len(checked), "correct": sum(r["correct"] for r in checked), "plans": rows}


def render_ood(r: dict[str, Any]) -> str:
    lines = [f"{r['well_formed']} of {r['prompts']} plans well formed (every step parses to a known skill and none is runaway text)"]
    if "correct" in r:
        lines.append(f"{r['correct']} of {r['checked']} checkable plans correct (the skills the goal requires, in order)")
    lines.append("")
    for row in r["plans"]:
        verdict = "ok" if row["well_formed"] else "NOT well formed"
        if row.get("correct") is not None:
            verdict += ", correct" if row["correct"] else f", NOT correct (needs {' then '.join(row['requires'])})"
        lines.append(f"[{row['category']}] {row['goal']}  ->  {verdict}")
        for step, sk in zip(row["plan"], row["skills"]):
            lines.append(f"    - {step}    [{sk or 'unparsed'}]")
    return "\n".join(lines)
