"""ALFRED as a gymnasium Env over the symbolic world; registered as "sl3/ALFRED-v0" (see sl3.sim)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from sl3.alfred.constants import ACTIONS
from sl3.alfred.paths import resolve_data_dir
from sl3.alfred.records import Trajectory
from sl3.errors import UsageError
from sl3.sim import observation as ob
from sl3.sim.actions import to_act
from sl3.sim.render import render_state
from sl3.sim.scene import SceneLibrary
from sl3.sim.tasks import goal_satisfied
from sl3.sim.world import World

_ID_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789|+-._")


class AlfredEnv(gymnasium.Env):  # type: ignore[type-arg]
    """ALFRED as a gymnasium Env over the symbolic world.

    reset(seed=None, options={"trajectory": Trajectory, "expert_steps": int (optional)}) -> (obs, info)
    step(action) -> (obs, reward, terminated, truncated, info)
      action: ActionSpec | LowAction | dict | Act | action name. Interactions take an objectId or a class name.
      info: success (bool), reason (str, '' on success), action (str), object_id, receptacle_id (str|None),
            goal_satisfied (bool), step (int).
      reward: 1.0 on the step at which the goal first holds, else 0.0; terminated = the goal holds;
      truncated = max_steps reached.
    obs: {"obs_feats": float32 (K_max, F), "obs_mask": bool (K_max,), "state_feats": float32 (S,)}
    (sl3.sim.observation). The world is deterministic; `seed` only seeds gymnasium's RNG.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        data_dir: str | Path | None = None,
        scenes: SceneLibrary | None = None,
        max_steps: int = 1000,
        render_mode: str | None = None,
    ) -> None:
        if scenes is None:
            scenes = SceneLibrary(resolve_data_dir(data_dir))
        self.scenes = scenes
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.observation_space = spaces.Dict(
            {
                "obs_feats": spaces.Box(-np.inf, np.inf, (ob.MAX_OBJECTS, ob.OBJECT_FEATURES), np.float32),
                "obs_mask": spaces.MultiBinary(ob.MAX_OBJECTS),
                "state_feats": spaces.Box(-np.inf, np.inf, (ob.STATE_FEATURES,), np.float32),
            }
        )
        self.action_space = spaces.Dict(
            {
                "action": spaces.Discrete(len(ACTIONS)),
                "object": spaces.Text(max_length=120, charset=_ID_CHARS),
                "receptacle": spaces.Text(max_length=120, charset=_ID_CHARS),
            }
        )
        self.world: World | None = None
        self.steps = 0
        self._goal_done = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        traj = options.get("trajectory")
        if not isinstance(traj, Trajectory):
            raise UsageError('AlfredEnv.reset needs options={"trajectory": Trajectory}')
        scene = self.scenes.for_trajectory(traj)
        self.world = World(scene, traj, self.scenes.constants)
        self.steps = 0
        n = int(options.get("expert_steps", 0) or 0)
        for a in traj.low_actions[:n]:
            ok, reason, _, _ = self.world.apply(to_act(a))
            if not ok:
                raise UsageError(f"expert action {a} failed while restoring the prefix: {reason}")
        self._goal_done = goal_satisfied(self.world)
        return self._obs(), {"goal_satisfied": self._goal_done, "step": 0}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.world is None:
            raise UsageError("call reset() before step()")
        act = to_act(action)
        if act.action not in ACTIONS:
            ok, reason, o, r = False, f"unknown action {act.action!r}", None, None
        else:
            ok, reason, o, r = self.world.apply(act)
        self.steps += 1
        done = goal_satisfied(self.world)
        reward = 1.0 if done and not self._goal_done else 0.0
        self._goal_done = done
        info = {
            "success": ok,
            "reason": reason,
            "action": act.action,
            "object_id": o.object_id if o is not None else None,
            "receptacle_id": r.object_id if r is not None else None,
            "goal_satisfied": done,
            "step": self.steps,
        }
        return self._obs(), reward, done, self.steps >= self.max_steps, info

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.world is not None
        return ob.observe(self.world)

    def observation_text(self) -> str:
        assert self.world is not None
        return ob.observation_text(self.world)

    def render(self) -> Any:
        assert self.world is not None
        return render_state(self.world)
