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
    ("HeatObject", ("heat", "warm", "cook", "microwave")),
    ("CoolObject", ("cool", "chill", "refrigerate", "freeze", "cold")),
    ("CleanObject", ("clean", "wash", "rinse", "scrub")),
    ("ToggleObject", ("turn on", "switch on", "toggle", "power on")),
    ("PickupObject", ("pick", "take", "grab", "get", "lift", "remove", "hold", "carry")),
    ("PutObject", ("put", "place", "set", "drop", "leave", "move", "insert", "stack")),
)
_ADJECTIVE_RE = re.compile(r"\b(the|a|an|your|that)\s+\w+ed\b")
_TOGGLE_RE = re.compile(r"\b(turn|switch)\s+(?:\w+\s+){0,3}on\b")
NAV_RE = re.compile(r"^(go to|find) the (.+?)\.?$", re.IGNORECASE)
SKILL_TYPES = ("GotoLocation",) + tuple(v for v, _ in _VERBS)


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
             "tub": "BathtubBasin", "couch": "Sofa", "nightstand": "SideTable"}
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
    verbs = _TOGGLE_RE.sub("turn on", verbs)
    hits: list[tuple[int, int, str]] = []
    for rank, (kind, stems) in enumerate(_VERBS):
        for stem in stems:
            m = re.search(rf"\b{re.escape(stem)}", verbs)
            if m:
                # state changes outrank pick/put; among those, the earliest verb wins
                hits.append((0 if rank < 5 else 1, m.start(), kind))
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
