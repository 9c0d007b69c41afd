"""Poses, motion and the field of view of the symbolic ALFRED world, in AI2-THOR's conventions.

Pose = grid position (ix, iz) (x = 0.25 * ix metres), rotation in {0, 90, 180, 270} degrees (0 looks along
+z, 90 along +x), horizon in {-30, ..., 60} degrees (positive looks down). The camera is at the agent's
y + CAMERA_HEIGHT_OFFSET. A point is in view when its horizontal distance from the camera is at most the
visibility distance (1.5 m; AI2-THOR gathers candidates with a vertical capsule of that radius, so the
distance is horizontal), its bearing is within +-45 degrees of the heading and its elevation within
+-45 degrees of the horizon (a 90-degree field of view); see docs/simulator.md, decision 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sl3.alfred.constants import GRID, HALF_FOV, HEADINGS, MOTIONS

# Slack on the view bounds, so that a point exactly on the boundary is in view despite rounding.
EPS = 1e-6


@dataclass(frozen=True)
class AgentPose:
    """The agent's grid cell, rotation (degrees) and camera horizon (degrees, positive = down)."""

    ix: int
    iz: int
    rotation: int
    horizon: int

    @property
    def x(self) -> float:
        return self.ix * GRID

    @property
    def z(self) -> float:
        return self.iz * GRID


def step_pose(pose: AgentPose, action: str) -> AgentPose:
    """The pose a navigation action leads to, before any precondition (ALFRED's MoveAhead goes one grid
    step along the heading, Rotate* turn by 90 degrees, Look* tilt the camera by 15 degrees)."""
    m = MOTIONS[action]
    ix, iz = pose.ix, pose.iz
    if m.ahead:
        dx, dz = HEADINGS[pose.rotation]
        ix, iz = ix + m.ahead * dx, iz + m.ahead * dz
    return AgentPose(ix, iz, (pose.rotation + m.rotate) % 360, pose.horizon + m.tilt)


def camera_position(pose: AgentPose, agent_y: float, camera_offset: float) -> np.ndarray:
    """The camera (x, y, z) in metres, shape (3,)."""
    return np.array([pose.x, agent_y + camera_offset, pose.z])


def project(points: np.ndarray, camera: np.ndarray, pose: AgentPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where points (M, 3) appear from a camera at `camera` with the pose's heading and horizon: horizontal
    distance (m), bearing (degrees in [-180, 180), positive = right of the heading) and elevation (degrees,
    positive = below the view centre), each shape (M,)."""
    d = points - camera
    hd = np.hypot(d[:, 0], d[:, 2])
    bearing = (np.degrees(np.arctan2(d[:, 0], d[:, 2])) - pose.rotation + 180.0) % 360.0 - 180.0
    elevation = np.degrees(np.arctan2(-d[:, 1], np.maximum(hd, 1e-6))) - pose.horizon
    return hd, bearing, elevation


def in_view(hd: np.ndarray, bearing: np.ndarray, elevation: np.ndarray, visibility_distance: float) -> np.ndarray:
    """Bool (M,): within the visibility distance and inside the 90-degree field of view."""
    return (
        (hd <= visibility_distance + EPS)
        & (np.abs(bearing) <= HALF_FOV + EPS)
        & (np.abs(elevation) <= HALF_FOV + EPS)
    )


@dataclass
class View:
    """What the camera sees now: per object, visible flag and geometry of its nearest in-view point
    (of its nearest point when none is in view). Arrays of shape (N,)."""

    visible: np.ndarray  # bool
    dist: np.ndarray  # horizontal distance (m)
    bearing: np.ndarray  # degrees, positive = to the right of the heading
    elevation: np.ndarray  # degrees, positive = below the view centre
