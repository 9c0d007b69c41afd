"""`sl3 data fetch` for real, against a local HTTP server on 127.0.0.1 serving archives with ALFRED's layout made
here from the fixture: download, resume after a cut connection, a server that ignores Range, a checksum mismatch,
offline, --from, content pins, and no half-written data directory after any failure."""

from __future__ import annotations

import json
import socket
from dataclasses import replace
from pathlib import Path

import pytest

from sl3.alfred import fetch as fetch_mod
from sl3.alfred.data import load_split
from sl3.alfred.fetch import Download, Pins, Sources, download, fetch, lines_digest, tree_digest
from sl3.cli import main
from sl3.errors import DataError, UsageError
from tests.alfred.official_archives import (
    FileServer,
    compact_lines,
    constants_py_from_json,
    sha256,
    write_repository_archive,
    write_trajectory_archive,
)

COMMIT = "0" * 40


@pytest.fixture(scope="module")
def archives(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The two archives (bytes) and the pins they satisfy: 12 train and 4 valid_seen fixture trajectories, the
    fixture's layouts, and a constants.py that yields the fixture's constants.json."""
    root = tmp_path_factory.mktemp("archives")
    train, valid = compact_lines(data_dir, "train")[:12], compact_lines(data_dir, "valid_seen")[:4]
    traj = write_trajectory_archive(root / "json_2.1.0.7z", {"train": train, "valid_seen": valid},
                                    extra={"json_2.1.0/train/README.txt": b"not a trajectory"})
    constants = json.loads((data_dir / "constants.json").read_text())
    repo = write_repository_archive(root / f"alfred-{COMMIT}.tar.gz", COMMIT, data_dir / "layouts",
                                    constants_py_from_json(constants))
    pins = Pins(trajectories={"train": (12, lines_digest(train)), "valid_seen": (4, lines_digest(valid)),
                              "valid_unseen": (0, None)},
                layouts=tree_digest(data_dir / "layouts"),
                constants_json=sha256((data_dir / "constants.json").read_bytes()))
    return {"traj": traj.read_bytes(), "repo": repo.read_bytes(), "pins": pins, "train": train, "valid": valid,
            "dir": root}


def sources_for(base: str, archives: dict, traj_sha: str | None = None) -> Sources:
    return Sources(trajectories=Download(f"{base}/json_2.1.0.7z", "json_2.1.0.7z", traj_sha),
                   repository=Download(f"{base}/alfred.tar.gz", f"alfred-{COMMIT}.tar.gz", sha256(archives["repo"])),
                   pins=archives["pins"])


def serve(archives: dict, **kw) -> FileServer:
    return FileServer({"/json_2.1.0.7z": archives["traj"], "/alfred.tar.gz": archives["repo"]}, **kw)


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def no_leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".fetch-" in p.name or ".extract-" in p.name)


def test_fetch_downloads_and_builds_what_convert_builds(archives: dict, data_dir: Path, tmp_path: Path) -> None:
    with serve(archives) as srv:
        report = fetch(tmp_path / "alfred", ["train", "valid_seen"], downloads=tmp_path / "dl",
                       sources=sources_for(srv.url, archives, sha256(archives["traj"])))
    out = tmp_path / "alfred"
    assert report.trajectories == {"train": 12, "valid_seen": 4}
    assert compact_lines(out, "train") == archives["train"]  # byte for byte the compact lines, in path order
    assert compact_lines(out, "valid_seen") == archives["valid"]
    assert (out / "constants.json").read_bytes() == (data_dir / "constants.json").read_bytes()
    assert sorted(p.name for p in (out / "layouts").iterdir()) == sorted(p.name for p in (data_dir / "layouts").iterdir())
    assert (out / "LICENSE").read_text() == "MIT License\n"
    sources = json.loads((out / "SOURCES.json").read_text())
    assert sources["archives"]["trajectories"]["sha256"] == sha256(archives["traj"])
    assert len(load_split(out, "train").trajectories) == 12
    assert no_leftovers(tmp_path) == []
    assert not any(p.suffix == ".part" for p in (tmp_path / "dl").iterdir())


def test_download_resumes_after_a_cut_connection(archives: dict, tmp_path: Path) -> None:
    cut = len(archives["traj"]) // 3
    with serve(archives, cut_first={"/json_2.1.0.7z": cut}) as srv:
        d = Download(f"{srv.url}/json_2.1.0.7z", "json_2.1.0.7z", sha256(archives["traj"]))
        path = download(d, tmp_path, backoff=0.0)
        ranges = [r for p, r in srv.requests if p == "/json_2.1.0.7z"]
    assert path.read_bytes() == archives["traj"]
    assert ranges == [None, f"bytes={cut}-"]


def test_a_part_left_by_an_earlier_run_is_resumed(archives: dict, tmp_path: Path) -> None:
    (tmp_path / "json_2.1.0.7z.part").write_bytes(archives["traj"][:1000])
    with serve(archives) as srv:
        path = download(Download(f"{srv.url}/json_2.1.0.7z", "json_2.1.0.7z", sha256(archives["traj"])), tmp_path)
        assert srv.requests == [("/json_2.1.0.7z", "bytes=1000-")]
    assert path.read_bytes() == archives["traj"]


def test_a_server_that_ignores_range_restarts_the_file(archives: dict, tmp_path: Path) -> None:
    (tmp_path / "json_2.1.0.7z.part").write_bytes(b"x" * 500)  # even a wrong prefix is replaced
    with serve(archives, ignore_range=True) as srv:
        path = download(Download(f"{srv.url}/json_2.1.0.7z", "json_2.1.0.7z", sha256(archives["traj"])), tmp_path)
    assert path.read_bytes() == archives["traj"]


def test_checksum_mismatch_is_one_error_and_leaves_nothing(archives: dict, tmp_path: Path) -> None:
    with serve(archives) as srv:
        with pytest.raises(DataError, match=r"sha256 [0-9a-f]{64} is not the pinned f{64}"):
            fetch(tmp_path / "alfred", ["train"], downloads=tmp_path / "dl",
                  sources=sources_for(srv.url, archives, "f" * 64))
    assert not (tmp_path / "alfred").exists()
    assert no_leftovers(tmp_path) == []
    assert list((tmp_path / "dl").iterdir()) == []  # the bad file is not kept as a .part to resume from


def test_offline_exits_2_with_one_line_naming_the_url_and_from(archives: dict, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    base = f"http://127.0.0.1:{closed_port()}"
    monkeypatch.setattr(fetch_mod, "OFFICIAL", sources_for(base, archives))
    monkeypatch.setattr(fetch_mod.time, "sleep", lambda s: None)
    rc = main(["data", "fetch", "--to", str(tmp_path / "alfred"), "--downloads", str(tmp_path / "dl")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and f"{base}/json_2.1.0.7z" in err[0] and "--from" in err[0], err
    assert not (tmp_path / "alfred").exists() and no_leftovers(tmp_path) == []


def test_from_uses_local_archives_without_network(archives: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    base = f"http://127.0.0.1:{closed_port()}"  # nothing listens: any download would fail
    monkeypatch.setattr(fetch_mod, "OFFICIAL", sources_for(base, archives))
    rc = main(["data", "fetch", "--to", str(tmp_path / "alfred"), "--splits", "train,valid_seen",
               "--from", str(archives["dir"]), "--downloads", str(tmp_path / "dl"), "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["trajectories"] == {"train": 12, "valid_seen": 4}
    assert main(["data", "stats", "--data", str(tmp_path / "alfred"), "--split", "train", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trajectories"] == 12


def test_content_pins_catch_a_different_archive(archives: dict, tmp_path: Path) -> None:
    pins = replace(archives["pins"], trajectories={**archives["pins"].trajectories, "train": (13, None)})
    src = replace(sources_for("http://127.0.0.1:1", archives), pins=pins)
    with pytest.raises(DataError, match=r"json_2.1.0/train: 12 trajectories, expected 13"):
        fetch(tmp_path / "alfred", ["train"], from_path=archives["dir"], sources=src)
    assert not (tmp_path / "alfred").exists() and no_leftovers(tmp_path) == []
    pins = replace(archives["pins"], layouts=(1, "0" * 64))
    with pytest.raises(DataError, match="gen/layouts"):
        fetch(tmp_path / "alfred", ["train"], from_path=archives["dir"], sources=replace(src, pins=pins))


def test_a_damaged_archive_names_the_file(archives: dict, tmp_path: Path) -> None:
    (tmp_path / "from").mkdir()
    (tmp_path / "from" / "json_2.1.0.7z").write_bytes(archives["traj"][: len(archives["traj"]) // 2])
    (tmp_path / "from" / f"alfred-{COMMIT}.tar.gz").write_bytes(archives["repo"])
    with pytest.raises(DataError, match=r"json_2.1.0.7z: not a readable 7z archive"):
        fetch(tmp_path / "alfred", ["train"], from_path=tmp_path / "from", sources=sources_for("http://x", archives))
    assert not (tmp_path / "alfred").exists() and no_leftovers(tmp_path) == []


def test_an_existing_directory_is_kept_unless_forced(archives: dict, tmp_path: Path) -> None:
    (tmp_path / "alfred").mkdir()
    (tmp_path / "alfred" / "mine.txt").write_text("keep")
    src = sources_for("http://127.0.0.1:1", archives)
    with pytest.raises(UsageError, match="exists and is not empty"):
        fetch(tmp_path / "alfred", ["train"], from_path=archives["dir"], sources=src)
    assert (tmp_path / "alfred" / "mine.txt").exists()
    fetch(tmp_path / "alfred", ["train"], from_path=archives["dir"], sources=src, force=True)
    assert not (tmp_path / "alfred" / "mine.txt").exists()
    with pytest.raises(UsageError, match="--splits"):
        fetch(tmp_path / "x", ["test_seen"], sources=src)
