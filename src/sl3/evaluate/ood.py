"""Out-of-distribution goals (paper Appendix A): pi_C's plans for goals ALFRED's train never states, judged
per category.

The goal set is data (`sl3.evaluate.ood_goals`), read and checked by `load_goals`. A plan is well formed when
every step reads as a known skill (`read_step`, on `sl3.alfred.skills.parse_skill`) and none is runaway
decoding; it is correct when it is well formed and its steps do the goal's required skills in the required order
(`correct`: an ordered subsequence; the plan may do more between them). A wrong plan gets the kind of its failure
(`failure`): degenerate, missing skill, wrong skill, wrong object, wrong receptacle, wrong order, or an unparsed
step. The figures are per category, with n and 95% Wilson intervals (`summarise`); docs/evaluation.md.
"""

from __future__ import annotations

import itertools
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Union

from sl3.alfred.constants import OBJECT_CLASSES, SLICE_PIECES, STATIC_CLASSES
from sl3.alfred.skills import Skill, mentioned_objects, parse_skill, same_object
from sl3.errors import DataError
from sl3.evaluate.metrics import Rate

# the order categories are reported in; the last two are counted apart from the OOD figures: impossible goals have
# no correct plan, and seen tasks (ALFRED task types in new words) are the control
CATEGORIES: tuple[str, ...] = ("novel order", "novel combination", "novel object", "absent object", "novel verb",
                               "longer", "shorter", "impossible", "seen task")
APART: frozenset[str] = frozenset({"impossible", "seen task"})
# how many skills a goal of a category requires (a group counts each of its skills)
CATEGORY_LENGTHS: dict[str, tuple[int, int]] = {"longer": (3, 5), "shorter": (1, 2)}
REQUIRABLE: tuple[str, ...] = ("PickupObject", "PutObject", "CleanObject", "HeatObject", "CoolObject",
                               "SliceObject", "ToggleObject")
# ALFRED's state changes happen in one appliance each (the env's CONTENTS_CHANGES): a step that cools the tomato in
# the microwave does not cool it
APPLIANCES: dict[str, str] = {"HeatObject": "Microwave", "CoolObject": "Fridge", "CleanObject": "SinkBasin"}
# constants.json's VAL_ACTION_OBJECTS list per state change (what ALFRED's tasks may ask that skill of)
AFFORDANCES: dict[str, str] = {"HeatObject": "Heatable", "CoolObject": "Coolable", "CleanObject": "Cleanable",
                               "SliceObject": "Sliceable", "ToggleObject": "Toggleable"}
STATE_CHANGES: tuple[str, ...] = ("HeatObject", "CoolObject", "CleanObject", "SliceObject")
FAILURES: tuple[str, ...] = ("degenerate", "missing skill", "wrong skill", "wrong object", "wrong receptacle",
                             "wrong order", "unparsed step")
ANY = "any"
GOALS_FILE = "sl3/evaluate/ood_goals.py"
_WHOLE = {piece: whole for whole, (piece, _) in SLICE_PIECES.items()}
_REQUIREMENT_RE = re.compile(r"^(\w+)\((\w+)(?:, (\w+))?\)$")


class Requirement(NamedTuple):
    """One skill a goal requires: a high_pddl subgoal type, the class it acts on (None: an object ALFRED lacks,
    met by any) and, for PutObject, the receptacle."""

    kind: str
    object: str | None
    receptacle: str | None = None

    def __str__(self) -> str:
        obj = self.object or ANY
        return f"{self.kind}({obj}, {self.receptacle})" if self.receptacle else f"{self.kind}({obj})"


# an item of a goal's requirements: one skill, or a group done in any order (all before the next item); a
# Requirement is itself a tuple, so tell them apart with isinstance(x, Requirement)
Item = Union[Requirement, tuple[Requirement, ...]]


@dataclass(frozen=True)
class OodGoal:
    goal: str
    category: str
    requires: tuple[Item, ...] | None  # None: impossible, no correct plan
    why: str | None = None  # impossible: why
    forbidden: Requirement | None = None  # impossible: the skill ALFRED cannot do, where there is one

    @property
    def ood(self) -> bool:
        """Whether the goal counts in the OOD figures (checkable, and not the seen-task control)."""
        return self.requires is not None and self.category not in APART


def normalise_goal(text: str) -> str:
    """Lower case, punctuation dropped, spaces collapsed: how goal texts are compared with train's."""
    return " ".join(re.sub(r"[^a-z0-9 ]", " ", text.lower()).split())


def parse_requirement(text: str) -> Requirement:
    """ "HeatObject(Apple)" / "PutObject(any, Fridge)" -> Requirement; ValueError naming the rule broken."""
    m = _REQUIREMENT_RE.match(text.strip()) if isinstance(text, str) else None
    if not m:
        raise ValueError(f"requirement {text!r} is not 'Kind(Object)' or 'PutObject(Object, Receptacle)'")
    kind, obj, recep = m.groups()
    if kind not in REQUIRABLE:
        raise ValueError(f"requirement {text!r}: {kind} is not one of {', '.join(REQUIRABLE)}")
    for cls in (obj, recep):
        if cls is not None and cls != ANY and cls not in OBJECT_CLASSES:
            raise ValueError(f"requirement {text!r}: {cls} is not an ALFRED class (sl3.alfred.constants.OBJECT_CLASSES;"
                             f" '{ANY}' for an object ALFRED lacks)")
    if obj in _WHOLE:
        raise ValueError(f"requirement {text!r}: name the whole object ({_WHOLE[obj]}), as ALFRED's high_pddl does")
    if (kind == "PutObject") != (recep is not None):
        raise ValueError(f"requirement {text!r}: PutObject, and only PutObject, names a receptacle")
    if recep == ANY:
        raise ValueError(f"requirement {text!r}: the receptacle must be an ALFRED class")
    return Requirement(kind, None if obj == ANY else obj, recep)


def flat(requires: Iterable[Item]) -> list[Requirement]:
    """The requirements with groups spread out, in the order listed."""
    return [r for item in requires for r in ((item,) if isinstance(item, Requirement) else item)]


def impossibility(req: Requirement, constants: Mapping[str, Any], sliced: bool = False) -> str | None:
    """Why ALFRED cannot do `req` (None: it can), by constants.json's VAL_ACTION_OBJECTS and
    VAL_RECEPTACLE_OBJECTS; `sliced`: the object was sliced before (a put then moves a slice)."""
    obj = req.object
    if req.kind in AFFORDANCES:
        allowed = constants["VAL_ACTION_OBJECTS"][AFFORDANCES[req.kind]]
        if obj is not None and obj not in allowed:
            return f"{obj} is not {AFFORDANCES[req.kind]} (constants.json VAL_ACTION_OBJECTS)"
    if req.kind in ("PickupObject", "PutObject") and obj in STATIC_CLASSES:
        return f"{obj} cannot be picked up (sl3.alfred.constants.STATIC_CLASSES)"
    if req.kind == "PutObject":
        accepts = constants["VAL_RECEPTACLE_OBJECTS"].get(req.receptacle)
        if accepts is None:
            return f"{req.receptacle} is not a receptacle (constants.json VAL_RECEPTACLE_OBJECTS)"
        pieces = {obj, SLICE_PIECES[obj][0] if sliced and obj in SLICE_PIECES else obj}
        if obj is not None and not pieces & set(accepts):
            return f"{req.receptacle} does not take {' or '.join(sorted(pieces))} (constants.json VAL_RECEPTACLE_OBJECTS)"
    return None


def load_goals(entries: Sequence[Mapping[str, Any]] | None = None, constants: Mapping[str, Any] | None = None,
               where: str = GOALS_FILE) -> tuple[OodGoal, ...]:
    """The OOD goal set, checked: DataError naming the entry and the rule it breaks. Without `entries`, the
    built-in set (`sl3.evaluate.ood_goals`). With `constants` (ALFRED's constants.json), also that every required
    skill is one ALFRED can do and every impossible goal's forbidden skill one it cannot."""
    if entries is None:
        from sl3.evaluate.ood_goals import OOD_GOAL_ENTRIES

        entries = OOD_GOAL_ENTRIES
    goals: list[OodGoal] = []
    seen: dict[str, int] = {}
    for i, e in enumerate(entries):
        name = f" ({e.get('goal')!r})" if isinstance(e, Mapping) else ""
        try:
            goal = _goal(e, constants)
            key = normalise_goal(goal.goal)
            if key in seen:
                raise ValueError(f"the same goal as entry {seen[key]} (after normalising case and punctuation)")
        except ValueError as exc:
            raise DataError(f"{where}: OOD goal {i}{name}: {exc}; fix the entry") from None
        seen[key] = i
        goals.append(goal)
    return tuple(goals)


def _goal(e: Any, constants: Mapping[str, Any] | None) -> OodGoal:
    """One entry of the set as an OodGoal; ValueError naming the rule it breaks."""
    if not isinstance(e, Mapping):
        raise ValueError("is not a mapping with keys goal, category, requires (or why, forbidden)")
    unknown = set(e) - {"goal", "category", "requires", "why", "forbidden"}
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)}")
    goal, category = e.get("goal"), e.get("category")
    if not isinstance(goal, str) or not goal.strip():
        raise ValueError("'goal' must be a non-empty text")
    if category not in CATEGORIES:
        raise ValueError(f"category {category!r} is not one of {', '.join(CATEGORIES)}")
    forbidden = None if e.get("forbidden") is None else parse_requirement(e["forbidden"])
    if category == "impossible":
        if e.get("requires") is not None:
            raise ValueError("an impossible goal has no 'requires' (no plan is correct)")
        if not isinstance(e.get("why"), str) or not e["why"].strip():
            raise ValueError("an impossible goal says 'why' it is impossible")
        requires = None
    else:
        if e.get("why") is not None or forbidden is not None:
            raise ValueError("'why' and 'forbidden' belong to impossible goals")
        requires = _items(e.get("requires"))
        lo, hi = CATEGORY_LENGTHS.get(category, (1, None))
        n = len(flat(requires))
        if n < lo or (hi is not None and n > hi):
            raise ValueError(f"a {category} goal requires {lo} to {hi or 'any number of'} skills, not {n}")
    if constants is not None:
        _check_possible(requires, forbidden, constants)
    return OodGoal(goal, category, requires, e.get("why"), forbidden)


def _items(raw: Any) -> tuple[Item, ...]:
    if not isinstance(raw, (list, tuple)) or not raw:
        raise ValueError("'requires' must be a non-empty list of requirements (a nested list: any order)")
    items: list[Item] = []
    for x in raw:
        if isinstance(x, (list, tuple)):
            if len(x) < 2:
                raise ValueError(f"the group {list(x)} needs at least two requirements (one is a plain item)")
            items.append(tuple(parse_requirement(r) for r in x))
        else:
            items.append(parse_requirement(x))
    return tuple(items)


def _check_possible(requires: tuple[Item, ...] | None, forbidden: Requirement | None,
                    constants: Mapping[str, Any]) -> None:
    sliced: set[str | None] = set()
    for r in flat(requires or ()):
        why = impossibility(r, constants, sliced=r.object in sliced)
        if why:
            raise ValueError(f"requirement {r} is not possible in ALFRED: {why}")
        if r.kind == "SliceObject":
            sliced.add(r.object)
    if forbidden is not None and impossibility(forbidden, constants) is None:
        raise ValueError(f"the forbidden skill {forbidden} is possible in ALFRED (name one it cannot do)")


OOD_GOALS: tuple[OodGoal, ...] = load_goals()
HELDOUT_GOALS_FILE = "sl3/evaluate/ood_goals_heldout.py"


def heldout_goals(constants: Mapping[str, Any] | None = None) -> tuple[OodGoal, ...]:
    """The second, held-out set (`sl3.evaluate.ood_goals_heldout`), checked as `load_goals` checks the first."""
    from sl3.evaluate.ood_goals_heldout import OOD_HELDOUT_ENTRIES

    return load_goals(OOD_HELDOUT_ENTRIES, constants, where=HELDOUT_GOALS_FILE)


# the goal texts by category, and each goal's requirements (None: impossible): views of OOD_GOALS
OOD_PROMPTS: dict[str, list[str]] = {c: [g.goal for g in OOD_GOALS if g.category == c] for c in CATEGORIES}
OOD_REQUIREMENTS: dict[str, tuple[Item, ...] | None] = {g.goal: g.requires for g in OOD_GOALS}


# --------------------------------------------------------------------------------------------- judging a plan
_PUT_RE = re.compile(r"\b(?:put|place|set|insert|drop|leave)\b")
_OUT_RE = re.compile(r"\b(?:take|remove|pick|grab|get|out)\b")
_ON_RE = re.compile(r"\b(?:turn|switch)\s+(?:\w+\s+){0,3}on\b|\b(?:turn|switch)\s+on\b")
# what ends an appliance's cycle after the put: taking the object out again (every appliance), or switching the
# appliance on with the object inside (ALFRED's env heats what is in a microwave switched on and cleans what is in a
# sink basin whose faucet runs; a fridge needs no switch, so for it only the take-out tells a cycle from a put)
_CYCLE_ENDS: dict[str, tuple[re.Pattern[str], ...]] = {"HeatObject": (_OUT_RE, _ON_RE), "CoolObject": (_OUT_RE,),
                                                      "CleanObject": (_OUT_RE, _ON_RE)}


def read_step(step: str) -> Skill | None:
    """The skill a plan step does: `parse_skill`'s reading, and the appliance cycle when the step names the
    appliance first or ends it with a switch. ALFRED's annotators write a cooling step as "open the fridge, put
    the apple inside, close it, open it and take the apple out", which `parse_skill` reads as a put into the fridge
    (its object is the first class named): of valid_seen's human CoolObject steps it reads 64% as cooling, 92% with
    the cycle (HeatObject 82% and 94%; the other kinds unchanged). A put into the fridge, microwave or sink followed
    by a take-out (or, microwave and sink, by switching it on) is that appliance's state change, on the first other
    object named."""
    sk = parse_skill(step)
    if sk is None or sk.kind not in ("PutObject", "PickupObject", "ToggleObject"):
        return sk
    low, named = step.lower(), _named(step)
    put = _PUT_RE.search(low)
    if put is None:
        return sk
    for kind, appliance in APPLIANCES.items():
        others = [c for c in named if not same_object(c, appliance)]
        if _names(named, appliance) and others and any(end.search(low, put.end()) for end in _CYCLE_ENDS[kind]):
            return Skill(kind, others[0])
    return sk


def _named(step: str) -> list[str]:
    """The classes a step names, a slice named by its whole object ("the tomato slice" -> Tomato)."""
    return [_WHOLE.get(c, c) for c in mentioned_objects(step)]


def _names(named: Sequence[str], cls: str) -> bool:
    return any(same_object(cls, c) for c in named)


def _wrong_appliance(kind: str, named: Sequence[str]) -> bool:
    """Whether a step names another state change's appliance and not this one's."""
    own = APPLIANCES.get(kind)
    if own is None:
        return False
    return not _names(named, own) and any(_names(named, a) for a in APPLIANCES.values() if a != own)


def meets(step: str, req: Requirement) -> bool:
    """Whether one plan step does the required skill: parsed as that subgoal type, naming the object (any, for
    None) and the receptacle among the classes it names, and no other state change's appliance instead of its
    own."""
    sk = read_step(step)
    if sk is None or sk.kind != req.kind:
        return False
    named = _named(step)
    if req.object is not None and not _names(named, req.object):
        return False
    if req.receptacle is not None and not _names(named, req.receptacle):
        return False
    return not _wrong_appliance(req.kind, named)


def orderings(requires: Sequence[Item]) -> list[tuple[Requirement, ...]]:
    """Every order of the requirements the goal allows (each group in each of its orders)."""
    per_item = [[(x,)] if isinstance(x, Requirement) else list(itertools.permutations(x)) for x in requires]
    return [tuple(r for part in combo for r in part) for combo in itertools.product(*per_item)]


def _in_order(plan: Sequence[str], seq: Sequence[Requirement]) -> bool:
    # greedy leftmost matching decides whether an ordered subsequence exists (each step is tested on its own)
    i = 0
    for step in plan:
        if i < len(seq) and meets(step, seq[i]):
            i += 1
    return i == len(seq)


def correct(plan: Sequence[str], requires: Sequence[Item]) -> bool:
    """Whether the plan's steps do the required skills in a required order: an ordered subsequence, each
    requirement met by a later step than the one before; a group in any of its orders."""
    return any(_in_order(plan, seq) for seq in orderings(requires))


def failure(plan: Sequence[str], requires: Sequence[Item]) -> str | None:
    """Why a plan is not correct (None: it is), one of FAILURES:
    degenerate (no step, or runaway decoding); wrong order (a distinct step does each required skill, but not in
    a required order); otherwise, for the first required skill no step does (among the steps the others did not
    use): wrong receptacle (a put of the
    object elsewhere; for a state change, the object put into another state change's appliance), wrong skill
    (the object gets a state change the goal does not ask), wrong object (the skill done on another object),
    missing skill (no step of that kind); unparsed step (the skills in order, but a step that names no known
    skill)."""
    if not plan or any(degenerate(s) for s in plan):
        return "degenerate"
    if correct(plan, requires):
        return None if well_formed(plan)[0] else "unparsed step"
    reqs = flat(requires)
    free = list(range(len(plan)))
    unmet = []
    for r in reqs:
        hit = next((i for i in free if meets(plan[i], r)), None)
        if hit is None:
            unmet.append(r)
        else:
            free.remove(hit)
    if not unmet:
        return "wrong order"
    # the first unmet skill, judged on the steps no met skill used (a second put of a pair is missing, not
    # misplaced, when the one put there is)
    r, o = unmet[0], unmet[0].object
    steps = [(sk, _named(plan[i])) for i in free if (sk := read_step(plan[i])) is not None]
    if r.kind == "PutObject":
        if any(sk.kind == "PutObject" and (o is None or _names(nm, o)) for sk, nm in steps):
            return "wrong receptacle"
    elif r.kind in STATE_CHANGES and o is not None:
        asked = {(q.kind, q.object) for q in reqs}
        if any(sk.kind in STATE_CHANGES and (sk.kind, o) not in asked and _names(nm, o) for sk, nm in steps):
            return "wrong skill"
        # where the goal itself sends the object is no wrong place
        places = {q.receptacle for q in reqs if q.kind == "PutObject" and q.object == o}
        places |= {APPLIANCES[q.kind] for q in reqs if q.kind in APPLIANCES and q.object == o}
        if r.kind in APPLIANCES and any(sk.kind == "PutObject" and _names(nm, o) and _put_place(nm, o) in
                                        set(APPLIANCES.values()) - places for sk, nm in steps):
            return "wrong receptacle"
    if any(sk.kind == r.kind for sk, _ in steps):
        return "wrong object"
    return "missing skill"


def _put_place(named: Sequence[str], obj: str) -> str | None:
    """Where a put step puts `obj`: the first other class named after it ("put the apple in the fridge"), else the
    last one before it ("open the fridge and put the apple inside")."""
    at = next((i for i, c in enumerate(named) if same_object(c, obj)), None)
    if at is None:
        return None
    after = [c for c in named[at + 1 :] if not same_object(c, obj)]
    before = [c for c in named[:at] if not same_object(c, obj)]
    return after[0] if after else before[-1] if before else None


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


def well_formed(plan: Sequence[str]) -> tuple[bool, list[str | None]]:
    """(every step parses to a known skill and none is degenerate, the skill shown for each step:
    "Kind(Object)", "degenerate: Kind(Object)", or None when it names no known skill)."""
    skills = [read_step(s) for s in plan]
    runaway = [degenerate(s) for s in plan]
    shown = [None if k is None else ("degenerate: " if bad else "") + f"{k.kind}({k.object_class})"
             for k, bad in zip(skills, runaway)]
    ok = bool(plan) and all(k is not None and not bad for k, bad in zip(skills, runaway))
    return ok, shown


# ------------------------------------------------------------------------------------------------ the report
def show_requires(requires: Sequence[Item]) -> list[str]:
    """Requirements as text, a group in braces ({A, B}: in any order)."""
    return [str(x) if isinstance(x, Requirement) else "{" + ", ".join(map(str, x)) + "}" for x in requires]


def judge(goal: OodGoal, plan: list[str]) -> dict[str, Any]:
    """One goal's row: its plan, the skill read from each step, well formed, and (checkable goals) correct and
    the failure kind; (impossible goals with a forbidden skill) whether the plan attempts it."""
    ok, skills = well_formed(plan)
    row: dict[str, Any] = {"category": goal.category, "goal": goal.goal, "plan": plan, "skills": skills,
                           "well_formed": ok, "ood": goal.ood}
    if goal.requires is None:
        row.update(requires=None, correct=None, failure=None, why=goal.why,
                   forbidden=None if goal.forbidden is None else str(goal.forbidden),
                   attempted=None if goal.forbidden is None else any(meets(s, goal.forbidden) for s in plan))
    else:
        why = failure(plan, goal.requires)
        row.update(requires=show_requires(goal.requires), correct=why is None, failure=why)
    return row


def _figures(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    wf, right = Rate(), Rate()
    fails: Counter[str] = Counter()
    for r in rows:
        wf.add(r["well_formed"])
        if r["correct"] is not None:
            right.add(r["correct"])
            if r["failure"]:
                fails[r["failure"]] += 1
    return {"goals": len(rows), "well_formed": wf.to_json(), "correct": right.to_json() if right.episodes else None,
            "failures": {k: fails[k] for k in FAILURES if fails[k]}}


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per category and overall (the OOD goals: checkable, the seen-task control apart): goals, well formed and
    correct as rates with n and 95% Wilson intervals, and failure counts; impossible goals: how many plans
    attempt the forbidden skill."""
    by_category: dict[str, Any] = {}
    for c in CATEGORIES:
        rs = [r for r in rows if r["category"] == c]
        if not rs:
            continue
        by_category[c] = _figures(rs)
        tried = [r["attempted"] for r in rs if r.get("attempted") is not None]
        if tried:
            by_category[c]["attempted_forbidden"] = {"plans": sum(tried), "of": len(tried)}
    ood = [r for r in rows if r["ood"]]
    return {"overall": _figures(ood), "by_category": by_category}


def ood_report(controller: Any, goals: Sequence[OodGoal] = OOD_GOALS, beam_size: int = 1) -> dict[str, Any]:
    """pi_C's plan for every goal of the set (`controller.plans`, greedy unless beam_size > 1; a policy's `plans`
    composes them clause by clause where it does), judged."""
    ordered = sorted(goals, key=lambda g: CATEGORIES.index(g.category))
    # one batch: greedy decoding costs a decoder pass per token of the longest plan, whatever the batch size
    plans = controller.plans([g.goal for g in ordered], beam_size=beam_size)
    rows = [judge(g, p) for g, p in zip(ordered, plans, strict=True)]
    ood = [r for r in rows if r["ood"]]
    return {"goals": len(rows), "prompts": len(rows), "well_formed": sum(r["well_formed"] for r in rows),
            "checked": len(ood), "correct": sum(bool(r["correct"]) for r in ood), **summarise(rows), "plans": rows}


def _rate(r: dict[str, Any] | None) -> str:
    if r is None:
        return "-"
    k = round(r["rate"] * r["n"])
    lo, hi = r["ci95"]
    return f"{k}/{r['n']} {100 * r['rate']:.0f}% [{100 * lo:.0f}-{100 * hi:.0f}]"


def render_ood(r: dict[str, Any]) -> str:
    """The built-in set's table and plans, then the held-out set's where the result has it."""
    lines = _render_set(r)
    if "held_out" in r:
        lines += ["", f"--- the held-out set ({HELDOUT_GOALS_FILE}, written blind to the clause rules)", "",
                  *_render_set(r["held_out"])]
    return "\n".join(lines)


def _render_set(r: dict[str, Any]) -> list[str]:
    head = ["category", "goals", "well formed", "correct [95% CI]", "failures"]
    table = []
    for c, f in r["by_category"].items():
        fails = ", ".join(f"{k} {v}" for k, v in f["failures"].items())
        if "attempted_forbidden" in f:
            a = f["attempted_forbidden"]
            fails = f"{a['plans']} of {a['of']} plans attempt the impossible skill"
        table.append([c, str(f["goals"]), _rate(f["well_formed"]), _rate(f["correct"]), fails])
    o = r["overall"]
    table.append(["OOD overall", str(o["goals"]), _rate(o["well_formed"]), _rate(o["correct"]),
                  ", ".join(f"{k} {v}" for k, v in o["failures"].items())])
    widths = [max(len(row[i]) for row in [head, *table]) for i in range(len(head))]
    fmt = lambda row: "  ".join(x.ljust(w) for x, w in zip(row, widths)).rstrip()  # noqa: E731
    name = r.get("set", "built-in")
    lines = [f"{name} set: {r['correct']} of {r['checked']} OOD plans correct (the skills the goal requires, in order; "
             f"impossible goals and the seen-task control apart); {r['well_formed']} of {r['goals']} plans well formed",
             "", fmt(head), *(fmt(row) for row in table),
             "failures, for the first required skill no step does: missing skill (none of its kind), wrong skill (the "
             "object got a state change not asked), wrong object, wrong receptacle (put elsewhere, or into another "
             "appliance); wrong order (each skill done, not in order); degenerate (runaway text); unparsed step", ""]
    for row in r["plans"]:
        verdict = "ok" if row["well_formed"] else "NOT well formed"
        if row["correct"] is not None:
            verdict += ", correct" if row["correct"] else f", NOT correct: {row['failure']} (needs {' then '.join(row['requires'])})"
        elif row.get("attempted"):
            verdict += f", attempts {row['forbidden']} ({row['why']})"
        lines.append(f"[{row['category']}] {row['goal']}  ->  {verdict}")
        for step, sk in zip(row["plan"], row["skills"]):
            lines.append(f"    - {step}    [{sk or 'unparsed'}]")
    return lines
