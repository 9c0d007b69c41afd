"""Templated action text and its exact inverse; the navigation abstraction."""

from __future__ import annotations

from pathlib import Path

import pytest

from sl3.alfred.language import (
    OBJECT_CLASSES,
    ActionSpec,
    action_spec,
    action_text,
    class_words,
    navigation_description,
    object_class,
    parse_action_text,
    words_class,
)
from sl3.alfred.records import Subgoal, freeze


def _round_trip_every_action(trajectories) -> int:
    """Every low-level action's templated text parses back to its own spec; returns how many were checked."""
    n = 0
    for t in trajectories:
        for a in t.low_actions:
            spec = action_spec(a)
            assert parse_action_text(action_text(spec)) == spec
            n += 1
    return n


def test_round_trip_every_action_in_the_fixture(data_dir: Path) -> None:
    """The exact inverse on every action of the fixture's train and valid_seen (4,872 + 1,071 actions)."""
    from sl3.alfred.data import load_split

    n = sum(_round_trip_every_action(load_split(data_dir, split).trajectories) for split in ("train", "valid_seen"))
    assert n > 5_000


def test_round_trip_every_action_in_train(train_full) -> None:
    """The exact inverse on every action of the full train split (over 300,000 actions)."""
    assert _round_trip_every_action(train_full.trajectories) > 300_000


@pytest.mark.parametrize(
    "spec,text",
    [
        (ActionSpec("PickupObject", "Apple"), "pick up the apple"),
        (ActionSpec("PutObject", "Apple", "Fridge"), "put the apple in the fridge"),
        (ActionSpec("PutObject", "Cup", "DiningTable"), "put the cup on the dining table"),
        (ActionSpec("MoveAhead"), "move ahead"),
        (ActionSpec("ToggleObjectOn", "DeskLamp"), "turn on the desk lamp"),
        (ActionSpec("SliceObject", "Tomato"), "slice the tomato"),
        (ActionSpec("PickupObject", "AppleSliced"), "pick up the sliced apple"),
    ],
)
def test_templates(spec: ActionSpec, text: str) -> None:
    assert action_text(spec) == text
    assert parse_action_text(text) == spec
    assert parse_action_text(text.upper() + ".") == spec  # case and the '.' terminator are ignored


def test_class_words_bijective() -> None:
    for c in OBJECT_CLASSES:
        assert words_class(class_words(c)) == c
    assert class_words("TVStand") == "tv stand"


def test_parse_rejects_non_actions() -> None:
    for bad in ["fly away", "pick up the unicorn", "put the apple", ""]:
        with pytest.raises(ValueError):
            parse_action_text(bad)


def test_object_class() -> None:
    assert object_class("Fridge|-02.10|+00.00|+01.07") == "Fridge"
    assert object_class("Apple|+01.20|+00.90|-00.30|AppleSliced_1") == "AppleSliced"
    assert object_class("Sink|+00.71|+00.82|-01.77|SinkBasin") == "SinkBasin"


@pytest.mark.parametrize(
    "arg,text",
    [("diningtable", "Go to the dining table"), ("fridge", "Go to the fridge"), ("desklamp", "Go to the desk lamp"),
     ("apple", "Find the apple"), ("pan", "Find the pan"), ("alarmclock", "Find the alarm clock"),
     ("sinkbasin", "Go to the sink basin")],
)
def test_navigation_abstraction(arg: str, text: str) -> None:
    sg = Subgoal(0, "GotoLocation", (arg,), freeze({}))
    assert navigation_description(sg) == text
