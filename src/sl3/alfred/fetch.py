"""`sl3 data fetch`: build sl3's compact data directory from ALFRED's own public files.

Two downloads: ALFRED's "Lite" trajectory archive `json_2.1.0.7z` (the URL of askforalfred/alfred's
`data/download_data.sh json`) and the askforalfred/alfred repository at a pinned commit, for `gen/layouts/` and
`gen/constants.py`. Each download resumes where a cut connection left it (HTTP Range) and shows a progress bar;
the result is checked against pinned digests, then converted exactly as `sl3 data convert` converts
(`sl3.alfred.official.convert`), and only the finished directory is renamed into place: a failure at any point
leaves no half-written data directory.

What is pinned: ALFRED publishes no checksum for its archives, and this project's machines have no internet, so
the sha256 of the two archives cannot be pinned here (`Download.sha256` is None; the digest seen is recorded in
the directory's SOURCES.json). What is pinned instead is the content they must yield, measured on the compact
data this project was built on: the number of trajectories of each split, a digest of the converted train and
valid_seen lines, and a digest of the constants.json derived from constants.py (ALFRED's file at the pinned
commit gives that constants.json byte for byte). The layouts are counted, not pinned: the stored copies of
askforalfred/alfred's `gen/layouts/*.json`, at every commit we could read, differ from the layouts of the compact
data here (other object ids and interaction poses; see docs/experiments/2026-12-20-data-fetch.md), so a digest
of ours would reject the real files. A different or damaged archive fails the checks, naming the file.
"""

from __future__ import annotations

import datetime as dt
import gzip
import hashlib
import http.client
import json
import logging
import os
import re
import shutil
import tarfile
import time
import urllib.error
import urllib.request
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sl3.alfred.official import convert
from sl3.alfred.official_constants import write_constants_json
from sl3.errors import DataError, UsageError
from sl3.io import atomic_write_text, copy_file, copy_tree, make_dir, remove_file, remove_tree, sha256_file, storage_errors
from sl3.logs import progress

log = logging.getLogger(__name__)

SPLITS = ("train", "valid_seen", "valid_unseen")
ALFRED_COMMIT = "1dc856cd9a4276d7be23de01d735ddea3906e91b"
_LAYOUT_FILE = re.compile(r"FloorPlan\d+-(layout\.npy|objects\.json|openable\.json)")
_CHUNK = 1 << 16


@dataclass(frozen=True)
class Download:
    """One file to download. `sha256` None: no published checksum (the content pins check it instead)."""

    url: str
    filename: str
    sha256: str | None = None


@dataclass(frozen=True)
class Pins:
    """What the downloads must yield. `trajectories[split]` = (count, sha256 of the split's sorted compact lines,
    or None where this project holds no copy to measure: valid_unseen, the held-out split)."""

    trajectories: dict[str, tuple[int, str | None]]
    layouts: tuple[int, str | None]  # (files, sha256 of "name sha256\n" lines in name order, or None: unknown)
    constants_json: str  # sha256 of the constants.json text


@dataclass(frozen=True)
class Sources:
    trajectories: Download
    repository: Download
    pins: Pins


OFFICIAL = Sources(
    trajectories=Download("https://ai2-vision-alfred.s3-us-west-2.amazonaws.com/json_2.1.0.7z", "json_2.1.0.7z"),
    repository=Download(f"https://codeload.github.com/askforalfred/alfred/tar.gz/{ALFRED_COMMIT}",
                        f"alfred-{ALFRED_COMMIT}.tar.gz"),
    pins=Pins(
        trajectories={
            "train": (6574, "64a6028eb9c593084067239991a1f36c1055608f39db64797ed2b52ee025a08e"),
            "valid_seen": (251, "6cad9b4d69117e1ce30f23193e77237cdac72cada6b7df1a5b9250a3679e9715"),
            "valid_unseen": (255, None),
        },
        # 108 floor plans x (layout.npy, objects.json, openable.json); the digest of the files the compact data
        # here holds is 317d753d..., which the repository's own files are known not to match (see above)
        layouts=(324, None),
        constants_json="ceed4b13e6186f4988205edaf3deeae160e8583c428c498d0c05880a6607e060",
    ),
)


@dataclass
class FetchReport:
    """What `fetch` did, for the CLI's line and --json (and the directory's SOURCES.json)."""

    to: str
    trajectories: dict[str, int] = field(default_factory=dict)
    layouts: int = 0
    layouts_digest: str = ""
    archives: dict[str, dict[str, Any]] = field(default_factory=dict)


def lines_digest(lines: Sequence[str]) -> str:
    """sha256 of the lines (without their newlines) in sorted order: the content of a split, whatever its order."""
    h = hashlib.sha256()
    for line in sorted(lines):
        h.update(line.encode("utf-8") + b"\n")
    return h.hexdigest()


def tree_digest(folder: Path) -> tuple[int, str]:
    files = sorted(p for p in folder.iterdir() if p.is_file())
    h = hashlib.sha256()
    for p in files:
        h.update(f"{p.name} {sha256_file(p)}\n".encode())
    return len(files), h.hexdigest()


def _offline_hint(d: Download) -> str:
    return (f"download {d.url} elsewhere and run `sl3 data fetch --from DIR` with DIR holding {d.filename}")


def download(d: Download, downloads: Path, *, retries: int = 4, timeout: float = 60.0, backoff: float = 1.0) -> Path:
    """`downloads/<filename>`, downloaded unless already there: resumed from `<filename>.part` (HTTP Range) after
    a cut connection, in this call or an earlier one; its sha256 checked when pinned."""
    make_dir(downloads)
    final = downloads / d.filename
    if final.exists() and (d.sha256 is None or sha256_file(final) == d.sha256):
        return final
    part = final.with_name(final.name + ".part")
    failures = 0
    while True:
        have = part.stat().st_size if part.exists() else 0
        headers = {"User-Agent": "sl3-data-fetch", **({"Range": f"bytes={have}-"} if have else {})}
        got = 0
        try:
            with urllib.request.urlopen(urllib.request.Request(d.url, headers=headers), timeout=timeout) as r:
                if have and r.status != 206:  # the server ignored the Range: start again
                    have = 0
                length = r.headers.get("Content-Length")
                total = have + int(length) if length is not None else None
                # a full disk is a StorageError, which the retries below (for the network's OSErrors) let pass
                with storage_errors(part), open(part, "ab" if have else "wb") as f, progress(
                        desc=d.filename, total=total, unit="B", unit_scale=True, leave=False, initial=have) as bar:
                    while chunk := r.read(_CHUNK):
                        f.write(chunk)
                        got += len(chunk)
                        bar.update(len(chunk))
                if total is not None and have + got != total:
                    raise http.client.IncompleteRead(b"", total - have - got)
            break
        except urllib.error.HTTPError as exc:
            if exc.code == 416 and have:  # nothing left after the bytes we have: the .part is whole
                break
            raise DataError(f"could not download {d.url}: HTTP {exc.code} {exc.reason}; {_offline_hint(d)}") from exc
        except (urllib.error.URLError, http.client.HTTPException, OSError) as exc:
            failures = 0 if got else failures + 1  # a try that made progress does not count against the limit
            reason = getattr(exc, "reason", exc)
            if failures > retries:
                raise DataError(f"could not download {d.url} ({reason}); {_offline_hint(d)}") from exc
            if got:
                log.info("download of %s cut after %d bytes (%s); resuming", d.filename, have + got, reason)
            else:
                log.debug("download of %s failed (%s); trying again", d.filename, reason)
            time.sleep(backoff * failures)
    digest = sha256_file(part)
    if d.sha256 is not None and digest != d.sha256:
        remove_file(part)
        raise DataError(f"{d.url}: sha256 {digest} is not the pinned {d.sha256} (a damaged or different file; "
                        "the partial download was removed, run the command again)")
    with storage_errors(final):
        os.replace(part, final)
    return final


def _check_archive(path: Path, d: Download) -> str:
    digest = sha256_file(path)
    if d.sha256 is not None and digest != d.sha256:
        raise DataError(f"{path}: sha256 {digest} is not the pinned {d.sha256} of {d.filename} "
                        "(a damaged or different file)")
    return digest


def _extract_trajectories(archive: Path, splits: Sequence[str], into: Path) -> Path:
    """Extract `json_2.1.0/<split>/<task>/<trial>/traj_data.json` of the splits (py7zr); returns json_2.1.0/."""
    import py7zr

    wanted = re.compile(rf"json_2\.1\.0/({'|'.join(map(re.escape, splits))})/[^/]+/[^/]+/traj_data\.json")
    try:
        with py7zr.SevenZipFile(archive, mode="r") as z:
            names = [n for n in z.getnames() if wanted.fullmatch(n)]
            if not names:
                raise DataError(f"{archive}: no json_2.1.0/<split>/<task>/<trial>/traj_data.json of "
                                f"{', '.join(splits)} (not ALFRED's json_2.1.0 archive?)")
            log.info("extracting %d trajectories from %s", len(names), archive.name)
            with storage_errors(into):  # a full disk: a StorageError, not "not a readable archive" below
                z.extract(path=into, targets=names)
    except (py7zr.Bad7zFile, EOFError, OSError) as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"{archive}: not a readable 7z archive ({exc}); delete it and fetch again") from exc
    return into / "json_2.1.0"


def _extract_repository(archive: Path, into: Path) -> tuple[Path, Path, Path | None]:
    """gen/layouts/*, gen/constants.py and LICENSE of the repository tarball: (layouts dir, constants.py, LICENSE).

    Members are read and written by their base name only, so no path in the archive can write outside `into`."""
    layouts = into / "layouts"
    make_dir(layouts)
    constants = licence = None
    try:
        with tarfile.open(archive, mode="r:*") as tar:
            for m in tar:
                parts = m.name.split("/")
                if not m.isfile() or len(parts) < 2:
                    continue
                rel = "/".join(parts[1:])  # below the archive's top folder, alfred-<commit>/
                if rel.startswith("gen/layouts/") and _LAYOUT_FILE.fullmatch(parts[-1]) and len(parts) == 4:
                    target = layouts / parts[-1]
                elif rel == "gen/constants.py":
                    target = constants = into / "constants.py"
                elif rel == "LICENSE":
                    target = licence = into / "LICENSE"
                else:
                    continue
                src = tar.extractfile(m)
                assert src is not None  # a regular file
                # a full disk: a StorageError, not "not a readable archive" below
                with src, storage_errors(target), open(target, "wb") as f:
                    shutil.copyfileobj(src, f)
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise DataError(f"{archive}: not a readable tar.gz archive ({exc}); delete it and fetch again") from exc
    if constants is None or not any(layouts.iterdir()):
        raise DataError(f"{archive}: no gen/constants.py and gen/layouts/ inside (not the askforalfred/alfred "
                        "repository?)")
    return layouts, constants, licence


def _from_path(from_path: Path | None, d: Download) -> Path | None:
    if from_path is None:
        return None
    candidates = [from_path] if from_path.is_file() else [from_path / d.filename]
    return next((c for c in candidates if c.is_file() and c.name == d.filename), None)


def _verify(tmp: Path, splits: Sequence[str], pins: Pins, report: FetchReport) -> None:
    count, digest = tree_digest(tmp / "layouts")
    want_count, want_digest = pins.layouts
    if count != want_count or (want_digest is not None and digest != want_digest):
        raise DataError(f"gen/layouts: {count} files with digest {digest}, expected {want_count} files"
                        + (f" with digest {want_digest}" if want_digest else "") + " (a different ALFRED commit?)")
    report.layouts = count
    report.layouts_digest = digest
    got = hashlib.sha256((tmp / "constants.json").read_bytes()).hexdigest()
    if got != pins.constants_json:
        raise DataError(f"constants.json derived from gen/constants.py has digest {got}, expected "
                        f"{pins.constants_json} (a different ALFRED commit?)")
    for split in splits:
        with gzip.open(tmp / f"{split}.jsonl.gz", "rt", encoding="utf-8") as f:
            lines = f.read().splitlines()
        want_n, want_digest = pins.trajectories[split]
        if len(lines) != want_n:
            raise DataError(f"json_2.1.0/{split}: {len(lines)} trajectories, expected {want_n} (an incomplete or "
                            "different archive)")
        if want_digest is not None and lines_digest(lines) != want_digest:
            raise DataError(f"json_2.1.0/{split}: the trajectories differ from the pinned content (digest "
                            f"{lines_digest(lines)}, expected {want_digest})")
        report.trajectories[split] = len(lines)


def fetch(to: Path, splits: Sequence[str] = SPLITS, from_path: Path | None = None, downloads: Path | None = None,
          sources: Sources | None = None, force: bool = False) -> FetchReport:
    """Build the compact data directory `to` (see the module's docstring). `from_path`: a folder (or one file)
    holding archives the user already has; what it lacks is downloaded into `downloads`. `sources`: the
    downloads and pins (default OFFICIAL; tests point it at a local server)."""
    sources = sources or OFFICIAL
    bad = [s for s in splits if s not in sources.pins.trajectories]
    if bad or not splits:
        raise UsageError(f"--splits: {', '.join(bad) or 'none given'}; choose from {', '.join(SPLITS)}")
    if from_path is not None and not from_path.exists():
        raise UsageError(f"--from {from_path} does not exist")
    to = to.expanduser()
    if to.exists() and any(to.iterdir()) and not force:
        raise UsageError(f"{to} exists and is not empty; remove it, choose another --to, or pass --force")
    if downloads is None:
        import platformdirs

        downloads = platformdirs.user_cache_path("sl3", appauthor=False) / "downloads"
    make_dir(to.parent)
    tmp = to.parent / f".{to.name}.fetch-{os.getpid()}"
    work = to.parent / f".{to.name}.extract-{os.getpid()}"
    report = FetchReport(to=str(to))
    try:
        for d in (tmp, work):
            remove_tree(d)
        make_dir(tmp)
        archives = {}
        for key, d in (("trajectories", sources.trajectories), ("repository", sources.repository)):
            local = _from_path(from_path, d)
            path = local if local is not None else download(d, downloads)
            archives[key] = path
            report.archives[key] = {"url": d.url, "file": str(path), "sha256": _check_archive(path, d),
                                    "from": "--from" if local is not None else "download"}
        layouts, constants_py, licence = _extract_repository(archives["repository"], work / "repository")
        copy_tree(layouts, tmp / "layouts")
        write_constants_json(constants_py, tmp / "constants.json")
        if licence is not None:
            copy_file(licence, tmp / "LICENSE")
        json_root = _extract_trajectories(archives["trajectories"], splits, work / "trajectories")
        convert(json_root, tmp, list(splits))
        _verify(tmp, splits, sources.pins, report)
        atomic_write_text(tmp / "SOURCES.json", json.dumps(
            {"made_by": "sl3 data fetch", "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
             "alfred_commit": ALFRED_COMMIT, **asdict(report)}, indent=1))
        remove_tree(to)
        with storage_errors(to):
            os.replace(tmp, to)
    finally:
        for d in (tmp, work):
            if d.exists():
                shutil.rmtree(d, ignore_errors=True)
    return report
