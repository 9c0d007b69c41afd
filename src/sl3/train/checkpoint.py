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

from sl3.errors import DataError, UsageError
from sl3.io import atomic_write_text


@dataclass
class RunState:
    done: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, run_dir: Path) -> "RunState":
        """The completed phases; UsageError naming state.json and what to do when it is damaged."""
        p = Path(run_dir) / "state.json"
        if not p.exists():
            return cls()
        fix = f"delete it and re-run `sl3 train --resume {run_dir}` (the run restarts from its first phase)"
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except UnicodeDecodeError:
            raise UsageError(f"{p}: corrupt run state (not text); {fix}") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"{p}: corrupt run state ({exc}); {fix}") from None
        if not isinstance(d, dict) or not isinstance(d.get("done"), list):
            raise UsageError(f"{p}: corrupt run state (expected an object with a \"done\" list); {fix}")
        if not all(isinstance(x, str) for x in d["done"]) or len(set(d["done"])) != len(d["done"]):
            raise UsageError(f"{p}: corrupt run state (\"done\" must list distinct phase names); {fix}")
        if not isinstance(d.get("extra", {}), dict):
            raise UsageError(f"{p}: corrupt run state (\"extra\" must be an object); {fix}")
        return cls(list(d["done"]), dict(d.get("extra", {})))

    def save(self, run_dir: Path) -> None:
        atomic_write_text(run_dir / "state.json", json.dumps({"done": self.done, "extra": self.extra}, indent=1))


class MetricsLog:
    """Append-only JSON lines; each record gets the wall time since the run started. A torn last line (the
    run was killed while writing it) is dropped before the first append, so the log stays one object a line."""

    def __init__(self, path: Path, enabled: bool = True):
        self.path = path
        self.enabled = enabled
        self.t0 = time.time()
        self._repaired = False

    def log(self, **record: Any) -> None:
        if not self.enabled:
            return
        record = {"time_s": round(time.time() - self.t0, 2), **record}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self._repaired:
            drop_torn_tail(self.path)
            self._repaired = True
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")


def drop_torn_tail(path: Path) -> None:
    """Cut a last line without its newline (a write the kill interrupted) off an append-only log."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
    """The records of RUN/metrics.jsonl. A torn last line is skipped (a killed run); any other line that is
    not a JSON object is a DataError naming the file and the line."""
    p = Path(run_dir) / "metrics.jsonl"
    if not p.exists():
        return []
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[: exc.start].count(b"\n") + 1
        raise DataError(f"{p}:{line}: not text (damaged bytes); {_METRICS_FIX}") from None
    lines = text.split("\n")
    torn = len(lines) - 1 if lines[-1] else None  # the last line has no newline: it was being written
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if i == torn:
                continue
            raise DataError(f"{p}:{i + 1}: not valid JSON ({exc.msg}); {_METRICS_FIX}") from None
        if not isinstance(rec, dict):
            raise DataError(f"{p}:{i + 1}: a record must be a JSON object; {_METRICS_FIX}")
        out.append(rec)
    return out


# metrics.jsonl is the run's log: no phase reads it back, so a broken line can go without harm
_METRICS_FIX = "delete that line (the log is read by reports only; the run's models and phases are unaffected)"
