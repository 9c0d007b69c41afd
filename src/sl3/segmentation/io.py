"""The segmentations file: JSON lines, an optional header line, then one demonstration a line
(docs/CONVENTIONS.md).

    {"sl3_segmentation": 1, "split": str, "data": {"path": str, "id": str} | null}      (header, first line)
    {"demo_id": str, "n_actions": int, "boundaries": [i, ...], "labels": [str, ...] | null,
     "method": "hmm" | "gold" | "dp" | "boundary_model"}

`boundaries` are the sorted action indices 0 < i < n_actions where a new segment starts; `labels`,
when known, has one string per segment (len(boundaries) + 1). A path ending in .gz is gzip-compressed.

The header (`SegmentationsHeader`, format version 1) says which split of which data the demonstrations come
from: `split` its name, `data.path` the data directory they were read from and `data.id` a digest of the split's
content that the domain defines (ALFRED: `sl3.alfred.data.split_digest`), so that a reader can tell whether
the data it holds now is the data the file was made from; `data` is null where the writer's domain names no
digest. It is the first non-blank line and is told from a record by its "sl3_segmentation" key. A file
without one (written before the header existed) is still read: its split is `DEFAULT_SPLIT`, the only split
such files were made from by default. The readers of records (`iter_segmentations`, `read_segmentations`)
skip the header; `read_header` reads it.
"""

from __future__ import annotations

import gzip
import itertools
import json
import zlib
from collections.abc import Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from sl3.errors import DataError
from sl3.io import atomic_write

METHODS = ("hmm", "gold", "dp", "boundary_model")
_KEYS = ("demo_id", "n_actions", "boundaries", "labels", "method")
HEADER_KEY = "sl3_segmentation"  # a record never has it: the key that tells the header from a record
FORMAT_VERSION = 1
_HEADER_KEYS = (HEADER_KEY, "split", "data")
DEFAULT_SPLIT = "train"  # the split of a file without a header


@dataclass(frozen=True)
class DataSource:
    """Where a split's demonstrations were read from (`path`) and a digest of their content (`id`; the domain
    defines it, and equal ids mean the same demonstrations wherever the directory lies)."""

    path: str
    id: str

    def to_json(self) -> dict[str, str]:
        return {"path": self.path, "id": self.id}


@dataclass(frozen=True)
class SegmentationsHeader:
    """The first line of a segmentations file: the split the demonstrations come from, and its data."""

    split: str
    data: DataSource | None = None

    def to_json(self) -> dict[str, Any]:
        return {HEADER_KEY: FORMAT_VERSION, "split": self.split,
                "data": self.data.to_json() if self.data is not None else None}


def is_header(obj: object) -> bool:
    """Whether a parsed line is meant as the header (it may still break the header's rules)."""
    return isinstance(obj, dict) and HEADER_KEY in obj


def _header_problem(obj: dict) -> str | None:
    """The first rule of the header that `obj` (a dict with HEADER_KEY) breaks, or None."""
    version = obj[HEADER_KEY]
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        return f'header: "{HEADER_KEY}" must be the format version {FORMAT_VERSION}, got {version!r}'
    if version > FORMAT_VERSION:
        return (f"header: format version {version} is newer than this sl3 reads ({FORMAT_VERSION}); "
                "upgrade sl3 to read the file")
    extra = sorted(set(obj) - set(_HEADER_KEYS))
    if extra:
        return f"header: unknown key(s) {extra}"
    split = obj.get("split")
    if not isinstance(split, str) or not split:
        return f'header: "split" must be a non-empty string, got {split!r}'
    data = obj.get("data")
    if data is not None:
        if not isinstance(data, dict) or set(data) != {"path", "id"}:
            return 'header: "data" must be null or {"path": str, "id": str}'
        if not isinstance(data["path"], str) or not isinstance(data["id"], str) or not data["id"]:
            return 'header: "data" must have a string "path" and a non-empty string "id"'
    return None


def _header_from(obj: dict) -> SegmentationsHeader:
    data = obj.get("data")
    return SegmentationsHeader(obj["split"], DataSource(data["path"], data["id"]) if data is not None else None)


@dataclass(frozen=True)
class Segmentation:
    """One demonstration's segmentation (see the module docstring for the rules)."""

    demo_id: str
    n_actions: int
    boundaries: tuple[int, ...]
    labels: tuple[str, ...] | None
    method: str

    @property
    def num_segments(self) -> int:
        return len(self.boundaries) + 1

    def segments(self) -> list[tuple[int, int]]:
        """(start, stop) action ranges of the segments, in order."""
        edges = [0, *self.boundaries, self.n_actions]
        return list(itertools.pairwise(edges))

    def to_json(self) -> dict:
        return {
            "demo_id": self.demo_id,
            "n_actions": self.n_actions,
            "boundaries": list(self.boundaries),
            "labels": list(self.labels) if self.labels is not None else None,
            "method": self.method,
        }


def _problem(obj: object) -> str | None:
    """The first rule `obj` breaks, or None when it is a valid segmentation record."""
    if not isinstance(obj, dict):
        return "a line must be a JSON object"
    missing = [k for k in _KEYS if k not in obj]
    if missing:
        return f"missing key(s) {missing}"
    extra = sorted(set(obj) - set(_KEYS))
    if extra:
        return f"unknown key(s) {extra}"
    if not isinstance(obj["demo_id"], str) or not obj["demo_id"]:
        return "demo_id must be a non-empty string"
    n = obj["n_actions"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        return f"n_actions must be an integer >= 1, got {n!r}"
    b = obj["boundaries"]
    if not isinstance(b, list) or any(not isinstance(i, int) or isinstance(i, bool) for i in b):
        return "boundaries must be a list of integers"
    if any(not 0 < i < n for i in b):
        return f"boundaries must lie in 0 < i < n_actions={n}, got {b}"
    if any(x >= y for x, y in itertools.pairwise(b)):
        return f"boundaries must be strictly increasing, got {b}"
    labels = obj["labels"]
    if labels is not None:
        if not isinstance(labels, list) or any(not isinstance(s, str) for s in labels):
            return "labels must be null or a list of strings"
        if len(labels) != len(b) + 1:
            return f"labels must have one string per segment ({len(b) + 1}), got {len(labels)}"
    if obj["method"] not in METHODS:
        return f"method must be one of {list(METHODS)}, got {obj['method']!r}"
    return None


def validate(seg: Segmentation) -> None:
    """Raise ValueError if `seg` breaks a rule of the file format."""
    problem = _problem(seg.to_json())
    if problem:
        raise ValueError(f"segmentation {seg.demo_id!r}: {problem}")


def _open(path: Path, mode: str, gz: bool | None = None) -> IO[str]:
    if path.suffix == ".gz" if gz is None else gz:
        return gzip.open(path, mode + "t", encoding="utf-8")  # type: ignore[return-value]
    return open(path, mode, encoding="utf-8")


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of a segmentations file; bytes that are not UTF-8 text, or a damaged or truncated
    gzip stream, are a DataError naming the file (and the line where known)."""
    lineno = 0
    try:
        with _open(path, "r") as f:
            for lineno, line in enumerate(f, start=1):  # noqa: B007 - lineno names the line of an error
                yield lineno, line
    except UnicodeDecodeError:
        raise DataError(f"{path}:{lineno + 1}: not UTF-8 text (damaged bytes)") from None
    except (EOFError, OSError, zlib.error) as exc:
        raise DataError(f"{path}: cannot be read ({exc}; truncated or damaged?)") from None


def _parsed(path: Path) -> Iterator[tuple[int, object]]:
    """(line number, parsed JSON) of the non-blank lines; DataError names the file and line of bad JSON."""
    if not path.exists():
        raise DataError(f"{path}: no such segmentations file")
    for lineno, line in _lines(path):
        if not line.strip():
            continue
        try:
            yield lineno, json.loads(line)
        except json.JSONDecodeError as exc:
            raise DataError(f"{path}:{lineno}: not valid JSON ({exc.msg})") from None


def read_header(path: str | Path) -> SegmentationsHeader | None:
    """The file's header, or None for a file without one (see the module docstring: its split is
    DEFAULT_SPLIT). Reads the first non-blank line only; a header that breaks a rule is a DataError naming
    the file and line, and so is a missing file."""
    path = Path(path)
    with closing(_parsed(path)) as lines:  # closes the file at once: only its first line is read
        for lineno, obj in lines:
            if not is_header(obj):
                return None
            assert isinstance(obj, dict)
            problem = _header_problem(obj)
            if problem:
                raise DataError(f"{path}:{lineno}: {problem}")
            return _header_from(obj)
    return None


def iter_segmentations(path: str | Path) -> Iterator[Segmentation]:
    """Read records one by one (the header, if any, is checked and skipped); DataError names the file, the
    line number and the rule broken."""
    path = Path(path)
    seen: dict[str, int] = {}
    first = True
    for lineno, obj in _parsed(path):
        if is_header(obj):
            assert isinstance(obj, dict)
            if not first:
                raise DataError(f'{path}:{lineno}: a header line ("{HEADER_KEY}") may only be the first line')
            problem = _header_problem(obj)
            if problem:
                raise DataError(f"{path}:{lineno}: {problem}")
            first = False
            continue
        first = False
        problem = _problem(obj)
        if problem:
            raise DataError(f"{path}:{lineno}: {problem}")
        assert isinstance(obj, dict)
        if obj["demo_id"] in seen:
            raise DataError(
                f"{path}:{lineno}: duplicate demo_id {obj['demo_id']!r} (first on line {seen[obj['demo_id']]})"
            )
        seen[obj["demo_id"]] = lineno
        yield _from_record(obj)


def _from_record(obj: dict) -> Segmentation:
    return Segmentation(
        demo_id=obj["demo_id"],
        n_actions=obj["n_actions"],
        boundaries=tuple(obj["boundaries"]),
        labels=tuple(obj["labels"]) if obj["labels"] is not None else None,
        method=obj["method"],
    )


def segmentation_from_json(obj: object) -> Segmentation:
    """The inverse of `Segmentation.to_json`; ValueError naming the rule when `obj` is not a valid record."""
    problem = _problem(obj)
    if problem:
        raise ValueError(f"not a segmentation record: {problem}")
    assert isinstance(obj, dict)
    return _from_record(obj)


def read_segmentations(path: str | Path) -> list[Segmentation]:
    """All records of a segmentations file, in file order (see `iter_segmentations`)."""
    return list(iter_segmentations(path))


def write_segmentations(path: str | Path, segmentations: Iterable[Segmentation],
                        header: SegmentationsHeader | None = None) -> int:
    """Write `header` (when given) and the records (validated first; ValueError on a bad one), one JSON object
    a line. Returns the count of records."""
    path = Path(path)
    if header is not None:
        problem = _header_problem(header.to_json())
        if problem:
            raise ValueError(problem)
    count = 0
    seen: set[str] = set()

    def write(tmp: Path) -> None:
        nonlocal count
        with _open(tmp, "w", gz=path.suffix == ".gz") as f:
            if header is not None:
                f.write(json.dumps(header.to_json()) + "\n")
            for seg in segmentations:
                validate(seg)
                if seg.demo_id in seen:
                    raise ValueError(f"duplicate demo_id {seg.demo_id!r}")
                seen.add(seg.demo_id)
                f.write(json.dumps(seg.to_json()) + "\n")
                count += 1

    atomic_write(path, write)  # never a half-written file under the final name
    return count
