"""Reading a plan step as a skill: which subgoal type it asks for and on which object class.

The controller writes free text. To score plans at the level of skills, and to say whether a plan for an
out-of-distribution goal is well formed (paper Appendix A), each step is parsed into (subgoal type,
object class): navigation steps exactly ("Go to the X" / "Find the X"), manipulation steps by their verb
and the object words they mention. A step that names no known verb or no known object does not parse.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

from sl3.alfred.language import OBJECT_CLASSES, class_from_arg, class_words

# verb stems -> high_pddl subgoal type; checked in this order (heat before put: "put the mug in the
# microwave and heat it" is a heat step as ALFRED's annotators write them)
_VERBS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("SliceObject", ("slice", "cut", "chop")),
    ("HeatObject", ("heat", "warm", "cook")),
    ("CoolObject", ("cool", "chill", "refrigerate", "freeze")),
    ("CleanObject", ("clean", "wash", "rinse", "scrub")),
    ("ToggleObject", ("turn on", "switch on", "toggle", "power on")),
    ("PickupObject", ("pick", "take", "grab", "get", "lift", "remove", "hold", "carry")),
    ("PutObject", ("put", "place", "set", "drop", "leave", "move", "insert", "stack")),
)
_ADJECTIVE_RE = re.compile(r"\b(the|a|an|your|that|this)\s+(\w+ed|clean|cold|warm|hot|wet)\b")
# "a slice of apple", "the tomato slice", "slices of bread": the noun, not the verb
_SLICE_NOUN_RE = re.compile(r"\b(?:(?:a|an|the|one|two|that|this|tomato|potato|apple|bread|lettuce)\s+)slices?\b|\bslices?\s+of\b")
# "microwave the mug" (the verb) against "put the mug in the microwave" (the place)
_MICROWAVE_VERB_RE = re.compile(r"(?:^|\b(?:and|then|to)\s+)microwave\b")
_TOGGLE_RE = re.compile(r"\b(turn|switch)\s+(?:\w+\s+){0,3}on\b")
NAV_RE = re.compile(r"^(go to|find) the (.+?)\.?$", re.IGNORECASE)
SKILL_TYPES = ("GotoLocation",) + tuple(v for v, _ in _VERBS)
# classes ALFRED's annotators name by one word ("lamp", "knife", "towel", "pan"): a step naming one of a
# group means any of them, so skill-level comparison treats each group as one object
OBJECT_GROUPS: tuple[frozenset[str], ...] = (
    frozenset({"DeskLamp", "FloorLamp"}), frozenset({"Knife", "ButterKnife"}), frozenset({"Towel", "HandTowel"}),
    frozenset({"Pot", "Pan"}), frozenset({"Sink", "SinkBasin"}), frozenset({"Bathtub", "BathtubBasin"}),
    frozenset({"SoapBar", "SoapBottle"}), frozenset({"Spoon", "Ladle"}), frozenset({"Cup", "Mug"}),
    frozenset({"SprayBottle", "GlassBottle", "WineBottle", "SoapBottle", "Vase"}),
)


@dataclass(frozen=True)
class Skill:
    kind: str  # a high_pddl action name
    object_class: str | None


@lru_cache(maxsize=1)
def _object_patterns() -> list[tuple[re.Pattern[str], str]]:
    names: dict[str, str] = {}
    for c in OBJECT_CLASSES:
        names[class_words(c)] = c
        names[c.lower()] = c  # "diningtable"
    extra = {"lamp": "DeskLamp", "table": "DiningTable", "counter": "CounterTop", "sink": "SinkBasin",
             "stove": "StoveBurner", "tv": "Television", "phone": "CellPhone", "trash": "GarbageCan",
             "bin": "GarbageCan", "keys": "KeyChain", "remote": "RemoteControl", "refrigerator": "Fridge",
             "tub": "BathtubBasin", "couch": "Sofa", "nightstand": "SideTable", "rag": "Cloth",
             "washcloth": "Cloth", "sponge": "DishSponge", "soap": "SoapBottle", "clock": "AlarmClock",
             "glass": "Cup", "figurine": "Statue", "bottle": "SprayBottle", "bar soap": "SoapBar",
             "textbook": "Book", "smartphone": "CellPhone", "sculpture": "Statue", "cd": "CD", "disc": "CD",
             "laptop computer": "Laptop", "computer": "Laptop", "pepper": "PepperShaker",
             "salt": "SaltShaker", "bat": "BaseballBat", "racket": "TennisRacket"}
    for w, c in extra.items():
        names.setdefault(w, c)
    # longest names first so "butter knife" wins over "knife"
    return [(re.compile(rf"\b{re.escape(w)}s?\b"), c) for w, c in sorted(names.items(), key=lambda x: -len(x[0]))]


def mentioned_objects(text: str) -> list[str]:
    """Object classes a text mentions, in order of appearance."""
    t = text.lower()
    found: list[tuple[int, str]] = []
    taken: list[tuple[int, int]] = []
    for pat, cls in _object_patterns():
        for m in pat.finditer(t):
            if any(m.start() < e and s < m.end() for s, e in taken):
                continue
            taken.append((m.start(), m.end()))
            found.append((m.start(), cls))
    return [c for _, c in sorted(found)]


def parse_skill(text: str) -> Skill | None:
    """The skill a plan step asks for, or None when it names no known verb or object."""
    t = " ".join(text.strip().split())
    m = NAV_RE.match(t)
    if m:
        words = m.group(2).lower()
        objs = mentioned_objects(words)
        cls = objs[0] if objs else class_from_arg(words.replace(" ", ""))
        return Skill("GotoLocation", cls if cls in OBJECT_CLASSES else None) if objs or cls in OBJECT_CLASSES else None
    low = t.lower()
    objs = mentioned_objects(low)
    if not objs:
        return None
    # "the heated apple": a participle after an article describes the object, it is not the step's verb
    verbs = _ADJECTIVE_RE.sub(r"\1", low)
    verbs = _SLICE_NOUN_RE.sub(" piece", verbs)
    verbs = _TOGGLE_RE.sub("turn on", verbs)
    verbs = _MICROWAVE_VERB_RE.sub(" heat", verbs)
    hits: list[tuple[int, int, str]] = []
    for rank, (kind, stems) in enumerate(_VERBS):
        for stem in stems:
            m = re.search(rf"\b{re.escape(stem)}", verbs)
            if m:
                # state changes outrank pick/put, and turning on (the faucet, to clean) is outranked by the
                # other state changes; within a tier the earliest verb wins
                hits.append((0 if rank < 4 else 1 if rank == 4 else 2, m.start(), kind))
    # "put the apple in the fridge, wait, then take it out": appliance cycles ALFRED's annotators describe
    # without the state verb
    for kind, appliance in (("CoolObject", "fridge"), ("HeatObject", "microwave"), ("CleanObject", "sink")):
        if appliance in verbs and re.search(r"\b(take|remove|out|wait|water|faucet|then)\b", verbs) and \
                objs[0] not in ("Fridge", "Microwave", "SinkBasin"):
            hits.append((0, 10_000, kind))
    if not hits:
        return None
    return Skill(min(hits)[2], objs[0])


def subgoal_skill(action: str, args: tuple[str, ...]) -> Skill:
    """The gold skill of a high_pddl entry."""
    return Skill(action, class_from_arg(args[0]) if args else None)


def same_object(a: str | None, b: str | None) -> bool:
    """Whether two classes are the same object at skill level (OBJECT_GROUPS: "lamp" is either lamp)."""
    return a == b or any(a in g and b in g for g in OBJECT_GROUPS)


def object_alternatives(cls: str) -> tuple[str, ...]:
    """`cls` and the classes a step naming it may mean (its OBJECT_GROUPS group), `cls` first."""
    group = next((g for g in OBJECT_GROUPS if cls in g), frozenset())
    return (cls, *sorted(group - {cls}))


def step_matches(text: str, action: str, args: tuple[str, ...]) -> bool:
    """Whether a plan step asks for the gold high_pddl subgoal (action, args) at skill level: the same
    subgoal type, and the subgoal's object among the objects the step names (up to OBJECT_GROUPS).
    Free text names the receptacle first at times ("open the drawer and put the CD inside"), so the
    object is looked for among all the classes named, not only the first."""
    sk = parse_skill(text)
    if sk is None or sk.kind != action:
        return False
    gold = class_from_arg(args[0]) if args else None
    if gold is None:
        return True
    named = [sk.object_class] if action == "GotoLocation" else mentioned_objects(text)
    return any(same_object(gold, c) for c in named)
