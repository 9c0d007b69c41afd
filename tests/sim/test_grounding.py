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


def _every_spec() -> list[ActionSpec]:
    """Every action on every class, a receptacle for puts, the None and unknown-class cases included."""
    from sl3.sim.grounding import _NEEDS

    classes: list[str | None] = [*OBJECT_CLASSES, None, "NoSuchClass"]
    specs = [ActionSpec(a) for a in NAVIGATION_ACTIONS]
    specs += [ActionSpec(a, c) for a in (*_NEEDS, "NoSuchAction") for c in classes]
    specs += [ActionSpec("PutObject", c, r) for c in classes for r in classes[::7] + [None, "NoSuchClass"]]
    return specs


def test_the_mask_of_a_vocabulary_equals_asking_spec_by_spec(data_dir: Path) -> None:
    """`Grounding.mask` (the decoder's one call per step) against the filter's own answer per spec, on every
    step of two fixture episodes (holding and not, containers open and shut)."""
    env = AlfredEnv(data_dir)
    specs = _every_spec()
    steps = 0
    for t in load_split(data_dir, "valid_seen").trajectories[:2]:
        obs, _ = env.reset(options={"trajectory": t})
        for a in t.low_actions:
            g = grounding(obs)
            assert g.mask(specs).tolist() == [g(s) for s in specs], (t.task_id, steps)
            steps += 1
            obs, _, _, _, info = env.step(a)
            if not info["success"]:
                break
    assert steps > 50


def test_the_decoder_bans_the_same_actions_with_the_mask_as_spec_by_spec(data_dir: Path) -> None:
    """The executor's banned ids from a filter with `mask` equal those from the same filter asked spec by spec."""
    import torch

    from sl3.domains.alfred_language import AlfredLanguage
    from sl3.models import BackboneConfig, Executor, ExecutorConfig
    from sl3.sim.observation import OBJECT_FEATURES, STATE_FEATURES

    # the specs an executor's vocabulary can hold: ALFRED's actions on ALFRED's classes
    specs = [s for s in _every_spec() if s.action in NAVIGATION_ACTIONS or (
        s.action != "NoSuchAction" and s.object_class in OBJECT_CLASSES
        and (s.action != "PutObject") == (s.receptacle_class is None)
        and (s.receptacle_class is None or s.receptacle_class in OBJECT_CLASSES))]
    ex = Executor(ExecutorConfig(backbone=BackboneConfig(d_model=16, n_heads=2, n_encoder_layers=1,
                                                         n_decoder_layers=1, d_ff=32),
                                 action_mode="compact", obs_dim=OBJECT_FEATURES, state_dim=STATE_FEATURES),
                  texts=["go to the fridge"], specs=specs, language=AlfredLanguage())
    env = AlfredEnv(data_dir)
    t = load_split(data_dir, "valid_seen").trajectories[0]
    obs, _ = env.reset(options={"trajectory": t})
    some = False
    for a in t.low_actions[:30]:
        g = grounding(obs)
        banned = ex._banned(g)
        assert torch.equal(banned, ex._banned(lambda s, g=g: g(s)))
        some |= bool(banned.any()) and not bool(banned.all())
        obs, *_ = env.step(a)
    assert some  # the filter ruled some actions out and let others through
