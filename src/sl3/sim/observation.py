"""Observations of the symbolic world, for models (fixed-shape tensors) and for people (one line of text).

Per visible object (the K_max nearest, by horizontal distance, then objectId), OBJECT_FEATURES floats:
  [0, C)          one-hot class over sl3.alfred.constants.OBJECT_CLASSES (C = 116)
  C + 0           horizontal distance / 1.5 m
  C + 1, C + 2    sin, cos of the bearing (positive bearing = to the right of the heading)
  C + 3           bearing / 45 degrees
  C + 4           elevation / 45 degrees (positive = below the view centre)
  C + 5 ...       flags: openable, open, toggleable, on, pickupable, receptacle, hot, cold, clean, dirty,
                  sliced, static; then number of objects inside / 5
  last two        far flag, distance / FAR_RANGE (see below)
After the objects in view (within reach, 1.5 m, and the 90-degree field of view), up to MAX_FAR objects out of
view but ahead (within FAR_RANGE and +-45 degrees of the heading: beyond reach, or above or below the view;
not hidden in a container or held) are listed, nearest first, with the far flag set, their distance column
capped at the reach (1.0), elevation clipped to the view, and their distance / FAR_RANGE in the last column:
what an agent needs to head for a fridge across the room, or to look down at the apple at its feet. No occlusion is modelled (the symbolic
world has no walls between objects), so a far object may be behind a wall; only objects in view can be
acted on (sl3.sim.grounding ignores far rows).
Object memory (a run's `data.object_memory`, off by default): after those, up to MAX_MEMORY objects the agent
saw earlier in the episode (listed in view or far at some step, `World.seen`) that it does not list now and
that lie outside the far window (beyond FAR_RANGE or more than 45 degrees off the heading), nearest first,
as far rows: far flag set, bearing over the full circle (sin, cos, and bearing / 45 in [-4, 4]), distance /
FAR_RANGE up to MEMORY_RANGE / FAR_RANGE. Their geometry is computed from where the object is now: in this
world only the agent moves objects, so that is where it saw it or put it (a held or hidden one is not
listed). The paper's recurrent executor remembers the frames it saw; our executor reads one segment, so
this is the episode's memory written into the observation, with the agent's own odometry.
State (STATE_FEATURES floats): one-hot class of the held object (C), holding flag, held hot/cold/clean/sliced,
one-hot horizon over (-30, -15, 0, 15, 30, 45, 60), horizon / 60, sin and cos of the agent's rotation; then
free space: whether the cell 0.25 m ahead, to the left, to the right and behind is navigable (MoveAhead
after 0, 1 or 2 turns would succeed), so that an agent facing a wall can tell.
A "last action refused" signal is not part of it: the expert demonstrations pi_E learns from never see a
refused action, so the feature would be constant in training.
The paper's executor embeds ResNet features of the frame (§4); ours is this symbolic channel.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from sl3.alfred.constants import HALF_FOV, HORIZON_MAX, HORIZON_MIN, HORIZON_STEP, OBJECT_CLASSES, VISIBILITY_DISTANCE
from sl3.alfred.language import class_words
from sl3.sim.rules import navigation_failure

if TYPE_CHECKING:
    from sl3.sim.world import World

NUM_CLASSES = len(OBJECT_CLASSES)
CLASS_INDEX = {c: i for i, c in enumerate(OBJECT_CLASSES)}
FLAG_NAMES = (
    "openable", "open", "toggleable", "on", "pickupable", "receptacle", "hot", "cold", "clean", "dirty",
    "sliced", "static",
)  # fmt: skip
GEOMETRY = ("dist", "sin_bearing", "cos_bearing", "bearing", "elevation")
FAR_COLUMNS = ("far", "far_dist")
OBJECT_FEATURES = NUM_CLASSES + len(GEOMETRY) + len(FLAG_NAMES) + 1 + len(FAR_COLUMNS)
FAR_RANGE = 6.0  # metres: objects beyond reach but within this distance in the field of view are listed
MAX_FAR = 12
MAX_MEMORY = 16  # remembered objects listed at most (object memory)
MEMORY_RANGE = 18.0  # metres: a remembered object's distance column saturates here (larger than any floor plan)
HORIZONS = tuple(range(HORIZON_MIN, HORIZON_MAX + 1, HORIZON_STEP))  # (-30, -15, 0, 15, 30, 45, 60)
# Scales of the geometry features: ALFRED's default visibility distance and the half field of view, so that
# everything in view lies in [0, 1] and [-1, 1]; the horizon over its lower bound.
DIST_SCALE = VISIBILITY_DISTANCE
ANGLE_SCALE = HALF_FOV
HORIZON_SCALE = float(HORIZON_MAX)
HELD_FLAGS = ("hot", "cold", "clean", "sliced")
FREE_DIRECTIONS = ("ahead", "left", "right", "behind")  # degrees clockwise from the heading: 0, 270, 90, 180
_TURNS = (0, 270, 90, 180)
STATE_FEATURES = NUM_CLASSES + 1 + len(HELD_FLAGS) + len(HORIZONS) + 1 + 2 + len(FREE_DIRECTIONS)
MAX_OBJECTS = 40
_G = NUM_CLASSES  # first geometry column
_F = NUM_CLASSES + len(GEOMETRY)  # first flag column
_N = _F + len(FLAG_NAMES)  # contents column
CONTENTS_COLUMN = _N  # an object row's number of objects inside / 5 (read by sl3.sim.grounding)
_FAR = _N + 1  # far flag column, then the far distance

# The names of the columns, in order (docs, plots; `sl3.interface.ObservationSpec`).
OBJECT_FEATURE_NAMES: tuple[str, ...] = (
    *(f"class:{c}" for c in OBJECT_CLASSES), *GEOMETRY, *(f"flag:{f}" for f in FLAG_NAMES), "contents", *FAR_COLUMNS)
STATE_FEATURE_NAMES: tuple[str, ...] = (
    *(f"held:{c}" for c in OBJECT_CLASSES), "holding", *(f"held_{f}" for f in HELD_FLAGS),
    *(f"horizon:{h}" for h in HORIZONS), "horizon", "sin_rotation", "cos_rotation", *(f"free:{d}" for d in FREE_DIRECTIONS))
assert len(OBJECT_FEATURE_NAMES) == OBJECT_FEATURES and len(STATE_FEATURE_NAMES) == STATE_FEATURES


def _flags(world: World, i: int) -> list[float]:
    o = world.objects[i]
    return [
        float(o.openable), float(o.is_open), float(o.toggleable), float(o.is_on), float(not o.static),
        float(o.receptacle), float(o.hot), float(o.cold), float(o.clean), float(o.is_dirty), float(o.is_sliced),
        float(o.static),
    ]  # fmt: skip


def visible_order(world: World) -> list[int]:
    """Indices of the visible objects the observation lists: nearest first, at most MAX_OBJECTS."""
    v = world.view()
    idx = np.flatnonzero(v.visible)
    order = sorted(idx.tolist(), key=lambda i: (round(float(v.dist[i]), 6), world.objects[i].object_id))
    return order[:MAX_OBJECTS]


def far_order(world: World, listed: int) -> list[int]:
    """Indices of the objects beyond reach in the field of view the observation lists after the `listed`
    visible ones: nearest first, at most MAX_FAR and MAX_OBJECTS - listed."""
    v = world.view()
    cand = [i for i in np.flatnonzero(~v.visible & (v.dist <= FAR_RANGE) & (np.abs(v.bearing) <= HALF_FOV)).tolist()
            if not world.hidden(world.objects[i])]
    cand.sort(key=lambda i: (round(float(v.dist[i]), 6), world.objects[i].object_id))
    return cand[: max(0, min(MAX_FAR, MAX_OBJECTS - listed))]


def _in_far_window(dist: float, bearing: float) -> bool:
    return dist <= FAR_RANGE and abs(bearing) <= HALF_FOV


def memory_order(world: World, listed: list[int]) -> list[int]:
    """Indices of the remembered objects the observation lists after the `listed` ones (object memory):
    seen earlier, not listed now, outside the far window, not hidden; nearest first, at most MAX_MEMORY
    and MAX_OBJECTS - len(listed). Empty where the world keeps no memory."""
    if not world.object_memory or not world.seen:
        return []
    v, now = world.view(), set(listed)
    cand = [i for i in world.seen if i not in now and not world.hidden(world.objects[i])
            and not _in_far_window(float(v.dist[i]), float(v.bearing[i]))]
    cand.sort(key=lambda i: (round(float(v.dist[i]), 6), world.objects[i].object_id))
    return cand[: max(0, min(MAX_MEMORY, MAX_OBJECTS - len(listed)))]


def listed_order(world: World) -> tuple[list[int], list[int]]:
    """(objects in view, then far and remembered ones): every row of the observation, in order."""
    near = visible_order(world)
    far = far_order(world, len(near))
    return near, far + memory_order(world, near + far)


def free_space(world: World) -> list[float]:
    """1.0 where MoveAhead would succeed after turning to each of FREE_DIRECTIONS (relative to the heading):
    the navigation rule itself (sl3.sim.rules.navigation_failure), so the feature cannot drift from it."""
    p, nav = world.pose, world.scene.navigable
    return [float(navigation_failure("MoveAhead", replace(p, rotation=(p.rotation + t) % 360), nav) == "")
            for t in _TURNS]


COMPACT_OBJECT = len(GEOMETRY) + len(FLAG_NAMES) + 1 + len(FAR_COLUMNS)  # object row without the one-hot class
# held class index (-1 none), hot, cold, clean, sliced, horizon, rotation, 0, then free space ahead/left/right/behind
COMPACT_STATE = 8 + len(FREE_DIRECTIONS)


def observe_compact(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observation in the cache's compact form: class indices int16 (k,), rows float32
    (k, COMPACT_OBJECT) = feature columns C.. of the k listed objects, state float32 (COMPACT_STATE,)."""
    v = world.view()
    near, far_rows = listed_order(world)
    order = near + far_rows
    cls = np.zeros(len(order), dtype=np.int16)
    rows = np.zeros((len(order), COMPACT_OBJECT), dtype=np.float32)
    for k, i in enumerate(order):
        o = world.objects[i]
        cls[k] = CLASS_INDEX.get(o.cls, 0)
        b = math.radians(float(v.bearing[i]))
        far = k >= len(near)
        elev = min(max(float(v.elevation[i]), -HALF_FOV), HALF_FOV)  # a far object's nearest point may be off
        rows[k, :5] = (min(float(v.dist[i]) / DIST_SCALE, 1.0), math.sin(b), math.cos(b),
                       float(v.bearing[i]) / ANGLE_SCALE, elev / ANGLE_SCALE)  # fmt: skip
        rows[k, 5 : 5 + len(FLAG_NAMES)] = _flags(world, i)
        rows[k, 5 + len(FLAG_NAMES)] = len(o.contents) / 5.0
        if far:
            rows[k, -2:] = (1.0, min(float(v.dist[i]), MEMORY_RANGE) / FAR_RANGE)
    st = np.zeros(COMPACT_STATE, dtype=np.float32)
    held = world.held_object()
    st[0] = CLASS_INDEX[held.cls] if held is not None else -1
    if held is not None:
        st[1:5] = (float(held.hot), float(held.cold), float(held.clean), float(held.is_sliced))
    st[5], st[6] = world.pose.horizon, world.pose.rotation
    st[8:] = free_space(world)
    return cls, rows, st


def expand_objects(
    cls: np.ndarray, rows: np.ndarray, k_max: int = MAX_OBJECTS
) -> tuple[np.ndarray, np.ndarray]:
    """Compact object rows -> obs_feats float32 (k_max, F), obs_mask bool (k_max,)."""
    feats = np.zeros((k_max, OBJECT_FEATURES), dtype=np.float32)
    mask = np.zeros(k_max, dtype=bool)
    k = min(len(cls), k_max)
    feats[np.arange(k), cls[:k].astype(np.int64)] = 1.0
    feats[:k, NUM_CLASSES:] = rows[:k]
    mask[:k] = True
    return feats, mask


def expand_states(st: np.ndarray) -> np.ndarray:
    """Compact states float32 (T, COMPACT_STATE) -> state_feats float32 (T, S)."""
    st = np.asarray(st, dtype=np.float32).reshape(-1, COMPACT_STATE)
    out = np.zeros((len(st), STATE_FEATURES), dtype=np.float32)
    t = np.arange(len(st))
    has = st[:, 0] >= 0
    out[t[has], st[has, 0].astype(np.int64)] = 1.0
    out[:, NUM_CLASSES] = has
    out[:, NUM_CLASSES + 1 : NUM_CLASSES + 5] = st[:, 1:5]
    h0 = NUM_CLASSES + 5
    hz = st[:, 5].astype(np.int64)
    hi = (hz - HORIZONS[0]) // HORIZON_STEP
    ok = (hi >= 0) & (hi < len(HORIZONS)) & ((hz - HORIZONS[0]) % HORIZON_STEP == 0)
    out[t[ok], h0 + hi[ok]] = 1.0
    out[:, h0 + len(HORIZONS)] = st[:, 5] / HORIZON_SCALE
    r = np.radians(st[:, 6])
    out[:, h0 + len(HORIZONS) + 1] = np.sin(r)
    out[:, h0 + len(HORIZONS) + 2] = np.cos(r)
    out[:, h0 + len(HORIZONS) + 3 :] = st[:, 8:]
    return out


def observe(world: World) -> dict[str, np.ndarray]:
    """{"obs_feats": float32 (K_max, F), "obs_mask": bool (K_max,), "state_feats": float32 (S,)}."""
    cls, rows, st = observe_compact(world)
    feats, mask = expand_objects(cls, rows)
    return {"obs_feats": feats, "obs_mask": mask, "state_feats": expand_states(st)[0]}


def state_features(world: World) -> np.ndarray:
    return expand_states(observe_compact(world)[2])[0]


# ----------------------------------------------------------------------------------------------- text
def _object_text(
    cls: str, dist: float, bearing: float, elev: float, flags: dict[str, bool], n_inside: int
) -> str:
    side = "ahead" if abs(bearing) < 0.5 else f"{abs(bearing):.0f}° {'right' if bearing > 0 else 'left'}"
    states = []
    if flags["openable"]:
        states.append("open" if flags["open"] else "closed")
    if flags["toggleable"]:
        states.append("on" if flags["on"] else "off")
    for f in ("hot", "cold", "clean", "dirty", "sliced"):
        if flags[f]:
            states.append("cold" if f == "cold" else f)
    if flags["receptacle"] and n_inside:
        states.append(f"{n_inside} inside")
    extra = f" ({', '.join(states)})" if states else ""
    return f"{class_words(cls)} {dist:.2f}m {side}, {elev:+.0f}°{extra}"


def _state_text(held_cls: str | None, held_flags: dict[str, bool], horizon: int, free: list[bool]) -> str:
    if held_cls is None:
        hold = "holding nothing"
    else:
        st = [f for f in HELD_FLAGS if held_flags[f]]
        hold = f"holding the {class_words(held_cls)}" + (f" ({', '.join(st)})" if st else "")
    open_ = [d for d, f in zip(FREE_DIRECTIONS, free) if f]
    return f"horizon {horizon:+d}°; {hold}; free: {', '.join(open_) if open_ else 'none'}"


def _far_text(cls: str, dist: float, bearing: float) -> str:
    side = "ahead" if abs(bearing) < 0.5 else f"{abs(bearing):.0f}° {'right' if bearing > 0 else 'left'}"
    return f"{class_words(cls)} {dist:.2f}m {side}"


def _join(head: str, near: list[str], far: list[str]) -> str:
    out = f"{head}; see: " + ("; ".join(near) if near else "nothing")
    return out + ("; far: " + "; ".join(far) if far else "")


def observation_text(world: World) -> str:
    """One line for people, e.g. 'horizon +30°; holding nothing; see: fridge 1.20m 15° left, +10° (closed)'.
    Built from the world directly (the same numbers as the tensors, rounded as float32)."""
    v = world.view()
    parts = []
    near, rest = listed_order(world)
    for i in near:
        o = world.objects[i]
        fl = dict(zip(FLAG_NAMES, (bool(x) for x in _flags(world, i))))
        parts.append(
            _object_text(o.cls, float(np.float32(float(v.dist[i]) / DIST_SCALE)) * DIST_SCALE,
                         float(np.float32(float(v.bearing[i]) / ANGLE_SCALE)) * ANGLE_SCALE,
                         float(np.float32(float(v.elevation[i]) / ANGLE_SCALE)) * ANGLE_SCALE, fl, len(o.contents))
        )  # fmt: skip
    far = [_far_text(world.objects[i].cls,
                     float(np.float32(min(float(v.dist[i]), MEMORY_RANGE) / FAR_RANGE)) * FAR_RANGE,
                     float(np.float32(float(v.bearing[i]) / ANGLE_SCALE)) * ANGLE_SCALE)
           for i in rest]  # fmt: skip
    held = world.held_object()
    hf = {f: bool(getattr(held, "is_sliced" if f == "sliced" else f)) for f in HELD_FLAGS} if held else {}
    head = _state_text(held.cls if held else None, hf, world.pose.horizon, [x > 0.5 for x in free_space(world)])
    return _join(head, parts, far)


def features_text(obs_feats: np.ndarray, obs_mask: np.ndarray, state_feats: np.ndarray) -> str:
    """The text of an observation decoded from its tensors alone (inverse of observe, up to rounding)."""
    parts, far = [], []
    for k in np.flatnonzero(obs_mask):
        row = obs_feats[k]
        cls = OBJECT_CLASSES[int(np.argmax(row[:NUM_CLASSES]))]
        if row[_FAR] > 0.5:
            far.append(_far_text(cls, float(row[_FAR + 1]) * FAR_RANGE, float(row[_G + 3]) * ANGLE_SCALE))
            continue
        fl = {n: bool(row[_F + j] > 0.5) for j, n in enumerate(FLAG_NAMES)}
        parts.append(
            _object_text(cls, float(row[_G]) * DIST_SCALE, float(row[_G + 3]) * ANGLE_SCALE,
                         float(row[_G + 4]) * ANGLE_SCALE, fl, round(float(row[_N]) * 5))
        )  # fmt: skip
    s = state_feats
    held_cls = OBJECT_CLASSES[int(np.argmax(s[:NUM_CLASSES]))] if s[NUM_CLASSES] > 0.5 else None
    hf = {f: bool(s[NUM_CLASSES + 1 + j] > 0.5) for j, f in enumerate(HELD_FLAGS)}
    h0 = NUM_CLASSES + 5
    horizon = round(float(s[h0 + len(HORIZONS)]) * HORIZON_SCALE)
    free = [bool(x > 0.5) for x in s[h0 + len(HORIZONS) + 3 :]]
    head = _state_text(held_cls, hf, horizon, free)
    return _join(head, parts, far)
