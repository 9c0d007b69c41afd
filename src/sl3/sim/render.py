"""Top-down pictures of the symbolic world for people: a PNG of one state, a GIF of an episode.

Drawn with matplotlib's object API on an Agg canvas of the figure's own (never pyplot, never
`matplotlib.use`), so that a notebook importing sl3 keeps its backend; the GIF is assembled with pillow.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from sl3.io import atomic_write_bytes, save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sl3.alfred.records import Trajectory
    from sl3.sim.world import World


def _figure(world: World, title: str = "") -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from sl3.alfred.constants import GRID, HALF_FOV
    from sl3.alfred.language import class_words

    fig = Figure(figsize=(7, 7), dpi=100)
    FigureCanvasAgg(fig)  # attaches itself as fig.canvas
    ax = fig.add_subplot()
    nav = np.array(sorted(world.scene.navigable), dtype=float) * GRID
    ax.scatter(nav[:, 0], nav[:, 1], s=18, marker="s", c="#e6e6e6", linewidths=0, zorder=1)
    view = world.view()
    for o in world.objects:
        if o.removed:
            continue
        vis = bool(view.visible[o.idx])
        colour = "#d62728" if vis else ("#1f77b4" if o.static else "#7f7f7f")
        held = world.held == o.idx
        if held:
            continue
        ax.scatter([o.pos[0]], [o.pos[2]], s=40 if o.static else 14, c=colour, marker="s" if o.static else "o",
                   zorder=3 if vis else 2, alpha=1.0 if vis else 0.6)  # fmt: skip
        if o.static or vis:
            ax.annotate(class_words(o.cls), (o.pos[0], o.pos[2]), fontsize=6, color=colour,
                        xytext=(3, 3), textcoords="offset points", zorder=4)  # fmt: skip
    p = world.pose
    x, z, r = p.x, p.z, math.radians(p.rotation)
    # field of view wedge (horizontal, visibility distance)
    from matplotlib.patches import Wedge

    theta_c = 90 - p.rotation  # matplotlib angles are counter-clockwise from +x; heading 0 = +z
    ax.add_patch(
        Wedge(
            (x, z),
            world.vis_dist,
            theta_c - HALF_FOV,
            theta_c + HALF_FOV,
            color="#ffbf00",
            alpha=0.25,
            zorder=0,
        )
    )
    ax.arrow(x, z, 0.3 * math.sin(r), 0.3 * math.cos(r), head_width=0.12, color="#2ca02c", zorder=5)
    held = world.held_object()
    ax.set_title(
        (title + "\n" if title else "")
        + f"horizon {p.horizon:+d}°, holding {class_words(held.cls) if held else 'nothing'}; red = visible",
        fontsize=9,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    fig.tight_layout()
    return fig


def render_state(world: World, title: str = "") -> np.ndarray:
    """An RGB image (H, W, 3) uint8 of the world seen from above."""
    fig = _figure(world, title)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]


def save_png(world: World, path: Path | str, title: str = "") -> Path:
    """A PNG of `render_state`'s picture at `path`."""
    path = Path(path)
    save_figure(_figure(world, title), path)
    return path


def save_episode_gif(
    world: World,
    traj: Trajectory,
    path: Path | str,
    actions: Sequence[object] | None = None,
    every: int = 1,
    duration_ms: int = 300,
) -> Path:
    """Replay `actions` (default: the expert's) from the world's current state and write an animated GIF."""
    from PIL import Image

    from sl3.sim.actions import to_act

    acts = list(actions) if actions is not None else list(traj.low_actions)
    frames = [Image.fromarray(render_state(world, f"{traj.task_type}: start"))]
    for i, a in enumerate(acts):
        act = to_act(a)
        ok, reason, _, _ = world.apply(act)
        if i % every == 0 or i == len(acts) - 1 or not ok:
            label = f"step {i + 1}: {act.action}" + ("" if ok else f" FAILED ({reason})")
            frames.append(Image.fromarray(render_state(world, label)))
        if not ok:
            break
    path = Path(path)
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return path
