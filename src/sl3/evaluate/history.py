"""What an episode has done so far, for a policy that reads it when a step starts (`Policy.reads_prefix`).

A flat executor is forced on the whole prefix of the episode; a pi_E with a context
(`ExecutorConfig.context_steps`) reads its last actions and the observation before each. `Recorded` wraps an
env and keeps, from its last reset, every action taken through it (pi_E's, the planner's, the expert's) as
the class-level `ActionSpec` the executor reads and the observation it was taken from; a reset may start it
on a prefix the env restored without stepping (ALFRED's `expert_steps`). `prefix()` is what
`Policy.start_executor(description, *prefix)` takes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import torch

from sl3.interface import ActionSpec, Observations


def obs_tensors(obs: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """An env observation's (K, F) float, (K,) bool and (S,) float tensors (its "mission" is not read)."""
    return (torch.as_tensor(obs["obs_feats"], dtype=torch.float32), torch.as_tensor(obs["obs_mask"], dtype=torch.bool),
            torch.as_tensor(obs["state_feats"], dtype=torch.float32))


def observation_rows(observations: Sequence[dict[str, Any]]) -> Observations:
    """Env observations as Observations rows, objects padded (masked out) to the most any step shows (a
    Minigrid view shows more or fewer objects from step to step)."""
    return Observations.concat([Observations.stack([obs_tensors(o)]) for o in observations])


class Recorded:
    """`env` with its steps recorded (module docstring). Every other attribute is the env's.

    ``spec_of(action, info)``: the ActionSpec of an action the env took (default: the action itself, which
    must then be one). ``keep``: how many of the last steps `prefix` gives (None: all)."""

    def __init__(self, env: Any, spec_of: Callable[[Any, dict[str, Any]], ActionSpec] | None = None,
                 keep: int | None = None) -> None:
        self._inner = env
        self._spec_of = spec_of
        self.keep = keep
        self.observations: list[Any] = []  # the observation before each action (env dicts or Observations rows)
        self.actions: list[ActionSpec] = []
        self._now: dict[str, Any] | None = None
        self._prefix: Observations | None = None  # rows of a restored prefix, before `observations`

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["_inner"], name)

    def reset(self, *, prefix: tuple[Observations | None, Sequence[ActionSpec]] = (None, ()),
              **kw: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """The env's reset; ``prefix``: the actions it restored without stepping and their observations
        (at least as many rows; row t before action t)."""
        obs, info = self._inner.reset(**kw)
        rows, acts = prefix
        if acts and (rows is None or len(rows) < len(acts)):
            raise ValueError(f"a prefix of {len(acts)} actions needs as many observations, got "
                             f"{0 if rows is None else len(rows)}")
        self._prefix = None if not acts else rows.select(torch.arange(len(acts)))  # type: ignore[union-attr]
        self.actions, self.observations, self._now = list(acts), [], obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, ...]:
        before = self._now
        out = self._inner.step(action)
        spec = action if self._spec_of is None else self._spec_of(action, out[-1])
        if not isinstance(spec, ActionSpec):
            raise TypeError(f"Recorded env: action {action!r} is no ActionSpec; give spec_of")
        self.observations.append(before)
        self.actions.append(spec)
        self._now = out[0]
        return out

    def prefix(self) -> tuple[Observations | None, tuple[ActionSpec, ...]]:
        """The last `keep` actions since the reset (all with keep None) and the observation before each."""
        n = len(self.actions) if self.keep is None else min(self.keep, len(self.actions))
        if n == 0:
            return None, ()
        stepped = self.observations[-n:] if n <= len(self.observations) else self.observations
        restored = n - len(stepped)
        parts = []
        if restored:
            assert self._prefix is not None
            parts.append(self._prefix.select(torch.arange(len(self._prefix) - restored, len(self._prefix))))
        if stepped:
            parts.append(observation_rows(stepped))
        return Observations.concat(parts), tuple(self.actions[-n:])


def prefix_of(env: Any) -> tuple[Observations | None, tuple[ActionSpec, ...]]:
    """What a step starting now in `env` is started on: a `Recorded` env's prefix, else nothing."""
    return env.prefix() if isinstance(env, Recorded) else (None, ())


def recorded(env: Any, policy: Any, spec_of: Callable[[Any, dict[str, Any]], ActionSpec] | None = None) -> Any:
    """`env` recorded as much as `policy` reads (`history_length`), or `env` itself where it reads nothing."""
    return Recorded(env, spec_of, history_length(policy)) if policy.reads_prefix else env


def history_length(policy: Any) -> int | None:
    """How much of an episode's past `policy` reads when a step starts: all of it (a flat executor), its
    executor's context (a pi_E with `context_steps`), or 0."""
    if policy.forces_prefix:
        return None
    return int(getattr(getattr(policy.executor, "config", None), "context_steps", 0))
