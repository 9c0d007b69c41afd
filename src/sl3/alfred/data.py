"""Loaders for ALFRED trajectories: the compact `SPLIT.jsonl.gz` files and floor-plan layouts.

The official `json_2.1.0` tree is read by `sl3.alfred.official`; both produce `sl3.alfred.records`.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import logging
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from sl3.alfred.records import (
    Annotation,
    LowAction,
    ObjectPose,
    Pose,
    Subgoal,
    Trajectory,
    trajectory_from_dict,
)
from sl3.alfred.validate import Problem, check_annotations, check_trajectory
from sl3.errors import DataError

log = logging.getLogger(__name__)

__all__ = [
    "Annotation",
    "Layout",
    "LoadResult",
    "LowAction",
    "ObjectPose",
    "Pose",
    "RawRecord",
    "Subgoal",
    "Trajectory",
    "available_splits",
    "load_constants",
    "load_layout",
    "load_split",
    "read_records",
    "split_digest",
]


@dataclass
class LoadResult:
    """Trajectories that passed validation, and what was left out (by reason) with one line each."""

    trajectories: tuple[Trajectory, ...]
    skipped: Counter[str] = field(default_factory=Counter)
    problems: list[Problem] = field(default_factory=list)
    # (task_id, annotation index) pairs flagged by the annotation_step_count rule.
    flagged_annotations: frozenset[tuple[str, int]] = frozenset()


def available_splits(data_dir: Path) -> list[str]:
    return sorted(p.name[: -len(".jsonl.gz")] for p in Path(data_dir).glob("*.jsonl.gz"))


def split_file(data_dir: Path, split: str) -> Path:
    path = Path(data_dir) / f"{split}.jsonl.gz"
    if not path.exists():
        have = ", ".join(available_splits(Path(data_dir))) or "none"
        raise DataError(f"split {split!r} not found: {path} does not exist (splits in {data_dir}: {have})")
    return path


def split_digest(data_dir: Path | str, split: str) -> str:
    """The identity of a split's trajectories: the first 16 hex digits of the sha256 of SPLIT.jsonl.gz's
    decompressed bytes. The same for a copy of the directory anywhere and for the file compressed again
    (gzip's own header holds a time stamp, so the compressed bytes of equal data may differ), different once
    any trajectory differs. About 0.2 s for the full train split. A damaged file is a DataError naming it."""
    path = split_file(Path(data_dir), split)
    h = hashlib.sha256()
    try:
        with gzip.open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except (EOFError, OSError, zlib.error) as exc:
        raise DataError(f"{path}: cannot be read ({exc}; truncated or damaged?)") from None
    return h.hexdigest()[:16]


# (where, parsed object or None, (rule, detail) when it could not be parsed)
RawRecord = tuple[str, "dict[str, Any] | None", "tuple[str, str] | None"]


def read_records(path: Path) -> Iterator[tuple[int, dict[str, Any] | None, tuple[str, str] | None]]:
    """Yield (line number, parsed object or None, (rule, detail) or None) for each non-blank line.

    Truncated or corrupt gzip files and empty files raise DataError naming the file.
    """
    n = 0
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            for lineno, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                n += 1
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError as exc:
                    yield lineno, None, ("invalid_json", f"{exc.msg} at column {exc.colno}")
                    continue
                if not isinstance(obj, dict):
                    yield lineno, None, ("invalid_json", f"expected a JSON object, got {type(obj).__name__}")
                    continue
                yield lineno, obj, None
    except EOFError as exc:
        raise DataError(f"{path}: truncated gzip file (compressed stream ended early: {exc})") from None
    except (gzip.BadGzipFile, zlib.error, OSError) as exc:
        raise DataError(f"{path}: not a readable gzip file ({exc})") from None
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text ({exc})") from None
    if n == 0:
        raise DataError(f"{path}: empty file (no trajectories)")


def validate_records(records: Iterator[RawRecord], strict: bool = False) -> LoadResult:
    """Turn (where, object, parse error) triples into a LoadResult, applying every validation rule.

    With strict=True the first problem raises DataError (exit code 2 at the CLI).
    """
    kept: list[Trajectory] = []
    skipped: Counter[str] = Counter()
    problems: list[Problem] = []
    flagged: set[tuple[str, int]] = set()

    def report(p: Problem) -> None:
        if strict:
            raise DataError(str(p))
        problems.append(p)
        skipped[p.rule] += 1

    for where, obj, err in records:
        if obj is None:
            rule, detail = err or ("invalid_json", "")
            report(Problem(where, "", rule, detail))
            continue
        task_id = str(obj.get("task_id", ""))
        try:
            traj = trajectory_from_dict(obj)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            detail = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
            report(Problem(where, task_id, "bad_shape", detail))
            continue
        found = check_trajectory(traj, where)
        if found:
            if strict:
                raise DataError(str(found[0]))
            problems.extend(found)
            skipped[found[0].rule] += 1  # a record is counted once, under its first broken rule
            continue
        for ann_idx, p in check_annotations(traj, where):
            if strict:
                raise DataError(str(p))
            problems.append(p)
            skipped[p.rule] += 1
            flagged.add((traj.task_id, ann_idx))
        kept.append(traj)
    return LoadResult(tuple(kept), skipped, problems, frozenset(flagged))


def load_split(
    data_dir: Path | str, split: str, strict: bool = False, limit: int | None = None, verbose: bool = False
) -> LoadResult:
    """Load and validate one split of the compact form (`DATA/SPLIT.jsonl.gz`).

    limit: read only the first `limit` lines (for quick runs and tests).
    """
    path = split_file(Path(data_dir), split)

    def gen() -> Iterator[RawRecord]:
        for lineno, obj, err in read_records(path):
            if limit is not None and lineno > limit:
                break
            yield f"{path}:{lineno}", obj, err

    result = validate_records(gen(), strict=strict)
    if verbose and result.problems:
        for p in result.problems[:20]:
            log.warning("warning: %s", p)
        if len(result.problems) > 20:
            log.warning("warning: ... and %d more", len(result.problems) - 20)
    return result


@dataclass(frozen=True)
class Layout:
    """A floor plan: navigable (x, z) points on the 0.25 m grid, its object classes, its openables."""

    floor_plan: str
    navigable: np.ndarray  # (P, 2) float, (x, z) metres; read-only
    objects: tuple[str, ...]
    openable: dict[str, tuple[float, float, float, float]]  # objectId -> (x, z, rotation, horizon)


@lru_cache(maxsize=256)
def _load_layout_cached(data_dir: str, floor_plan: str) -> Layout:
    base = Path(data_dir) / "layouts"
    npy = base / f"{floor_plan}-layout.npy"
    if not npy.exists():
        raise DataError(f"layout for {floor_plan} not found: {npy} does not exist")
    try:
        nav = np.load(npy)
    except Exception as exc:  # numpy raises several types for bad files  # noqa: BLE001
        raise DataError(f"{npy}: not a readable .npy array ({exc})") from None
    if nav.ndim != 2 or nav.shape[1] != 2:
        raise DataError(f"{npy}: expected an array of shape (P, 2), got {nav.shape}")
    nav = np.asarray(nav, dtype=np.float64)
    nav.setflags(write=False)
    objects: tuple[str, ...] = ()
    openable: dict[str, tuple[float, float, float, float]] = {}
    obj_path = base / f"{floor_plan}-objects.json"
    if obj_path.exists():
        objects = tuple(_read_json(obj_path))
    op_path = base / f"{floor_plan}-openable.json"
    if op_path.exists():
        raw = _read_json(op_path)
        for k, v in raw.items():
            if not (isinstance(v, list) and len(v) == 4):
                raise DataError(f"{op_path}: entry {k!r} must be [x, z, rotation, horizon], got {v!r}")
            openable[k] = (float(v[0]), float(v[1]), float(v[2]), float(v[3]))
    return Layout(floor_plan, nav, objects, openable)


def load_layout(data_dir: Path | str, floor_plan: str) -> Layout:
    return _load_layout_cached(str(data_dir), floor_plan)


def _read_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None


@lru_cache(maxsize=8)
def _load_constants_cached(data_dir: str) -> dict[str, Any]:
    path = Path(data_dir) / "constants.json"
    if not path.exists():
        raise DataError(f"{path} not found: the data directory must contain ALFRED's constants.json")
    return dict(_read_json(path))


def load_constants(data_dir: Path | str) -> dict[str, Any]:
    return _load_constants_cached(str(data_dir))
