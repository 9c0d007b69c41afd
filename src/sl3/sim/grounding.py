"""Which actions an agent can point at from what it sees: a filter over ActionSpecs built from one
observation's tensors alone (sl3.sim.observation), never from the world's hidden state.

ALFRED's agents act on an object by pointing at its pixels (the paper's executor predicts an interaction
mask over the frame, §4), so an interaction on something out of view cannot even be expressed. sl3's
executor writes the object's class instead; this filter gives it the same limit at decoding time: an
interaction is offered only when its object is in view with the property the action needs, and a put
only for the held object and a receptacle in view. Navigation actions and STOP are always offered.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sl3.alfred.constants import NAVIGATION_ACTIONS, OBJECT_CLASSES
from sl3.interface.actions import ActionSpec
from sl3.sim.observation import CONTENTS_COLUMN, FAR_COLUMNS, FLAG_NAMES, NUM_CLASSES, OBJECT_FEATURES

_FLAG = {n: NUM_CLASSES + 5 + i for i, n in enumerate(FLAG_NAMES)}  # column of each flag in an object row
_FAR = OBJECT_FEATURES - len(FAR_COLUMNS)  # the far flag: listed beyond reach, not to be acted on
# the property an action needs of its object, and the state it must not be in already
_NEEDS: dict[str, tuple[str, str | None, bool]] = {
    "PickupObject": ("pickupable", None, False),
    "OpenObject": ("openable", "open", False),
    "CloseObject": ("openable", "open", True),
    "ToggleObjectOn": ("toggleable", "on", False),
    "ToggleObjectOff": ("toggleable", "on", True),
    "SliceObject": ("pickupable", "sliced", False),
}


def grounding(obs: Mapping[str, Any]) -> "Grounding":
    """The filter of one observation {"obs_feats" (K, F), "obs_mask" (K,), "state_feats" (S,)}; it is asked
    about STOP as None, which it always offers."""
    return Grounding(obs)


def _rows_in_reach(obs: Mapping[str, Any]) -> np.ndarray:
    """The observation's listed object rows (M, F) within reach: far rows (beyond reach, or remembered) cannot
    be acted on."""
    feats = np.asarray(obs["obs_feats"])[np.asarray(obs["obs_mask"], dtype=bool)]
    return feats[feats[:, _FAR] < 0.5]


class Grounding:
    """One observation's filter: ``g(spec)`` says whether the agent can take the action from here (STOP as
    None: always); ``g.mask(specs)`` answers for a whole action vocabulary at once, equal to
    ``[g(s) for s in specs]`` (the decoder asks about every spec at every step, and one Python call per spec
    was a fifth of an evaluation's time)."""

    def __init__(self, obs: Mapping[str, Any]) -> None:
        feats = _rows_in_reach(obs)
        state = np.asarray(obs["state_feats"])
        self.held = OBJECT_CLASSES[int(state[:NUM_CLASSES].argmax())] if state[NUM_CLASSES] > 0.5 else None
        # per action, the classes in view it can act on, as a (len(_NEEDS), C) table; receptacles in view (C,)
        self.can = np.zeros((len(_NEEDS), NUM_CLASSES), dtype=bool)
        self.receptacles = np.zeros(NUM_CLASSES, dtype=bool)
        cls = feats[:, :NUM_CLASSES].argmax(1) if len(feats) else np.zeros(0, dtype=int)
        self.receptacles[cls[feats[:, _FLAG["receptacle"]] > 0.5]] = True
        for a, (flag, state_flag, state_value) in enumerate(_NEEDS.values()):
            ok = feats[:, _FLAG[flag]] > 0.5
            if state_flag is not None:
                ok &= (feats[:, _FLAG[state_flag]] > 0.5) == state_value
            self.can[a, cls[ok]] = True
        if self.held is not None:
            self.can[_ACTION_ROW["PickupObject"]] = False  # one hand

    def __call__(self, spec: ActionSpec | None) -> bool:
        if spec is None:
            return True
        a = spec.action
        if a in NAVIGATION_ACTIONS:
            return True
        if a == "PutObject":
            rec = _CLASS_INDEX.get(spec.receptacle_class)  # type: ignore[arg-type]
            return spec.object_class == self.held and rec is not None and bool(self.receptacles[rec])
        row, obj = _ACTION_ROW.get(a), _CLASS_INDEX.get(spec.object_class)  # type: ignore[arg-type]
        return row is not None and obj is not None and bool(self.can[row, obj])

    def mask(self, specs: Sequence[ActionSpec]) -> np.ndarray:
        """(len(specs),) bool: whether each spec is allowed here."""
        t = _spec_table(specs)
        held = _NO_CLASS if self.held is None else _CLASS_INDEX[self.held]
        obj, rec, row = t.obj.clip(min=0), t.rec.clip(min=0), t.row.clip(min=0)
        put = t.put & (t.obj == held) & (t.rec >= 0) & self.receptacles[rec]
        acts = (t.row >= 0) & (t.obj >= 0) & self.can[row, obj]
        return t.nav | put | acts


_ACTION_ROW = {a: i for i, a in enumerate(_NEEDS)}
_CLASS_INDEX = {c: i for i, c in enumerate(OBJECT_CLASSES)}
_NO_CLASS, _UNKNOWN_CLASS = -1, -2  # a spec's class None, or a name OBJECT_CLASSES lacks (equal to nothing held)


@dataclass(frozen=True)
class _SpecTable:
    """A vocabulary's specs as arrays: navigation / put flags, the `_NEEDS` row of the action (-1: none),
    the object's and the receptacle's class index (`_NO_CLASS` for None, `_UNKNOWN_CLASS` for a name
    OBJECT_CLASSES lacks)."""

    nav: np.ndarray
    put: np.ndarray
    row: np.ndarray
    obj: np.ndarray
    rec: np.ndarray


_TABLES: dict[int, tuple[Sequence[ActionSpec], _SpecTable]] = {}


def _spec_table(specs: Sequence[ActionSpec]) -> _SpecTable:
    """The table of a vocabulary, built once per vocabulary object (the decoder passes the same list each step)."""
    hit = _TABLES.get(id(specs))
    if hit is not None and hit[0] is specs:
        return hit[1]

    def index(c: str | None) -> int:
        return _NO_CLASS if c is None else _CLASS_INDEX.get(c, _UNKNOWN_CLASS)

    table = _SpecTable(nav=np.array([s.action in NAVIGATION_ACTIONS for s in specs], dtype=bool),
                       put=np.array([s.action == "PutObject" for s in specs], dtype=bool),
                       row=np.array([_ACTION_ROW.get(s.action, -1) for s in specs], dtype=int),
                       obj=np.array([index(s.object_class) for s in specs], dtype=int),
                       rec=np.array([index(s.receptacle_class) for s in specs], dtype=int))
    if len(_TABLES) > 64:  # vocabularies of many models in one process: keep the cache bounded
        _TABLES.clear()
    _TABLES[id(specs)] = (specs, table)
    return table


def named_in_view(obs: Mapping[str, Any], classes: Sequence[str]) -> bool:
    """Whether the observation shows, within reach, an object of one of `classes`, or a closed container with
    something inside (which may hold it: "find the lettuce" ends facing the closed fridge); the observation's
    rows only, as the agent sees them."""
    feats = _rows_in_reach(obs)
    if not len(feats):
        return False
    wanted = [_CLASS_INDEX[c] for c in classes if c in _CLASS_INDEX]
    if wanted and np.isin(feats[:, :NUM_CLASSES].argmax(1), wanted).any():
        return True
    closed = (feats[:, _FLAG["openable"]] > 0.5) & (feats[:, _FLAG["open"]] < 0.5) & (feats[:, CONTENTS_COLUMN] > 0)
    return bool(closed.any())
