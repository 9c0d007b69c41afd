"""Policies by name, as lerobot's policies/factory.py: name -> policy class. The only place names are
compared."""

from __future__ import annotations

from collections.abc import Callable

from sl3.errors import UsageError
from sl3.policies.base import Policy

_POLICIES: dict[str, type[Policy]] = {}


def register_policy(name: str) -> Callable[[type[Policy]], type[Policy]]:
    def deco(cls: type[Policy]) -> type[Policy]:
        if name in _POLICIES:
            raise ValueError(f"policy {name!r} registered twice")
        cls.name = name
        _POLICIES[name] = cls
        return cls

    return deco


def policy_names() -> tuple[str, ...]:
    return tuple(_POLICIES)


def policy_class(name: str) -> type[Policy]:
    if name not in _POLICIES:
        raise UsageError(f"unknown policy {name!r}: expected one of {', '.join(_POLICIES)}")
    return _POLICIES[name]
