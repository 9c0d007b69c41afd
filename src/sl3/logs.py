"""Logging for sl3: stdlib logging to stderr, one line a message; under torchrun only rank 0 speaks below
WARNING (every rank would otherwise print the same progress); progress bars that stay readable when stderr
is a file."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterable
from typing import Any, TextIO, TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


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


class _LineFrames:
    """A file for tqdm that writes each of its frames as one line (for a stderr that is not a terminal).

    tqdm redraws a bar with carriage returns; redirected to a file, a quick training wrote 1.4 MB of such
    frames. Here every frame tqdm emits (at most one per `mininterval`) becomes a line, and the blank frames
    it writes to erase a bar are dropped."""

    def __init__(self, stream: TextIO):
        self.stream = stream

    def write(self, text: str) -> None:
        for frame in text.replace("\n", "\r").split("\r"):
            if frame.strip():
                self.stream.write(frame.rstrip() + "\n")

    def flush(self) -> None:
        self.stream.flush()


class _FileBar(tqdm):
    """tqdm for a log file: a new postfix or description waits for the next timed frame instead of forcing
    one (tqdm's default, which wrote a line per batch of an update phase)."""

    def set_postfix(self, ordered_dict: Any = None, refresh: bool = True, **kwargs: Any) -> None:
        super().set_postfix(ordered_dict, refresh=False, **kwargs)

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        super().set_description(desc, refresh=False)


# a redirected log gets one progress line per this many seconds, plus the first and the last
FILE_PROGRESS_INTERVAL = 30.0


def progress(iterable: Iterable[T] | None = None, *, desc: str, total: int | None = None, unit: str = "it",
             disable: bool = False, leave: bool = True, unit_scale: bool = False, initial: int = 0) -> tqdm:
    """A progress bar on stderr: tqdm's live bar on a terminal; elsewhere (a file, a pipe, CI) one plain line
    every `FILE_PROGRESS_INTERVAL` seconds, so that a log stays readable. Off on every rank but 0."""
    stream = sys.stderr
    disable = disable or int(os.environ.get("RANK", "0")) != 0
    if stream.isatty():
        return tqdm(iterable, desc=desc, total=total, unit=unit, file=stream, disable=disable, leave=leave,
                    unit_scale=unit_scale, initial=initial)
    return _FileBar(iterable, desc=desc, total=total, unit=unit, file=_LineFrames(stream), disable=disable,
                    unit_scale=unit_scale, initial=initial,
                    leave=True, ascii=True, ncols=100, mininterval=FILE_PROGRESS_INTERVAL,
                    maxinterval=FILE_PROGRESS_INTERVAL)


def summary(logger: logging.Logger, text: str) -> None:
    """A phase's summary line, set apart from the progress lines around it (`== text ==`)."""
    logger.info("== %s ==", text)
