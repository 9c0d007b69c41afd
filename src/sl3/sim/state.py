"""The objects of a symbolic ALFRED episode and what objects of each class can do.

As in Minigrid's world_object.py, behaviour lives with the object, not in the action rules: an `Obj`
carries its class's `ObjectKind` (openable, toggleable, sliceable, which classes it accepts, ...), built
once per class from the tables of `sl3.alfred.constants` and the data directory's VAL_RECEPTACLE_OBJECTS,
and the rules (`sl3.sim.rules`) ask the object, never compare class names.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from sl3.alfred.constants import (
    CONTENTS_CHANGES,
    DIRTYABLE,
    HIDING_CLASSES,
    KNIFE_CLASSES,
    KNIFE_RECEPTACLES,
    OPEN_AT_START,
    OPENABLE_CLASSES,
    SLICE_PIECES,
    TOGGLEABLE_CLASSES,
    ContentsChange,
)


@dataclass(frozen=True)
class ObjectKind:
    """What objects of one class can do (AI2-THOR's object properties, as far as ALFRED's tasks use them).

    `accepts` is ALFRED's VAL_RECEPTACLE_OBJECTS entry (what a scene places in it); `takes` what a
    PutObject may leave in it: the same, plus knives where AI2-THOR lets a knife rest (KNIFE_RECEPTACLES).
    """

    cls: str
    receptacle: bool
    accepts: frozenset[str]
    takes: frozenset[str]
    openable: bool
    hides_contents: bool  # a closed one hides what is inside
    toggleable: bool
    open_at_start: bool
    dirtyable: bool  # starts dirty in a scene with dirty_and_empty
    cuts: bool  # slices what SliceObject names while in hand
    pieces: tuple[str, int] | None  # SliceObject's pieces (class, count); None = not sliceable
    switches: tuple[ContentsChange, ...]  # state changes an action on this object fires
    changes_inside: tuple[ContentsChange, ...]  # state changes of what is inside this object

    @classmethod
    def of(cls, name: str, val_receptacle_objects: Mapping[str, frozenset[str]]) -> ObjectKind:
        accepts = val_receptacle_objects.get(name, frozenset())
        openable = name in OPENABLE_CLASSES
        return cls(
            cls=name,
            receptacle=name in val_receptacle_objects,
            accepts=accepts,
            takes=(accepts | KNIFE_CLASSES) if name in KNIFE_RECEPTACLES else accepts,
            openable=openable,
            hides_contents=openable and name in HIDING_CLASSES,
            toggleable=name in TOGGLEABLE_CLASSES,
            open_at_start=name in OPEN_AT_START,
            dirtyable=name in DIRTYABLE,
            cuts=name in KNIFE_CLASSES,
            pieces=SLICE_PIECES.get(name),
            switches=tuple(ch for ch in CONTENTS_CHANGES if ch.switch == name),
            changes_inside=tuple(ch for ch in CONTENTS_CHANGES if ch.container == name),
        )


class ObjectKinds:
    """ObjectKind per class name, built on first use from VAL_RECEPTACLE_OBJECTS (constants.json).
    Use `ObjectKinds.of(table)`, which shares one instance between the worlds of the same table."""

    def __init__(self, val_receptacle_objects: Mapping[str, Iterable[str]]) -> None:
        self.accepts: dict[str, frozenset[str]] = {k: frozenset(v) for k, v in val_receptacle_objects.items()}
        self._kinds: dict[str, ObjectKind] = {}

    def __getitem__(self, cls: str) -> ObjectKind:
        kind = self._kinds.get(cls)
        if kind is None:
            kind = self._kinds[cls] = ObjectKind.of(cls, self.accepts)
        return kind

    @staticmethod
    def of(val_receptacle_objects: Mapping[str, Iterable[str]]) -> ObjectKinds:
        # one World per episode: sharing the kinds saves rebuilding them for every reset
        return _shared_kinds(tuple((k, tuple(v)) for k, v in val_receptacle_objects.items()))


@lru_cache(maxsize=8)
def _shared_kinds(table: tuple[tuple[str, tuple[str, ...]], ...]) -> ObjectKinds:
    return ObjectKinds(dict(table))


@dataclass
class Obj:
    """One object of the episode. `points` (static objects) are fixed visibility points; a pickupable's
    single point is its current position."""

    idx: int
    object_id: str
    cls: str
    static: bool
    pos: np.ndarray  # (3,) origin (x, y, z)
    points: np.ndarray  # (M, 3)
    kind: ObjectKind
    # copied from the kind at construction: the observation reads them for every listed object
    receptacle: bool = field(init=False)
    openable: bool = field(init=False)
    toggleable: bool = field(init=False)
    sliceable: bool = field(init=False)
    is_open: bool = False
    is_on: bool = False
    is_sliced: bool = False
    is_dirty: bool = False
    removed: bool = False  # a sliced original no longer exists in the world
    hot: bool = False
    cold: bool = False
    clean: bool = False
    parent: int | None = None
    contents: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.receptacle = self.kind.receptacle
        self.openable = self.kind.openable
        self.toggleable = self.kind.toggleable
        self.sliceable = self.kind.pieces is not None

    @property
    def shut(self) -> bool:
        """A closed container whose door hides what is inside (AI2-THOR reports its contents invisible)."""
        return self.kind.hides_contents and not self.is_open

    def takes(self, cls: str) -> bool:
        """Whether a PutObject may leave an object of class `cls` in this receptacle."""
        return cls in self.kind.takes
