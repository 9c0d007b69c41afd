"""The true bounds of every observation feature (`sl3.sim.observation`), for the env's bounded spaces.

Derived from the observation module's layout constants, column group by column group, not measured:
  one-hot classes, flags, the holding flag, held flags, horizon one-hot   in [0, 1]
  distance / DIST_SCALE     in [0, visibility distance / DIST_SCALE] (visible objects only are listed)
  sin, cos of the bearing   in [-1, 1]
  bearing / ANGLE_SCALE     in [-180, 180] / ANGLE_SCALE (remembered objects lie anywhere around the agent)
  elevation / ANGLE_SCALE   in [-HALF_FOV, HALF_FOV] / ANGLE_SCALE (the field of view)
  contents / 5              in [0, MAX_CONTENTS / 5]
  far flag   in [0, 1]; distance / FAR_RANGE   in [0, MEMORY_RANGE / FAR_RANGE] (remembered objects)
  horizon / HORIZON_SCALE   in [HORIZON_MIN, HORIZON_MAX] / HORIZON_SCALE
  sin, cos of the rotation  in [-1, 1]
  free space ahead / left / right / behind   in [0, 1]
A small slack covers float32 rounding and geometry's EPS. Columns this module does not know (a feature
added to the observation later) get a wide finite bound, so the space stays valid; the env clips to the
space as a last guard, and tests/sim/test_env.py checks the raw observations against these bounds.
"""

from __future__ import annotations

import numpy as np

from sl3.alfred.constants import HALF_FOV, HORIZON_MAX, HORIZON_MIN, VISIBILITY_DISTANCE
from sl3.sim import observation as ob

SLACK = 1e-4
# An object holds at most every other object of its scene; ALFRED's scenes hold fewer than 200 (valid_seen:
# at most 98 objects, 27 inside one receptacle).
MAX_CONTENTS = 200
UNKNOWN = 1e3  # the bound of a column added to the observation after this module was written


def object_bounds(visibility_distance: float = VISIBILITY_DISTANCE) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 (OBJECT_FEATURES,) of one listed object's row."""
    n = ob.OBJECT_FEATURES
    low = np.full(n, -UNKNOWN, dtype=np.float64)
    high = np.full(n, UNKNOWN, dtype=np.float64)
    c, g, f = ob.NUM_CLASSES, ob.NUM_CLASSES, ob.NUM_CLASSES + len(ob.GEOMETRY)
    low[:c], high[:c] = 0.0, 1.0
    angle = HALF_FOV / ob.ANGLE_SCALE
    geometry = {
        "dist": (0.0, visibility_distance / ob.DIST_SCALE),
        "sin_bearing": (-1.0, 1.0),
        "cos_bearing": (-1.0, 1.0),
        "bearing": (-180.0 / ob.ANGLE_SCALE, 180.0 / ob.ANGLE_SCALE),
        "elevation": (-angle, angle),
    }
    for j, name in enumerate(ob.GEOMETRY):
        low[g + j], high[g + j] = geometry.get(name, (-UNKNOWN, UNKNOWN))
    low[f : f + len(ob.FLAG_NAMES)], high[f : f + len(ob.FLAG_NAMES)] = 0.0, 1.0
    contents = f + len(ob.FLAG_NAMES)
    if contents < n:
        low[contents], high[contents] = 0.0, MAX_CONTENTS / 5.0
    # the far columns: a flag, and the distance over FAR_RANGE (a remembered object's up to MEMORY_RANGE)
    for j, _name in enumerate(getattr(ob, "FAR_COLUMNS", ())):
        if contents + 1 + j < n:
            low[contents + 1 + j], high[contents + 1 + j] = 0.0, (1.0 if j == 0 else ob.MEMORY_RANGE / ob.FAR_RANGE)
    return _with_slack(low, high)


def state_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 (STATE_FEATURES,) of the state row."""
    n = ob.STATE_FEATURES
    low = np.full(n, -UNKNOWN, dtype=np.float64)
    high = np.full(n, UNKNOWN, dtype=np.float64)
    flags = ob.NUM_CLASSES + 1 + len(ob.HELD_FLAGS) + len(ob.HORIZONS)  # one-hots and flags, all in [0, 1]
    low[:flags], high[:flags] = 0.0, 1.0
    if flags < n:
        low[flags], high[flags] = HORIZON_MIN / ob.HORIZON_SCALE, HORIZON_MAX / ob.HORIZON_SCALE
    low[flags + 1 : flags + 3], high[flags + 1 : flags + 3] = -1.0, 1.0
    free = flags + 3  # then one navigable flag per direction
    k = len(getattr(ob, "FREE_DIRECTIONS", ()))
    low[free : free + k], high[free : free + k] = 0.0, 1.0
    return _with_slack(low, high)


def _with_slack(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # one-hots and flags are exact (0.0 or 1.0); the slack only matters for the geometry and the scales
    return (low - SLACK).astype(np.float32), (high + SLACK).astype(np.float32)
