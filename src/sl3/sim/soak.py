"""Soak the gymnasium env with random actions and random object references, counting exceptions.

Used by tests/sim/test_soak.py (10^5 steps) and benchmarks/soak_env.py (as many as asked). An action is
drawn in one of the forms `step` accepts (a dict with a name or an index, a bare name, an index, an Act),
with object and receptacle references drawn from: ids of the scene's objects, object class names, garbage
(random characters, empty, very long, non-ASCII) and None. Every refusal must come back as
info["success"] = False with a reason; any exception is a bug.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sl3.alfred.constants import ACTIONS, OBJECT_CLASSES
from sl3.sim.actions import Act

_GARBAGE_CHARS = list("abcXYZ019|+-._ /\\\"'{}[]\x00\n\té中")


@dataclass
class SoakResult:
    steps: int = 0
    resets: int = 0
    exceptions: int = 0
    refused: int = 0
    outside_space: int = 0
    wall_s: float = 0.0
    first_errors: list[str] = field(default_factory=list)

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s if self.wall_s > 0 else 0.0

    def to_json(self) -> dict[str, Any]:
        return {"steps": self.steps, "resets": self.resets, "exceptions": self.exceptions,
                "refused": self.refused, "outside_space": self.outside_space, "wall_s": round(self.wall_s, 2),
                "steps_per_s": round(self.steps_per_s, 1), "first_errors": self.first_errors}  # fmt: skip


def random_reference(rng: np.random.Generator, ids: list[str]) -> str | None:
    """An object reference: a scene id (half the time), a class name, garbage or None."""
    u = rng.random()
    if u < 0.5 and ids:
        return ids[int(rng.integers(len(ids)))]
    if u < 0.75:
        return OBJECT_CLASSES[int(rng.integers(len(OBJECT_CLASSES)))]
    if u < 0.9:
        n = int(rng.choice([0, 1, 5, 40, 300]))
        return "".join(rng.choice(_GARBAGE_CHARS, size=n).tolist())
    return None


def random_action(rng: np.random.Generator, ids: list[str]) -> Any:
    """A random action in one of the forms AlfredEnv.step accepts."""
    name = ACTIONS[int(rng.integers(len(ACTIONS)))] if rng.random() < 0.97 else "Fly" + str(rng.integers(9))
    obj, rec = random_reference(rng, ids), random_reference(rng, ids)
    form = rng.random()
    if form < 0.6:
        return {"action": name, "object": obj, "receptacle": rec}
    if form < 0.7:
        return {"action": int(rng.integers(len(ACTIONS))), "object": obj}
    if form < 0.8:
        return name
    if form < 0.85:
        return int(rng.integers(5))  # an index names a navigation action
    return Act(name, obj, rec)


def soak(env: Any, steps: int, seed: int = 0, max_episode: int = 200, check_every: int = 97) -> SoakResult:
    """Run `steps` random actions through `env` (made with gymnasium.make), resetting on termination,
    truncation or after a random episode length (cheap resets keep many scenes in play)."""
    rng = np.random.default_rng(seed)
    res = SoakResult()
    t0 = time.perf_counter()
    space = env.observation_space
    ids: list[str] = []
    left = 0
    while res.steps < steps:
        if left <= 0:
            env.reset(seed=int(rng.integers(2**31)))
            ids = [o.object_id for o in env.unwrapped.world.objects]
            left = int(rng.integers(1, max_episode + 1))
            res.resets += 1
        action = random_action(rng, ids)
        res.steps += 1
        left -= 1
        try:
            obs, _, terminated, truncated, info = env.step(action)
        except Exception:  # noqa: BLE001 - counting them is the point
            res.exceptions += 1
            if len(res.first_errors) < 5:
                res.first_errors.append(f"{action!r}: {traceback.format_exc(limit=3)}")
            left = 0
            continue
        res.refused += not info["success"]
        if res.steps % check_every == 0 and obs not in space:
            res.outside_space += 1
        if terminated or truncated:
            left = 0
    res.wall_s = time.perf_counter() - t0
    return res
