"""The learning view (paper §3, §4): demonstrations, the navigation abstraction, and seeded splits.

A demonstration is one (trajectory, annotation) pair, as in the paper (ALFRED train has 21,023): goal text,
step descriptions (or none, when the pair is unannotated), actions, and the gold segmentation (high_idx).
"""

from __future__ import annotations

import hashlib
import json
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sl3.alfred.language import navigation_description
from sl3.alfred.records import LowAction, Trajectory
from sl3.errors import DataError, UsageError


@dataclass(frozen=True)
class Demonstration:
    demo_id: str  # f"{task_id}:{ann_index}"
    trajectory: Trajectory
    ann_index: int
    goal: str
    descriptions: tuple[str, ...]  # navigation-abstracted, one per subgoal (K)
    actions: tuple[LowAction, ...]
    gold_segments: tuple[int, ...]  # high_idx of each action

    @property
    def num_segments(self) -> int:
        return len(self.descriptions)

    @property
    def floor_plan(self) -> str:
        return self.trajectory.scene.floor_plan

    @property
    def gold_boundaries(self) -> tuple[int, ...]:
        """Indices i (0 < i < n) where a new gold segment starts."""
        g = self.gold_segments
        return tuple(i for i in range(1, len(g)) if g[i] != g[i - 1])


def abstract_descriptions(t: Trajectory, high_descs: Sequence[str]) -> tuple[str, ...]:
    """Replace navigation step descriptions by 'Go to the X' / 'Find the X' (paper Appendix E)."""
    out = []
    for sg, desc in zip(t.subgoals, high_descs):
        out.append(navigation_description(sg) if sg.action == "GotoLocation" else " ".join(desc.split()))
    return tuple(out)


def build_demonstrations(trajectories: Iterable[Trajectory]) -> list[Demonstration]:
    """One demonstration per (trajectory, annotation) pair whose step count equals K.

    Pairs with a different count were already reported by the loader (rule annotation_step_count) and are
    left out here.
    """
    demos = []
    for t in trajectories:
        k = t.num_subgoals
        for i, ann in enumerate(t.anns):
            if len(ann.high_descs) != k:
                continue
            demos.append(
                Demonstration(
                    demo_id=f"{t.task_id}:{i}",
                    trajectory=t,
                    ann_index=i,
                    goal=" ".join(ann.task_desc.split()),
                    descriptions=abstract_descriptions(t, ann.high_descs),
                    actions=t.low_actions,
                    gold_segments=t.gold_segments,
                )
            )
    return demos


@dataclass(frozen=True)
class Manifest:
    """A reproducible split of train demonstrations (ids only).

    dev: demonstrations of a seeded set of floor plans held out of training (an unseen-scene dev split,
    used for early stopping and model selection). Of the rest, `fraction` keep their step descriptions
    (annotated); the others keep only their goal text (unannotated).
    """

    seed: int
    fraction: float
    dev_fraction: float
    dev_floor_plans: tuple[str, ...]
    annotated: tuple[str, ...]
    unannotated: tuple[str, ...]
    dev: tuple[str, ...]
    source_digest: str  # hash of all demo ids the manifest was made from

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "fraction": self.fraction,
            "dev_fraction": self.dev_fraction,
            "dev_floor_plans": list(self.dev_floor_plans),
            "annotated": list(self.annotated),
            "unannotated": list(self.unannotated),
            "dev": list(self.dev),
            "source_digest": self.source_digest,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Manifest:
        return cls(
            seed=int(d["seed"]),
            fraction=float(d["fraction"]),
            dev_fraction=float(d["dev_fraction"]),
            dev_floor_plans=tuple(d["dev_floor_plans"]),
            annotated=tuple(d["annotated"]),
            unannotated=tuple(d["unannotated"]),
            dev=tuple(d["dev"]),
            source_digest=str(d["source_digest"]),
        )

    def save(self, path: Path | str) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path | str) -> Manifest:
        try:
            return cls.from_json(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{path}: not a valid split manifest ({exc})") from None


def _digest(ids: Iterable[str]) -> str:
    h = hashlib.sha256()
    for i in sorted(ids):
        h.update(i.encode())
        h.update(b"\n")
    return h.hexdigest()[:16]


def make_manifest(
    demos: Sequence[Demonstration], fraction: float, seed: int = 0, dev_fraction: float = 0.1
) -> Manifest:
    """Seeded split: dev floor plans first (by floor plan, so dev scenes are unseen in training), then the
    annotated fraction of the remaining (trajectory, annotation) pairs.

    fraction in [0.01, 1.0]; at least one annotated demonstration is always kept.
    """
    if not 0.01 <= fraction <= 1.0:
        raise UsageError(f"annotated fraction must be in [0.01, 1.0], got {fraction}")
    if not 0.0 <= dev_fraction < 1.0:
        raise UsageError(f"dev fraction must be in [0, 1), got {dev_fraction}")
    rng = random.Random(seed)
    plans = sorted({d.floor_plan for d in demos}, key=lambda p: (len(p), p))
    n_dev = round(dev_fraction * len(plans))
    if dev_fraction > 0 and len(plans) > 1:
        n_dev = max(1, min(n_dev, len(plans) - 1))
    dev_plans = tuple(sorted(rng.sample(plans, n_dev)))
    dev_set = set(dev_plans)
    dev = [d.demo_id for d in demos if d.floor_plan in dev_set]
    rest = [d.demo_id for d in demos if d.floor_plan not in dev_set]
    order = sorted(rest)
    rng.shuffle(order)
    n_ann = max(1, round(fraction * len(order))) if order else 0
    annotated = tuple(sorted(order[:n_ann]))
    unannotated = tuple(sorted(order[n_ann:]))
    return Manifest(
        seed=seed,
        fraction=fraction,
        dev_fraction=dev_fraction,
        dev_floor_plans=dev_plans,
        annotated=annotated,
        unannotated=unannotated,
        dev=tuple(sorted(dev)),
        source_digest=_digest(d.demo_id for d in demos),
    )


def check_manifest(manifest: Manifest, demos: Sequence[Demonstration]) -> None:
    """The manifest must have been made from exactly these demonstrations."""
    if manifest.source_digest != _digest(d.demo_id for d in demos):
        raise DataError(
            "split manifest does not match the demonstrations loaded (different data, split or limit); "
            "make a new manifest or load the same data"
        )
