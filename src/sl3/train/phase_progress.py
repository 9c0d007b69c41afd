"""Progress inside the long phases that are not fits (the DP of a segment phase, q's labelling), so a run
killed in the middle of one resumes from its last finished items rather than from the start of the phase.

RUN/checkpoints/{phase}/{unit}.rank{r}.jsonl is a JSON-lines log that each rank appends to: a header line
{"version": 1, "unit": ..., "fingerprint": ...} and then one {"key": str, "value": ...} line per finished
item (a demo's alignment, a batch of q's labels). The fingerprint hashes the rank's whole work list (keys and
what each item's result depends on besides the frozen models), so a log written by another configuration,
another world size or another previous phase is recognised and restarted, never trusted. Within a phase the
models do not change and each item's result depends on that item alone (the DP is per demo; labelling
batches keep the boundaries they had in the uninterrupted run), so a resumed phase writes exactly what an
uninterrupted one would. A line torn by the kill is reported and recomputed.

The lines are flushed every `flush_every` seconds (and when the phase ends): a kill loses at most that much
work. Why not the epoch checkpoints' torch.save: those rewrite one state per epoch, while this is an
append-only record of many small independent results. The phase's own checkpoint removes the directory.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import IO, Any

log = logging.getLogger(__name__)

VERSION = 1


def fingerprint(parts: Iterable[str]) -> str:
    """A stable hash of a work list (one string per item, in order)."""
    h = hashlib.sha1()
    for p in parts:
        h.update(p.encode("utf-8"))
        h.update(b"\x00")
    return h.hexdigest()


class PhaseProgress:
    """The finished items of one unit of work of one rank in a phase (see the module docstring).

    Use as a context manager: `done` holds what an earlier, killed attempt finished; `record` adds an item.
    """

    def __init__(self, directory: Path, unit: str, rank: int, fingerprint: str, flush_every: float = 30.0):
        self.path = Path(directory) / f"{unit}.rank{rank}.jsonl"
        self.unit = unit
        self.fingerprint = fingerprint
        self.flush_every = flush_every
        self.done: dict[str, Any] = self._read()
        self._file: IO[str] | None = None
        self._last_flush = time.monotonic()

    def _header(self) -> dict[str, Any]:
        return {"version": VERSION, "unit": self.unit, "fingerprint": self.fingerprint}

    def _read(self) -> dict[str, Any]:
        if not self.path.exists():
            return {}
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            log.warning("%s: cannot be read (%s); this part of the phase restarts", self.path, exc)
            return {}
        try:
            header = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            header = None
        if header != self._header():
            log.warning("%s: written for other work (another configuration, world size or earlier phase); "
                        "this part of the phase restarts", self.path)
            return {}
        done: dict[str, Any] = {}
        for lineno, line in enumerate(lines[1:], start=2):
            try:
                rec = json.loads(line)
                done[str(rec["key"])] = rec["value"]
            except (json.JSONDecodeError, KeyError, TypeError):
                # only the last line can be torn by a kill; anything else means the file was edited
                where = "its last line, torn by the kill," if lineno == len(lines) else f"line {lineno}"
                log.warning("%s: %s is not a progress record; from there on the items are recomputed",
                            self.path, where)
                break
        return done

    def __enter__(self) -> PhaseProgress:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # rewritten with what was read, so a torn or foreign tail never stays behind the new records
        with open(self.path, "w", encoding="utf-8") as f:
            f.write(json.dumps(self._header()) + "\n")
            for k, v in self.done.items():
                f.write(json.dumps({"key": k, "value": v}) + "\n")
        self._file = open(self.path, "a", encoding="utf-8")
        if self.done:
            log.info("%s: %d items finished before the kill are reused", self.path, len(self.done))
        return self

    def record(self, key: str, value: Any) -> None:
        """Add a finished item (`value` must be JSON: its round trip is what a resumed phase sees)."""
        self.done[key] = value
        assert self._file is not None, "use PhaseProgress as a context manager"
        self._file.write(json.dumps({"key": key, "value": value}) + "\n")
        if time.monotonic() - self._last_flush >= self.flush_every:
            self._file.flush()
            self._last_flush = time.monotonic()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


__all__ = ["PhaseProgress", "fingerprint"]
