"""sl3.sim: the symbolic ALFRED simulator (docs/simulator.md).

Importing the package registers the gymnasium environment, as Minigrid's __init__ registers its own:
`gymnasium.make("sl3/ALFRED-v0", split="valid_seen", data_dir=...)` builds `sl3.sim.env.AlfredEnv`, whose
`reset(seed=...)` draws an episode of the split (options may name one). No TimeLimit wrapper: the env
truncates at its own `max_steps`.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_ID = "sl3/ALFRED-v0"

if ENV_ID not in registry:  # a reload of this package must not register it twice
    register(id=ENV_ID, entry_point="sl3.sim.env:AlfredEnv", nondeterministic=False)
