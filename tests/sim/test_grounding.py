"""The pointing filter (sl3.sim.grounding) against the expert: every interaction the expert takes is one
it can point at in its own observation; actions on what is out of view, or a put of what is not held,
are not."""

from __future__ import annotations

from pathlib import Path

from sl3.alfred.constants import NAVIGATION_ACTIONS
from sl3.alfred.data import load_split
from sl3.alfred.demos import action_spec
from sl3.interface import ActionSpec
from sl3.sim.env import AlfredEnv
from sl3.sim.grounding import grounding
from sl3.sim.observation import NUM_CLASSES, OBJECT_CLASSES


def _expert_interactions_allowed(data: Path, every: int) -> int:
    """Replays every `every`-th valid_seen expert through the env, checking the filter allows each of its
    interactions where it was taken; the number of interactions checked."""
    env = AlfredEnv(data)
    trajs = load_split(data, "valid_seen").trajectories[::every]
    checked = 0
    for t in trajs:
        obs, _ = env.reset(options={"trajectory": t})
        for a in t.low_actions:
            allowed = grounding(obs)
            spec = action_spec(a)
            obs, _, _, _, info = env.step(a)
            if not info["success"]:
                break  # the ~1% our simulator cannot replay
            if a.action not in NAVIGATION_ACTIONS:
                assert allowed(spec), (t.task_id, spec)
                checked += 1
    return checked


def test_every_expert_interaction_is_allowed_where_it_was_taken(data_dir: Path) -> None:
    """Every episode of the fixture's valid_seen: 123 interactions."""
    assert _expert_interactions_allowed(data_dir, 1) > 100


def test_every_expert_interaction_is_allowed_on_full_valid_seen(full_data: Path) -> None:
    """Every 6th episode of the full valid_seen: its floor plans beyond the fixture's six."""
    assert _expert_interactions_allowed(full_data, 6) > 150


def test_out_of_view_and_not_held_are_ruled_out(data_dir: Path) -> None:
    env = AlfredEnv(data_dir)
    t = load_split(data_dir, "valid_seen").trajectories[0]
    obs, _ = env.reset(options={"trajectory": t})
    allowed = grounding(obs)
    in_view = {OBJECT_CLASSES[int(r[:NUM_CLASSES].argmax())] for r, m in zip(obs["obs_feats"], obs["obs_mask"]) if m}
    absent = next(c for c in OBJECT_CLASSES if c not in in_view)
    assert not allowed(ActionSpec("PickupObject", absent)) and not allowed(ActionSpec("OpenObject", absent))
    assert not allowed(ActionSpec("PutObject", absent, next(iter(in_view), "Fridge")))  # holding nothing
    assert all(allowed(ActionSpec(a)) for a in NAVIGATION_ACTIONS)
    assert allowed(None)  # STOP is always offered
