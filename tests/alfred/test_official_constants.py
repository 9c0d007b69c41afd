"""ALFRED's constants.py read by parsing, never by running: each construct ALFRED uses, what must be skipped,
and the errors that name the file and the name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.alfred.official_constants import REQUIRED, constants_from_source, constants_json_text
from sl3.errors import DataError
from tests.alfred.official_archives import constants_py_from_json

BASE = {k: 0 for k in REQUIRED}


def source(body: str) -> str:
    """`body` after an assignment of every required name, so a snippet can overwrite the ones it tests."""
    return "\n".join(f"{k} = 0" for k in REQUIRED) + "\n" + body


def test_alfred_constructs() -> None:
    got = constants_from_source(source("""
TRAIN = list(range(7, 10))
TRAIN.extend(list(range(207, 209)))
SCENE_TYPE = {"Kitchen": range(1, 4), "Bath": TRAIN}
RECEPTACLES = {'Sink', 'Bowl', 'Bowl'}
OBJECTS = ['Zebra', 'Apple']
OBJECTS_SINGULAR = ['sidetable'
    'teddybear', 'apple']
LOWER = {o.lower(): o for o in OBJECTS}
OBJECTS_PLURAL = [LOWER[k] + 's' for k in sorted(LOWER)]
VAL_RECEPTACLE_OBJECTS = {'TableTop': {'Mug', 'Apple'}, 'Sink': {'Cup'}}
VAL_RECEPTACLE_OBJECTS['DiningTable'] = VAL_RECEPTACLE_OBJECTS['TableTop']
del VAL_RECEPTACLE_OBJECTS['TableTop']
MOVABLE_RECEPTACLES = ['Bowl', 'Pot']
GOALS_VALID = {'g': {'B', 'A'}}
AGENT_STEP_SIZE = 0.25
HORIZON_GRANULARITY = -15
"""))
    assert got["SCENE_TYPE"] == {"Kitchen": [1, 2, 3], "Bath": [7, 8, 9, 207, 208]}
    assert got["RECEPTACLES"] == ["Bowl", "Sink"]  # a set: sorted, duplicates gone
    assert got["OBJECTS"] == ["Zebra", "Apple"]  # a list keeps its order
    assert got["OBJECTS_SINGULAR"] == ["sidetableteddybear", "apple"]  # ALFRED's missing comma, as Python reads it
    assert got["OBJECTS_PLURAL"] == ["Apples", "Zebras"]
    assert got["VAL_RECEPTACLE_OBJECTS"] == {"Sink": ["Cup"], "DiningTable": ["Apple", "Mug"]}
    assert got["MOVABLE_RECEPTACLES"] == ["Bowl", "Pot"] and got["GOALS_VALID"] == {"g": ["A", "B"]}
    assert got["AGENT_STEP_SIZE"] == 0.25 and got["HORIZON_GRANULARITY"] == -15


def test_code_is_never_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    text = source("""
import os
os.system('touch PWNED')
__import__('os').system('touch PWNED2')
F = open('PWNED3', 'w')
GOALS = [exec('open("PWNED4", "w")')]
def f():
    open('PWNED5', 'w')
GOALS = ['a']
""")
    got = constants_from_source(text)
    assert got["GOALS"] == ["a"]  # the later plain assignment
    # a name bound by a statement that needs code is unknown afterwards, not left at its earlier value
    with pytest.raises(DataError, match="cannot read VISIBILITY_DISTANCE"):
        constants_from_source(text + "VISIBILITY_DISTANCE = eval('1.5')\n")
    assert list(tmp_path.iterdir()) == []


def test_a_required_name_that_needs_code_is_an_error_naming_file_and_name() -> None:
    text = "\n".join(f"{k} = 0" for k in REQUIRED if k != "OBJECTS") + "\nOBJECTS = load_objects()\n"
    with pytest.raises(DataError, match=r"gen/constants.py: cannot read OBJECTS from the file without running it"):
        constants_from_source(text, "gen/constants.py")
    with pytest.raises(DataError, match=r"x.py: not Python .* at line 1"):
        constants_from_source("OBJECTS = [", "x.py")


def test_a_failed_in_place_edit_leaves_its_object_unknown() -> None:
    text = source("OBJECTS = ['a']\nOBJECTS.extend(unknown_list)\n")
    with pytest.raises(DataError, match="OBJECTS"):
        constants_from_source(text)


def test_round_trip_of_the_fixture_constants(data_dir: Path) -> None:
    """A constants.py in ALFRED's style that holds the fixture's constants gives back constants.json byte for
    byte (the real ALFRED file, read the same way, gave the compact data's file: docs/experiments)."""
    want = (data_dir / "constants.json").read_text()
    got = constants_json_text(constants_from_source(constants_py_from_json(json.loads(want))))
    assert got == want
