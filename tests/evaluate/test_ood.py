"""The OOD goal set and its judge (sl3.evaluate.ood): hand-made plans against the checker and its failure kinds,
the set's validation, per-category figures against a hand count, and `sl3 evaluate --ood --json` on a tiny run."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import pytest

from sl3.alfred.skills import parse_skill
from sl3.errors import DataError
from sl3.evaluate.ood import (
    CATEGORIES,
    OOD_GOALS,
    OOD_PROMPTS,
    OOD_REQUIREMENTS,
    OodGoal,
    Requirement,
    correct,
    failure,
    heldout_goals,
    judge,
    load_goals,
    normalise_goal,
    ood_report,
    parse_requirement,
    read_step,
    render_ood,
    summarise,
)
from sl3.evaluate.ood_goals import OOD_GOAL_ENTRIES
from tests.cli.support import run_cli

TOMATO = (Requirement("SliceObject", "Tomato"), Requirement("CoolObject", "Tomato"),
          Requirement("PutObject", "Tomato", "DiningTable"))
GOOD = ["Go to the counter.", "Pick up the knife.", "Slice the tomato.", "Put the knife in the sink.",
        "Pick up a tomato slice.", "Go to the fridge.",
        "Open the fridge, put the tomato slice inside, close it, open it and take the slice out.",
        "Go to the table.", "Put the tomato slice on the table."]


def test_a_correct_plan_passes_and_extra_steps_between_do_not_matter() -> None:
    assert correct(GOOD, TOMATO) and failure(GOOD, TOMATO) is None
    assert correct(["Cut the tomato.", "Chill the tomato slice in the fridge.", "Put the slice of tomato on the table."],
                   TOMATO)


@pytest.mark.parametrize(("plan", "kind"), [
    # the right skills in the wrong order
    (["Put the tomato in the fridge and take it out.", "Slice the tomato.", "Put the tomato on the table."],
     "wrong order"),
    # the slice never cooled: nothing cools anything
    (["Slice the tomato.", "Put the tomato slice on the table."], "missing skill"),
    # the apple cooled instead of the tomato
    (["Slice the tomato.", "Chill the apple in the fridge.", "Put the tomato on the table."], "wrong object"),
    # the slice went into the microwave instead of the fridge
    (["Slice the tomato.", "Put the tomato slice in the microwave.", "Put the tomato on the table."],
     "wrong receptacle"),
    # the slice was washed, which the goal does not ask, and never cooled
    (["Slice the tomato.", "Rinse the tomato slice in the sink.", "Put the tomato on the table."], "wrong skill"),
    # cooled, but put on the counter instead of the table
    (["Slice the tomato.", "Chill the tomato slice in the fridge.", "Put the tomato on the counter."],
     "wrong receptacle"),
    (["Slice the tomato.", "open the fridge and " * 30], "degenerate"),
    ([], "degenerate"),
    # the skills in order, but a step that names no skill
    (["Slice the tomato.", "Squash it.", "Chill the tomato slice in the fridge.", "Put the tomato on the table."],
     "unparsed step"),
])
def test_a_wrong_plan_gets_the_kind_of_its_failure(plan: list[str], kind: str) -> None:
    assert failure(plan, TOMATO) == kind
    assert not correct(plan, TOMATO) or kind == "unparsed step"


def test_a_state_change_in_the_wrong_appliance_does_not_count() -> None:
    need = (Requirement("CoolObject", "Apple"),)
    assert parse_skill("cool the apple in the microwave").kind == "CoolObject"  # the parser alone would take it
    assert not correct(["cool the apple in the microwave"], need)
    assert correct(["cool the apple in the fridge"], need)


def test_a_group_may_be_done_in_either_order_a_sequence_only_in_its_own() -> None:
    clean, cool = Requirement("CleanObject", "Apple"), Requirement("CoolObject", "Apple")
    one = ["Wash the apple in the sink.", "Chill the apple in the fridge."]
    other = one[::-1]
    assert correct(one, ((clean, cool),)) and correct(other, ((clean, cool),))
    assert correct(one, (clean, cool)) and not correct(other, (clean, cool))
    assert failure(other, (clean, cool)) == "wrong order"


def test_an_object_alfred_lacks_is_met_by_any_object_the_receptacle_is_not() -> None:
    need = (Requirement("PutObject", None, "Fridge"),)
    assert correct(["Pick up the vase.", "Open the fridge and put the vase inside."], need)
    assert failure(["Pick up the vase.", "Put the vase on the shelf."], need) == "wrong receptacle"


def test_two_puts_of_one_class_need_two_steps() -> None:
    need = (Requirement("PutObject", "Pencil", "Drawer"),) * 2
    one = ["Pick up the pencil.", "Put the pencil in the drawer."]
    assert not correct(one, need) and failure(one, need) == "missing skill"
    assert correct(one + one, need)


def test_read_step_reads_the_appliance_cycle_the_parser_reads_as_a_put() -> None:
    step = "Open the fridge, put the apple inside, close the door, open it and take the apple out."
    assert parse_skill(step).kind == "PutObject" and parse_skill(step).object_class == "Fridge"
    assert (read_step(step).kind, read_step(step).object_class) == ("CoolObject", "Apple")
    # a put switched on in a microwave or a sink is that appliance's cycle; a fridge has no switch
    assert read_step("place the apple in the sink and turn on the sink.") == read_step("Wash the apple.")
    assert (read_step("put the potato in the microwave and turn it on").kind, "Potato") == ("HeatObject", "Potato")
    # a put with no take-out (or switch) stays a put; other skills are the parser's
    assert read_step("Open the fridge and put the apple inside.").kind == "PutObject"
    assert read_step("Put the apple in the fridge and close the door.").kind == "PutObject"
    assert read_step("Turn on the lamp.").kind == "ToggleObject"
    assert read_step("Pick up the apple from the fridge.").kind == "PickupObject"


def test_requirements_parse_and_print_back() -> None:
    for text in ("HeatObject(Apple)", "PutObject(any, Fridge)", "PutObject(Tomato, DiningTable)"):
        assert str(parse_requirement(text)) == text
    assert parse_requirement("PutObject(any, Fridge)").object is None


def _entry(**kw: Any) -> dict[str, Any]:
    return {"goal": "Heat a mug.", "category": "shorter", "requires": ["HeatObject(Mug)"], **kw}


@pytest.mark.parametrize(("entry", "rule"), [
    (_entry(category="strange"), "category 'strange' is not one of"),
    (_entry(goal=" "), "'goal' must be a non-empty text"),
    (_entry(requires=[]), "'requires' must be a non-empty list"),
    (_entry(requires=["Heat(Mug)"]), "Heat is not one of"),
    (_entry(requires=["HeatObject Mug"]), "is not 'Kind(Object)'"),
    (_entry(requires=["HeatObject(Carrot)"]), "Carrot is not an ALFRED class"),
    (_entry(requires=["HeatObject(AppleSliced)"]), "name the whole object (Apple)"),
    (_entry(requires=["PutObject(Mug)"]), "PutObject, and only PutObject, names a receptacle"),
    (_entry(requires=["HeatObject(Mug, Microwave)"]), "PutObject, and only PutObject, names a receptacle"),
    (_entry(requires=[["HeatObject(Mug)"]]), "needs at least two requirements"),
    (_entry(category="longer"), "a longer goal requires 3 to 5 skills, not 1"),
    (_entry(category="impossible"), "an impossible goal has no 'requires'"),
    ({"goal": "Fly.", "category": "impossible"}, "says 'why'"),
    (_entry(why="because"), "'why' and 'forbidden' belong to impossible goals"),
    (_entry(colour="red"), "unknown keys ['colour']"),
])
def test_the_loader_names_the_entry_and_the_rule(entry: dict[str, Any], rule: str) -> None:
    with pytest.raises(DataError) as exc:
        load_goals([_entry(goal="Cool a mug."), entry], where="goals.py")
    msg = str(exc.value)
    assert msg.startswith("goals.py: OOD goal 1 ") and rule in msg and "\n" not in msg, msg


def test_the_loader_refuses_a_goal_twice() -> None:
    with pytest.raises(DataError, match=r"OOD goal 1 .*the same goal as entry 0"):
        load_goals([_entry(), _entry(goal="heat a MUG")])


def test_with_alfreds_tables_the_loader_refuses_what_alfred_cannot_do(data_dir: Path) -> None:
    constants = json.loads((data_dir / "constants.json").read_text())
    for entry, rule in [(_entry(requires=["HeatObject(Bowl)"]), "Bowl is not Heatable"),
                        (_entry(requires=["PutObject(Apple, Sofa)"]), "Sofa does not take Apple"),
                        (_entry(requires=["PutObject(Fridge, DiningTable)"]), "Fridge cannot be picked up"),
                        ({"goal": "Slice a tomato.", "category": "impossible", "why": "x",
                          "forbidden": "SliceObject(Tomato)"}, "is possible in ALFRED")]:
        with pytest.raises(DataError, match=rule):
            load_goals([entry], constants=constants)
    # a slice goes where its whole would not: the toaster takes bread only sliced
    toast = {"goal": "Toast.", "category": "novel object", "requires": ["SliceObject(Bread)", "PutObject(Bread, Toaster)"]}
    assert load_goals([toast], constants=constants)
    with pytest.raises(DataError, match="Toaster does not take Bread"):
        load_goals([{**toast, "requires": ["PutObject(Bread, Toaster)"]}], constants=constants)


def test_the_built_in_set_is_wide_and_sound_for_alfred(data_dir: Path) -> None:
    constants = json.loads((data_dir / "constants.json").read_text())
    goals = load_goals(constants=constants)  # every required skill possible, every forbidden one not
    assert goals == OOD_GOALS and len(OOD_GOAL_ENTRIES) == len(goals)
    assert {g.category for g in goals} == set(CATEGORIES)
    assert sum(g.ood for g in goals) >= 50
    assert all(len(OOD_PROMPTS[c]) >= 5 for c in CATEGORIES)
    assert set(OOD_REQUIREMENTS) == {p for ps in OOD_PROMPTS.values() for p in ps}


def _goal_texts(data_dir: Path, split: str) -> set[str]:
    with gzip.open(data_dir / f"{split}.jsonl.gz", "rt") as f:
        return {normalise_goal(a["task_desc"]) for line in f for a in json.loads(line)["anns"]}


def test_no_goal_is_one_of_the_fixtures_goals(data_dir: Path) -> None:
    for split in ("train", "valid_seen"):
        texts = _goal_texts(data_dir, split)
        assert len(texts) > 50
        assert not texts & {normalise_goal(g.goal) for g in OOD_GOALS}


def test_no_goal_is_one_of_full_trains_goals(full_data: Path) -> None:
    texts = _goal_texts(full_data, "train") | _goal_texts(full_data, "valid_seen")
    assert len(texts) > 10_000
    assert not texts & {normalise_goal(g.goal) for g in OOD_GOALS}


def _rows() -> list[dict[str, Any]]:
    t = (Requirement("HeatObject", "Mug"),)
    goals = [OodGoal("a", "novel order", t), OodGoal("b", "novel order", t), OodGoal("c", "shorter", t),
             OodGoal("d", "seen task", t), OodGoal("e", "impossible", None, "no", Requirement("SliceObject", "Mug")),
             OodGoal("f", "impossible", None, "no")]
    plans = [["Heat the mug in the microwave."], ["Pick up the mug."], ["Heat the cup in the microwave.", "squash"],
             ["Heat the mug in the microwave."], ["Cut the mug."], ["Go to the moon."]]
    return [judge(g, p) for g, p in zip(goals, plans)]


def test_figures_per_category_match_a_hand_count() -> None:
    s = summarise(_rows())
    c = s["by_category"]
    assert list(c) == ["novel order", "shorter", "impossible", "seen task"]  # the report's order
    assert c["novel order"]["goals"] == 2 and c["novel order"]["correct"]["rate"] == 0.5
    assert c["novel order"]["correct"]["n"] == 2 and c["novel order"]["failures"] == {"missing skill": 1}
    lo, hi = c["novel order"]["correct"]["ci95"]
    assert lo < 0.5 < hi  # Wilson, 1 of 2
    # "Heat the cup": the cup is the mug at skill level (one group), the step "squash" names no skill
    assert c["shorter"]["correct"]["rate"] == 0.0 and c["shorter"]["failures"] == {"unparsed step": 1}
    assert c["shorter"]["well_formed"]["rate"] == 0.0
    assert c["impossible"]["correct"] is None and c["impossible"]["attempted_forbidden"] == {"plans": 1, "of": 1}
    assert c["impossible"]["well_formed"]["rate"] == 0.5  # "Go to the moon" names no known place
    # overall: the OOD goals only (the seen-task control and impossible goals apart)
    assert s["overall"]["goals"] == 3 and s["overall"]["correct"]["rate"] == pytest.approx(1 / 3, abs=1e-4)
    assert s["overall"]["failures"] == {"missing skill": 1, "unparsed step": 1}


class _Planner:
    """A controller stand-in: a fixed plan per goal (the gold-like plan for some, nothing useful for the rest)."""

    def __init__(self, plans: dict[str, list[str]]):
        self.plans_for = plans

    def plans(self, goals: list[str], beam_size: int = 1) -> list[list[str]]:
        return [self.plans_for.get(g, ["Pick up the vase."]) for g in goals]


def test_the_report_counts_what_the_controller_wrote() -> None:
    planner = _Planner({"Slice a heated apple.": ["Heat the apple in the microwave.", "Slice the apple."],
                        "Heat an apple, then slice it.": ["Slice the apple.", "Heat the apple in the microwave."],
                        "Slice an egg.": ["Cut the egg."]})
    r = ood_report(planner)
    assert r["goals"] == r["prompts"] == len(r["plans"]) == len(OOD_GOALS)
    assert r["checked"] == sum(g.ood for g in OOD_GOALS) and r["correct"] == 2
    by = r["by_category"]
    assert by["novel order"]["correct"]["rate"] == pytest.approx(1 / len(OOD_PROMPTS["novel order"]), abs=1e-4)
    assert by["novel order"]["failures"]["wrong order"] == 1
    assert by["novel object"]["correct"]["n"] == len(OOD_PROMPTS["novel object"])
    assert sum(f["goals"] for f in by.values()) == r["goals"]
    text = render_ood(r)
    assert "2 of" in text and "novel order" in text and "OOD overall" in text and "wrong order" in text


def test_sl3_evaluate_ood_json_on_a_tiny_run(tiny_run: Path) -> None:
    rc, out, err = run_cli(["evaluate", "--run", str(tiny_run), "--ood", "--json"])
    assert rc == 0, err[-2000:]
    r = json.loads(out)
    assert r["goals"] == len(r["plans"]) == len(OOD_GOALS)
    assert set(r["by_category"]) == set(CATEGORIES)
    assert r["overall"]["correct"]["n"] == r["checked"]
    assert r["overall"]["correct"]["rate"] == pytest.approx(r["correct"] / r["checked"], abs=1e-4)
    for row in r["plans"]:
        if row["correct"] is None:
            assert row["category"] == "impossible" and row["failure"] is None
        else:
            assert (row["failure"] is None) == row["correct"]
    assert sum(sum(f["failures"].values()) for c, f in r["by_category"].items() if c != "seen task") == \
        r["checked"] - r["correct"]
    h = r["held_out"]
    assert h["set"] == "held-out" and h["goals"] == len(h["plans"]) == 48 and h["checked"] == 46


def test_sl3_plan_composes_a_goal_of_several_clauses_unless_told_not_to(tiny_run: Path) -> None:
    from sl3.models.controller import Controller

    goal = "Heat an apple, then slice it."
    rc, out, err = run_cli(["plan", goal, "--run", str(tiny_run), "--json"])
    assert rc == 0, err[-2000:]
    composed = json.loads(out)
    rc, out, err = run_cli(["plan", goal, "--run", str(tiny_run), "--json", "--no-compose"])
    whole = json.loads(out)
    c = Controller.from_pretrained(tiny_run / "models" / "controller")
    # the verbs that begin 3 or more of its few training goals, kept with the controller; ", then" parts clauses
    # whatever the verbs
    assert c.goal_verbs
    assert composed["clauses"] == ["Heat an apple", "slice the apple"] and "clauses" not in whole
    assert composed["plan"] == c.plan("Heat an apple") + c.plan("slice the apple")
    assert whole["plan"] == c.plan(goal)


def test_the_held_out_set_is_sound_for_alfred_and_apart_from_the_built_in_one(data_dir: Path) -> None:
    constants = json.loads((data_dir / "constants.json").read_text())
    held = heldout_goals(constants)  # every required skill possible
    assert len(held) == 48 and sum(g.ood for g in held) == 46
    assert not {normalise_goal(g.goal) for g in held} & {normalise_goal(g.goal) for g in OOD_GOALS}
    for split in ("train", "valid_seen"):
        assert not _goal_texts(data_dir, split) & {normalise_goal(g.goal) for g in held}


def test_no_held_out_goal_is_one_of_full_trains_goals(full_data: Path) -> None:
    texts = _goal_texts(full_data, "train") | _goal_texts(full_data, "valid_seen")
    assert not texts & {normalise_goal(g.goal) for g in heldout_goals()}
