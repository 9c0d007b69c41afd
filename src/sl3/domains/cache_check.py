"""Is an observation cache (.npz of sl3.sim.replay) whole? A damaged cache is rebuilt, never trusted.

`open_valid_cache(path)` opens the cache and checks that its compact arrays agree with each other (offsets
monotone and ending at the arrays' lengths, class indices in range, finite rows, the observation widths of
this sl3); any failure (a truncated zip, flipped bytes caught by the zip's CRC or by these checks, a file
of another kind) returns None with the reason, and the caller replays the experts again.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from sl3.sim import observation as ob

log = logging.getLogger(__name__)


def _offsets_problem(off: np.ndarray, n: int, total: int, name: str) -> str | None:
    if off.ndim != 1 or len(off) != n + 1 or not np.issubdtype(off.dtype, np.integer):
        return f"{name} must be {n + 1} integers"
    if len(off) and (off[0] != 0 or off[-1] != total or (np.diff(off) < 0).any()):
        return f"{name} must rise from 0 to {total}"
    return None


def cache_problem(cache: Any) -> str | None:
    """What is inconsistent in an opened sl3.sim.replay.ObservationCache, or None."""
    ids, state, step_off = cache._ids, cache._state, cache._step_off
    cls, rows, obj_off = cache._cls, cache._rows, cache._obj_off
    if len(set(ids)) != len(ids):
        return "duplicate trajectory ids"
    if state.ndim != 2 or state.shape[1] != ob.COMPACT_STATE:
        return f"state must be (steps, {ob.COMPACT_STATE})"
    if rows.ndim != 2 or rows.shape[1] != ob.COMPACT_OBJECT or cls.ndim != 1 or len(cls) != len(rows):
        return f"object rows must be (objects, {ob.COMPACT_OBJECT}) with one class each"
    problem = _offsets_problem(step_off, len(ids), len(state), "step offsets") or _offsets_problem(
        obj_off, len(state), len(rows), "object offsets")
    if problem:
        return problem
    if len(ids) and (np.diff(step_off) < 1).any():
        return "a trajectory without steps"
    if len(cls) and (cls.min() < 0 or cls.max() >= ob.NUM_CLASSES):
        return "an object class index out of range"
    if len(state) and (state[:, 0].min() < -1 or state[:, 0].max() >= ob.NUM_CLASSES):
        return "a held class index out of range"
    if not (np.isfinite(state).all() and np.isfinite(rows).all()):
        return "non-finite values"
    if not isinstance(cache.k_max, int) or cache.k_max < 1:
        return f"k_max must be a positive integer, got {cache.k_max!r}"
    return None


def open_valid_cache(path: Path) -> tuple[Any | None, str]:
    """(the opened cache, "") when the file at `path` is a whole, consistent observation cache, else
    (None, why not)."""
    from sl3.sim.replay import ObservationCache

    try:
        cache = ObservationCache(path)
    except Exception as exc:  # noqa: BLE001 - numpy, zipfile and zlib raise many kinds; all mean "rebuild"
        return None, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    try:
        problem = cache_problem(cache)
    except Exception as exc:  # noqa: BLE001 - arrays of unexpected types
        problem = f"{type(exc).__name__}: {exc}"
    return (None, problem) if problem else (cache, "")
