"""ALFRED's action language for the core: the 12 actions, templated text and its exact inverse
(`sl3.alfred.language`, paper Appendix C)."""

from __future__ import annotations

from sl3.alfred import language as lang
from sl3.domain.actions import ActionSpec


class AlfredLanguage:
    """`sl3.domain.ActionLanguage` for ALFRED: "pick up the apple", "put the apple in the fridge", ..."""

    navigation_actions: tuple[str, ...] = tuple(lang.NAVIGATION_ACTIONS)
    interaction_actions: tuple[str, ...] = tuple(lang.INTERACTION_ACTIONS)

    def text(self, spec: ActionSpec) -> str:
        return lang.action_text(spec)

    def parse(self, text: str) -> ActionSpec:
        return lang.parse_action_text(text)

    def vocabulary_texts(self) -> list[str]:
        """Step texts using every word of the action language: all actions, all object classes."""
        out = [self.text(ActionSpec(a)) for a in ("MoveAhead", "RotateLeft", "RotateRight", "LookUp", "LookDown")]
        for verb in ("PickupObject", "OpenObject", "CloseObject", "ToggleObjectOn", "ToggleObjectOff", "SliceObject"):
            out.append(self.text(ActionSpec(verb, "Apple")))
        out += [self.text(ActionSpec("PutObject", "Apple", r)) for r in ("Fridge", "CounterTop")]
        out += [self.text(ActionSpec("PickupObject", c)) for c in lang.OBJECT_CLASSES]
        return out

    def __eq__(self, other: object) -> bool:
        return isinstance(other, AlfredLanguage)

    def __hash__(self) -> int:
        return hash(AlfredLanguage)
