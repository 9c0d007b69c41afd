"""Actions as the symbolic world takes them: one normalised form for every way a caller names an action."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sl3.alfred.constants import ACTIONS
from sl3.alfred.records import LowAction
from sl3.interface.actions import ActionSpec
from sl3.errors import UsageError


@dataclass(frozen=True)
class Act:
    """A normalised action: name, object reference and receptacle reference (ids or class names)."""

    action: str
    object: str | None = None
    receptacle: str | None = None


def to_act(action: Any) -> Act:
    """Accept an Act, ActionSpec, LowAction, dict {"action", "object"/"object_id"/"objectId", "receptacle"...},
    an action name, or an index into ACTIONS (navigation only)."""
    if isinstance(action, Act):
        return action
    if isinstance(action, ActionSpec):
        return Act(action.action, action.object_class, action.receptacle_class)
    if isinstance(action, LowAction):
        return Act(action.action, action.object_id, action.receptacle_id)
    if isinstance(action, Mapping):
        name = action.get("action")
        if isinstance(name, (int, np.integer)):
            name = ACTIONS[int(name)]
        obj = (
            action.get("object")
            or action.get("object_id")
            or action.get("objectId")
            or action.get("object_class")
        )
        rec = (
            action.get("receptacle")
            or action.get("receptacle_id")
            or action.get("receptacleObjectId")
            or action.get("receptacle_class")
        )
        return Act(str(name), obj or None, rec or None)
    if isinstance(action, (int, np.integer)):
        return Act(ACTIONS[int(action)])
    if isinstance(action, str):
        return Act(action)
    raise UsageError(f"cannot interpret action {action!r}")
