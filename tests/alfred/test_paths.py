"""Where data is found: --data, then $SL3_DATA, then ../shared/data/alfred when present, then the user data
directory; an explicit choice that does not exist is an error naming it; `sl3 data where` says which and why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.alfred import paths
from sl3.alfred.paths import find_data_dir, resolve_data_dir
from sl3.cli import main
from sl3.errors import DataError


@pytest.fixture
def places(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Path]:
    """Four candidate directories, none existing yet; the user data directory under a temporary XDG_DATA_HOME."""
    got = {k: tmp_path / k for k in ("arg", "env", "shared")}
    monkeypatch.setattr(paths, "default_data_dir", lambda: got["shared"])
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv(paths.ENV_VAR, raising=False)
    got["user"] = tmp_path / "xdg" / "sl3" / "alfred"
    assert paths.user_data_dir() == got["user"]
    return got


def test_the_order(places: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    assert find_data_dir(None) is None
    places["user"].mkdir(parents=True)
    assert resolve_data_dir(None) == places["user"]
    places["shared"].mkdir()
    assert resolve_data_dir(None) == places["shared"]
    places["env"].mkdir()
    monkeypatch.setenv(paths.ENV_VAR, str(places["env"]))
    assert find_data_dir(None) == paths.DataLocation(places["env"], "$SL3_DATA")
    places["arg"].mkdir()
    assert find_data_dir(str(places["arg"])) == paths.DataLocation(places["arg"], "--data")


def test_an_explicit_choice_that_does_not_exist_is_an_error_not_a_fallback(places: dict[str, Path],
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    places["shared"].mkdir()
    monkeypatch.setenv(paths.ENV_VAR, str(places["env"]))
    with pytest.raises(DataError, match=rf"{places['env']} \(from \$SL3_DATA\) does not exist.*sl3 data fetch"):
        resolve_data_dir(None)
    with pytest.raises(DataError, match=r"\(from --data\) does not exist"):
        resolve_data_dir(str(places["arg"]))
    places["arg"].write_text("a file")
    with pytest.raises(DataError, match="is not a directory"):
        resolve_data_dir(str(places["arg"]))


def test_nothing_found_names_every_place_and_fetch(places: dict[str, Path]) -> None:
    with pytest.raises(DataError) as err:
        resolve_data_dir(None)
    msg = str(err.value)
    assert str(places["shared"]) in msg and str(places["user"]) in msg and "`sl3 data fetch`" in msg
    assert "\n" not in msg


def test_data_where(places: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "where"]) == 1
    assert "no data directory found: run `sl3 data fetch`" in capsys.readouterr().out
    places["user"].mkdir(parents=True)
    assert main(["data", "where", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["data"] == str(places["user"]) and "user data directory" in res["why"]
    assert [x["exists"] for x in res["looked"]] == [False, True]
    assert main(["data", "where", "--data", str(places["arg"])]) == 1
    assert f"{places['arg']} (from --data) does not exist" in capsys.readouterr().out
