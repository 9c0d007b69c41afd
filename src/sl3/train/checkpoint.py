"""The run directory and atomic checkpoints, so that a killed run resumes from its last phase.

RUN/
  config.json            the resolved TrainConfig
  manifest.json          the annotated / unannotated / dev split (sl3.train.manifest.Manifest)
  state.json             completed phases, in order (written last, atomically, after each phase)
  metrics.jsonl          one JSON object per phase and per epoch
  segmentations/it{t}.jsonl   segmentation and labels of every demonstration after iteration t
  models/{controller,executor,proposal}/   the latest weights (save_pretrained), replaced atomically
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sl3.errors import UsageError
from sl3.io import atomic_write_text


@dataclass
class RunState:
    done: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, run_dir: Path) -> "RunState":
        p = run_dir / "state.json"
        if not p.exists():
            return cls()
        try:
            d = json.loads(p.read_text())
            return cls(list(d["done"]), dict(d.get("extra", {})))
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise UsageError(f"{p}: corrupt run state ({exc}); remove it to start the run again") from None

    def save(self, run_dir: Path) -> None:
        atomic_write_text(run_dir / "state.json", json.dumps({"done": self.done, "extra": self.extra}, indent=1))


class MetricsLog:
    """Append-only JSON lines; each record gets the wall time since the run started."""

    def __init__(self, path: Path, enabled: bool = True):
        self.path = path
        self.enabled = enabled
        self.t0 = time.time()

    def log(self, **record: Any) -> None:
        if not self.enabled:
            return
        record = {"time_s": round(time.time() - self.t0, 2), **record}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
    p = Path(run_dir) / "metrics.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
