"""Each metric on hand-made cases with known answers, including a perfect and a useless policy."""

from __future__ import annotations

import pytest

from sl3.alfred.language import ActionSpec
from sl3.evaluate.metrics import Rate, plan_accuracy, subtask_match, summarise_by_type
from sl3.evaluate.ood import well_formed
from sl3.alfred.skills import Skill, parse_skill


def test_plan_accuracy_perfect_and_useless() -> None:
    gold = [["Find the apple", "Pick up the apple.", "Go to the fridge", "Put the apple in the fridge."],
            ["Go to the desk lamp", "Turn on the lamp."]]
    perfect = plan_accuracy(gold, gold)
    assert perfect["step"]["rate"] == 1.0 and perfect["step"]["n"] == 6
    assert perfect["plan"]["rate"] == 1.0 and perfect["plan"]["n"] == 2
    useless = plan_accuracy([[], ["dance"]], gold)
    assert useless["step"]["rate"] == 0.0 and useless["plan"]["rate"] == 0.0 and useless["skill_step"]["rate"] == 0.0
    # one wrong step in the first plan, the second plan exact; casing and the full stop do not matter
    half = plan_accuracy([["find the apple.", "Pick up the apple", "Go to the sink basin", "Put the apple in the fridge"],
                          gold[1]], gold)
    assert half["step"]["rate"] == round(5 / 6, 4) and half["step"]["n"] == 6 and (half["plan"]["rate"], half["plan"]["n"]) == (0.5, 2)
    # a paraphrase is not an exact match but is the same skill
    para = plan_accuracy([["Find the apple", "Grab the apple.", "Go to the fridge", "Place the apple in the fridge"]],
                         [gold[0]])
    assert para["step"]["rate"] == 0.5 and para["skill_step"]["rate"] == 1.0 and para["skill_plan"]["rate"] == 1.0


def test_subtask_match_and_summary() -> None:
    a = [ActionSpec("MoveAhead"), ActionSpec("PickupObject", "Apple")]
    assert subtask_match(a, list(a)) and not subtask_match(a[:1], a) and not subtask_match([], a)
    s = summarise_by_type([("PickupObject", True), ("PickupObject", False), ("GotoLocation", False), ("HeatObject", True)])
    def core(r: dict) -> dict:
        return {k: r[k] for k in ("rate", "n")}

    assert core(s["mean"]) == {"rate": 0.5, "n": 4}
    assert core(s["by_type"]["Pick"]) == {"rate": 0.5, "n": 2} and core(s["by_type"]["GoTo"]) == {"rate": 0.0, "n": 1}
    assert list(s["by_type"]) == ["Heat", "Pick", "GoTo"]  # paper column order
    # paper Table 2a's Avg weighs each type equally: (1.0 + 0.5 + 0.0) / 3, not 2 of 4 subtasks
    assert s["type_mean"] == {"rate": 0.5, "types": 3, "n": 4}
    s = summarise_by_type([("PickupObject", True)] * 9 + [("GotoLocation", False)])
    assert s["mean"]["rate"] == 0.9 and s["type_mean"]["rate"] == 0.5
    from sl3.evaluate.tables import SUBTASK_HEADER, subtask_row

    row = subtask_row("m", s)
    assert len(row) == len(SUBTASK_HEADER) and row[1:3] == ["50", "90"]


def test_rate_empty() -> None:
    assert Rate().to_json() == {"rate": None, "n": 0, "ci95": None}


def test_skills() -> None:
    assert parse_skill("Go to the dining table") == Skill("GotoLocation", "DiningTable")
    assert parse_skill("Put the heated apple in the fridge.") == Skill("PutObject", "Apple")
    assert parse_skill("Heat the mug in the microwave.") == Skill("HeatObject", "Mug")
    assert parse_skill("Turn the lamp on.") == Skill("ToggleObject", "DeskLamp")
    assert parse_skill("fly to the moon") is None
    ok, _ = well_formed(["Find the apple", "Pick up the apple"])
    bad, shown = well_formed(["Find the apple", "squash it"])
    assert ok and not bad and shown[1] is None
    assert not well_formed([])[0]
    # runaway decoding parses to a skill but is flagged
    runaway = "open the microwave and place the apple inside" + ", open the apple and" * 6
    ok, shown = well_formed(["Go to the microwave", runaway])
    assert not ok and shown[1].startswith("degenerate: ") and shown[0] == "GotoLocation(Microwave)"
    long_step = "pick up the apple " + " ".join(f"w{i}" for i in range(60))
    assert not well_formed([long_step])[0]
    # the most repetitive kind of real ALFRED step (a trigram 4 times) is fine
    assert well_formed(["put the apple slice in the sink, rinse the apple slice, take the apple slice, "
                        "dry the apple slice"])[0]


@pytest.mark.parametrize("k,n", [(0, 59), (1, 59), (5, 10), (30, 30), (22, 59)])
def test_rates_carry_a_wilson_interval(k: int, n: int) -> None:
    import math

    r = Rate(k, n)
    # the closed form of the Wilson score interval (z = 1.96 for 95%), independent of scipy
    z, p = 1.959963984540054, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo, hi = r.interval()
    assert lo == pytest.approx(max(0.0, centre - half), abs=1e-9) and hi == pytest.approx(min(1.0, centre + half), abs=1e-9)
    assert r.to_json()["ci95"] == [round(lo, 4), round(hi, 4)] and lo <= p <= hi
    assert Rate().to_json() == {"rate": None, "n": 0, "ci95": None}
