"""The official ALFRED tree `json_2.1.0/<split>/<task>/<trial>/traj_data.json`, and conversion to the
compact `SPLIT.jsonl.gz` form that sl3 reads fastest."""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sl3.alfred.data import LoadResult, RawRecord, validate_records
from sl3.errors import DataError
from sl3.io import atomic_write, copy_file, copy_tree, make_dir


def find_json_root(official_dir: Path) -> Path:
    """Accept either the directory that contains `json_2.1.0` or `json_2.1.0` itself."""
    official_dir = Path(official_dir)
    if (official_dir / "json_2.1.0").is_dir():
        return official_dir / "json_2.1.0"
    if official_dir.is_dir() and any(p.is_dir() for p in official_dir.iterdir()):
        return official_dir
    raise DataError(f"{official_dir}: not an ALFRED json_2.1.0 tree (expected <split>/<task>/<trial>/traj_data.json)")


def official_splits(official_dir: Path) -> list[str]:
    root = find_json_root(official_dir)
    return sorted(p.name for p in root.iterdir() if p.is_dir() and any(p.glob("*/*/traj_data.json")))


def compact_from_official(raw: dict[str, Any], path: str, split: str) -> dict[str, Any]:
    """One official traj_data.json as the compact object (images, masks and smooth frames dropped)."""
    plan = raw["plan"]
    high = []
    for h in plan["high_pddl"]:
        da = h["discrete_action"]
        high.append(
            {"high_idx": h["high_idx"], "action": da["action"], "args": list(da.get("args", [])),
             "planner_action": h.get("planner_action", {})}
        )
    low = []
    for a in plan["low_actions"]:
        api = a["api_action"]
        rec: dict[str, Any] = {"high_idx": a["high_idx"], "action": api["action"]}
        if "objectId" in api:
            rec["objectId"] = api["objectId"]
        if "receptacleObjectId" in api:
            rec["receptacleObjectId"] = api["receptacleObjectId"]
        low.append(rec)
    anns = [
        {"task_desc": a["task_desc"], "high_descs": list(a["high_descs"]), "votes": list(a.get("votes", []))}
        for a in raw.get("turk_annotations", {}).get("anns", [])
    ]
    scene = dict(raw["scene"])
    return {
        "path": path,
        "split": split,
        "task_id": raw["task_id"],
        "task_type": raw["task_type"],
        "pddl_params": raw["pddl_params"],
        "scene": {
            "floor_plan": scene["floor_plan"],
            "scene_num": scene["scene_num"],
            "init_action": scene["init_action"],
            "object_poses": scene.get("object_poses", []),
            "object_toggles": scene.get("object_toggles", []),
            "dirty_and_empty": scene.get("dirty_and_empty", False),
            "random_seed": scene.get("random_seed", 0),
        },
        "anns": anns,
        "high_pddl": high,
        "low_actions": low,
    }


def iter_official(official_dir: Path, split: str) -> Iterator[RawRecord]:
    """(where, compact object or None, error) for every trajectory of one split of the official tree."""
    root = find_json_root(Path(official_dir))
    split_dir = root / split
    if not split_dir.is_dir():
        have = ", ".join(official_splits(official_dir)) or "none"
        raise DataError(f"split {split!r} not found under {root} (splits there: {have})")
    files = sorted(split_dir.glob("*/*/traj_data.json"))
    if not files:
        raise DataError(f"{split_dir}: no <task>/<trial>/traj_data.json files")
    for f in files:
        rel = f"json_2.1.0/{f.relative_to(root).as_posix()}"
        try:
            raw = json.loads(f.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            yield str(f), None, ("invalid_json", f"{exc.msg} at line {exc.lineno}")
            continue
        try:
            yield str(f), compact_from_official(raw, rel, split), None
        except (KeyError, TypeError, AttributeError) as exc:
            detail = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
            yield str(f), None, ("bad_shape", detail)


def load_official(official_dir: Path | str, split: str, strict: bool = False) -> LoadResult:
    """Load and validate one split of the official tree into the same records as the compact loader."""

    def gen() -> Iterator[RawRecord]:
        yield from iter_official(Path(official_dir), split)

    return validate_records(gen(), strict=strict)


def convert(official_dir: Path | str, out_dir: Path | str, splits: list[str] | None = None,
            layouts_from: Path | None = None) -> dict[str, int]:
    """Write `OUT/SPLIT.jsonl.gz` for each split of the official tree; returns trajectories per split.

    Every trajectory is written as it is (validation happens when sl3 reads the compact files, so that the
    converted data is the original data). `layouts_from`: a directory with `layouts/` and `constants.json`
    to copy beside the converted splits (ALFRED ships them apart from json_2.1.0).
    """
    out = make_dir(out_dir)
    counts: dict[str, int] = {}
    for split in splits or official_splits(Path(official_dir)):
        n = [0]

        def write(tmp: Path, split: str = split, n: list[int] = n) -> None:
            with gzip.open(tmp, "wt", encoding="utf-8") as f:
                for where, obj, err in iter_official(Path(official_dir), split):
                    if obj is None:
                        rule, detail = err or ("bad_shape", "")
                        raise DataError(f"{where}: {rule}: {detail}")
                    f.write(json.dumps(obj, separators=(",", ":")) + "\n")
                    n[0] += 1

        atomic_write(out / f"{split}.jsonl.gz", write)
        counts[split] = n[0]
    if layouts_from is not None:
        src = Path(layouts_from)
        if (src / "layouts").is_dir():
            copy_tree(src / "layouts", out / "layouts", dirs_exist_ok=True)
        if (src / "constants.json").exists():
            copy_file(src / "constants.json", out / "constants.json")
    return counts
