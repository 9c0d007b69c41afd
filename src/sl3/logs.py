"""Logging for sl3: stdlib logging to stderr, one line a message; under torchrun only rank 0 speaks below
WARNING (every rank would otherwise print the same progress)."""

from __future__ import annotations

import logging
import os
import sys


class RankFilter(logging.Filter):
    """Pass INFO and below only on the main process (RANK 0 or no RANK); warnings and errors from all."""

    def __init__(self) -> None:
        super().__init__()
        self.main = int(os.environ.get("RANK", "0")) == 0

    def filter(self, record: logging.LogRecord) -> bool:
        return self.main or record.levelno >= logging.WARNING


class _StderrHandler(logging.Handler):
    """Writes to whatever sys.stderr is at the time (tests and tools swap it), one line a record."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
        except Exception:  # noqa: BLE001 - logging must never raise
            self.handleError(record)


def setup_logging(level: int = logging.INFO) -> None:
    """Route the `sl3` loggers to stderr (idempotent: a second call changes only the level)."""
    logger = logging.getLogger("sl3")
    logger.setLevel(level)
    if not any(getattr(h, "_sl3", False) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        handler.addFilter(RankFilter())
        handler._sl3 = True  # type: ignore[attr-defined]
        logger.addHandler(handler)
    logger.propagate = False
