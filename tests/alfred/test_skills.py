"""Reading plan steps as skills (sl3.alfred.skills) against ALFRED's own subgoals, and the OOD plans'
correctness check (sl3.evaluate.ood)."""

from __future__ import annotations

from pathlib import Path

from sl3.evaluate.metrics import subgoal_plan_accuracy
from sl3.evaluate.ood import OOD_PROMPTS, OOD_REQUIREMENTS, correct
from sl3.alfred.skills import parse_skill, same_object, step_matches


def test_nouns_and_places_are_not_verbs() -> None:
    assert parse_skill("Pick up the tomato slice.").kind == "PickupObject"
    assert parse_skill("Put a slice of bread in the microwave.").kind == "PutObject"
    assert parse_skill("Put the mug on the counter left of the microwave.").kind == "PutObject"
    assert parse_skill("Microwave the mug.").kind == "HeatObject"
    assert parse_skill("Pick up the clean cloth.").kind == "PickupObject"
    assert parse_skill("Turn on the water to rinse the apple.").kind == "CleanObject"
    assert parse_skill("Turn on the lamp.").kind == "ToggleObject"
    assert parse_skill("Slice the apple.").kind == "SliceObject"


def test_annotators_one_word_names_match_alfred_classes() -> None:
    assert same_object("DeskLamp", "FloorLamp") and not same_object("DeskLamp", "Desk")
    assert step_matches("Turn on the lamp.", "ToggleObject", ("floorlamp",))
    assert step_matches("Pick up the knife on the table.", "PickupObject", ("butterknife",))
    assert step_matches("Open the drawer and put the CD inside.", "PutObject", ("cd", "drawer"))
    assert not step_matches("Pick up the apple.", "PickupObject", ("tomato",))
    assert not step_matches("Heat the apple.", "CoolObject", ("apple",))


def _human_step_hits(data_dir: Path, split: str) -> tuple[int, int]:
    """(steps that read as ALFRED's own subgoal, non-navigation human steps) over a split's annotations whose
    step count matches the trajectory's subgoals."""
    from sl3.alfred.data import load_split

    hits = total = 0
    for t in load_split(data_dir, split).trajectories:
        for ann in t.anns:
            if len(ann.high_descs) != t.num_subgoals:
                continue
            for sg, text in zip(t.subgoals, ann.high_descs):
                if sg.action != "GotoLocation":
                    total += 1
                    hits += step_matches(text, sg.action, sg.args)
    return hits, total


def test_human_steps_ask_for_their_own_subgoal(data_dir: Path) -> None:
    """On real annotations: most human non-navigation steps read as ALFRED's own subgoal (the fixture's train:
    844 of 936, 90%; the rest name no object or an unknown one: "the thing", "the bottle")."""
    hits, total = _human_step_hits(data_dir, "train")
    assert total > 800 and hits / total >= 0.8


def test_human_steps_ask_for_their_own_subgoal_in_full_valid_seen(full_data: Path) -> None:
    """The same over the full valid_seen split (over 1,000 steps; 86% of full train). The fixture's valid_seen,
    22 trajectories of six floor plans, is too small a sample for the rate (76% there)."""
    hits, total = _human_step_hits(full_data, "valid_seen")
    assert total > 1000 and hits / total >= 0.8


def test_plan_accuracy_against_subgoals() -> None:
    gold = [("GotoLocation", ("countertop",)), ("PickupObject", ("apple",)), ("GotoLocation", ("fridge",)),
            ("PutObject", ("apple", "fridge"))]
    right = ["Go to the sink.", "Pick up the apple.", "Go to the fridge.", "Put the apple in the fridge."]
    wrong = ["Go to the counter.", "Pick up the tomato.", "Go to the fridge.", "Put the apple in the fridge."]
    acc = subgoal_plan_accuracy([right, wrong], [gold, gold])
    assert acc["interaction_step"]["rate"] == 0.75 and acc["interaction_step"]["n"] == 4
    assert acc["interaction_plan"]["rate"] == 0.5
    assert acc["navigation_step"]["rate"] == 0.75


def test_ood_plans_are_checked_for_the_skills_they_need_in_order() -> None:
    assert set(OOD_REQUIREMENTS) == {p for ps in OOD_PROMPTS.values() for p in ps}
    need = OOD_REQUIREMENTS["Put a sliced and cooled tomato on the table."]
    assert need is not None
    good = ["Go to the counter.", "Pick up the knife.", "Slice the tomato.", "Put the knife down.",
            "Pick up a tomato slice.", "Put the tomato slice in the fridge, then take it out.",
            "Go to the table.", "Put the tomato slice on the table."]
    assert correct(good, need)
    # the right objects named, the wrong skills: a knife in the fridge, the tomato never touched
    assert not correct(["Pick up the knife.", "Open the fridge and put the knife inside.", "Close the fridge."], need)
    # the right skills in the wrong order
    assert not correct(["Put the tomato in the fridge and take it out.", "Slice the tomato.",
                        "Put the tomato on the table."], need)
