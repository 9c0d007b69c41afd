"""The segmentation figure (paper Figure 5), drawn from plain data: for each demonstration, its predicted
segments above its gold segments on one shared axis of action indices, every segment's label in a box
beside its row, and the abbreviated actions beneath.

Everything is laid out in inches before drawing (text sizes measured with the Agg renderer), so the figure
is exactly as large as its content: width from the number of actions, height from the label lanes each
panel needs. Labels that would collide are moved sideways a little or into a further lane, never drawn
over one another (tests/evaluate/test_plots.py measures the drawn boxes).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.text import Text
from sl3.io import save_figure

DPI = 110
STEP_IN = 0.17  # inches per action: room for one rotated 7 pt action name per step
LEFT_IN, RIGHT_IN = 0.95, 0.25  # row names on the left
BAR_IN, GAP_IN, TITLE_IN, INDEX_IN = 0.26, 0.07, 0.5, 0.16  # inches: a bar, gaps, the title, the index row
LABEL_PT, ACTION_PT, TITLE_PT = 7.5, 6.5, 8.5
WRAP_CHARS, MIN_CHARS, MAX_LINES = 24, 11, 4  # label line length: as wide as room allows, within these
BOX_PAD = 0.18  # the label box's padding, in font sizes (matplotlib's boxstyle pad)
COLOURS = matplotlib.colormaps["tab10"].colors
NAV_WORDS = {"ahead", "left", "right", "up", "down"}  # drawn grey: navigation, the bulk of every demo


@dataclass(frozen=True)
class Row:
    """One row of segments: its (start, stop) action ranges and one label per segment."""

    segments: tuple[tuple[int, int], ...]
    labels: tuple[str, ...]


@dataclass(frozen=True)
class Panel:
    """One demonstration: a title (bold) and a note under it, its abbreviated actions (one per step), the
    predicted and gold rows."""

    title: str
    actions: tuple[str, ...]
    predicted: Row
    gold: Row
    note: str = ""


@dataclass
class Drawn:
    """What was drawn, kept so tests (and callers) can measure it."""

    fig: Figure
    labels: list[Text] = field(default_factory=list)  # every segment label, all panels
    actions: list[Text] = field(default_factory=list)
    bars: dict[tuple[int, str], list] = field(default_factory=dict)  # (panel, "predicted"|"gold") -> patches


def wrap_label(text: str, chars: int = WRAP_CHARS, lines: int = MAX_LINES) -> str:
    """At most `lines` lines of about `chars` characters; longer labels end in an ellipsis."""
    out = textwrap.wrap(" ".join(text.split()), chars) or [""]
    if len(out) > lines:
        out = out[:lines]
        out[-1] = out[-1][: chars - 1].rstrip() + "…"
    return "\n".join(out)


class _Measure:
    """Text extents in inches, from a scratch figure at the drawing's dpi (extents do not depend on the
    figure's size, only on the text, its font size and rotation)."""

    def __init__(self) -> None:
        self.fig = Figure(dpi=DPI)
        self.renderer = FigureCanvasAgg(self.fig).get_renderer()

    def __call__(self, text: str, size: float, rotation: float = 0) -> tuple[float, float]:
        t = self.fig.text(0, 0, text, fontsize=size, rotation=rotation)
        bb = t.get_window_extent(self.renderer)
        t.remove()
        return bb.width / DPI, bb.height / DPI

    def char_width(self) -> float:
        """Mean width of a label character (inches), from a sample of ordinary text."""
        sample = "pick up the pen on the table and put it"
        return self(sample, LABEL_PT)[0] / len(sample)

    def close(self) -> None:
        self.renderer = None  # the scratch figure is garbage once measuring is done


@dataclass
class _Placed:
    text: str
    x: float  # label centre, inches
    lane: int
    w: float
    h: float
    anchor: float  # the segment's centre, inches


def pack_in_order(widths: Sequence[float], anchors: Sequence[float], lo: float, hi: float,
                  gap: float) -> list[float] | None:
    """Centres x_i of labels kept in the order of their anchors, at least `gap` apart, inside [lo, hi], as
    near their anchors as can be (least squares: isotonic regression by pool-adjacent-violators, then
    clipped to the bounds). Kept in order, the lines joining labels to their segments never cross.
    None when the labels do not fit side by side."""
    if not widths:
        return []
    offs = [0.0]  # x_i = y_i + offs[i]; the spacing constraints become y nondecreasing
    for w0, w1 in zip(widths, widths[1:]):
        offs.append(offs[-1] + (w0 + w1) / 2 + gap)
    low, high = lo + widths[0] / 2, hi - widths[-1] / 2 - offs[-1]
    if low > high + 1e-9:
        return None
    blocks: list[list[float]] = []  # [sum, count] of pooled targets
    for a, o in zip(anchors, offs):
        blocks.append([a - o, 1.0])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s, c = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += c
    ys = [min(max(s / c, low), high) for s, c in blocks for _ in range(int(c))]
    return [y + o for y, o in zip(ys, offs)]


def place_labels(sizes: Sequence[tuple[float, float]], anchors: Sequence[float], lo: float, hi: float,
                 gap: float) -> list[tuple[float, int]]:
    """(centre x, lane) of each label: all in one lane, in order, when they fit side by side; else
    staggered over as few lanes as fit (label j in lane j mod k), each lane in order."""
    for k in range(1, len(sizes) + 1):
        spots: list[tuple[float, int]] = [(0.0, 0)] * len(sizes)
        for lane in range(k):
            idx = list(range(lane, len(sizes), k))
            xs = pack_in_order([sizes[i][0] for i in idx], [anchors[i] for i in idx], lo, hi, gap)
            if xs is None:
                break
            for i, x in zip(idx, xs):
                spots[i] = (x, lane)
        else:
            return spots
    return [(anchors[i], i) for i in range(len(sizes))]  # one lane each: cannot happen for labels < width


def wrap_chars(n_labels: int, width: float, char_in: float) -> int:
    """Characters per label line so that `n_labels` labels fit side by side in `width` inches."""
    budget = (width - 0.1) / max(1, n_labels) - 0.06 - 2 * BOX_PAD * LABEL_PT / 72
    return max(MIN_CHARS, min(WRAP_CHARS, int(budget / char_in) - 1))


def _layout_row(row: Row, measure: _Measure, width: float) -> tuple[list[_Placed], list[float]]:
    """Labels of one row placed in lanes, and each lane's height (inches)."""
    pad = BOX_PAD * LABEL_PT / 72
    chars = wrap_chars(len(row.labels), width, measure.char_width())
    texts = [wrap_label(f"{j + 1}. {s}", chars, MAX_LINES) for j, s in enumerate(row.labels)]
    boxed = [(w + 2 * pad, h + 2 * pad) for w, h in (measure(t, LABEL_PT) for t in texts)]
    anchors = [LEFT_IN + STEP_IN * (a + b) / 2 for a, b in row.segments]
    spots = place_labels(boxed, anchors, 0.05, width - 0.05, gap=0.06)
    n_lanes = 1 + max((k for _, k in spots), default=0)
    heights = [max([h for (_, h), (_, k) in zip(boxed, spots) if k == lane] or [0.0]) + 0.1 for lane in range(n_lanes)]
    placed = [_Placed(t, x, k, w, h, a) for t, (w, h), (x, k), a in zip(texts, boxed, spots, anchors)]
    return placed, heights


def _panel_height(pred_h: list[float], gold_h: list[float], actions_h: float) -> float:
    return TITLE_IN + sum(pred_h) + 2 * GAP_IN + 2 * BAR_IN + sum(gold_h) + GAP_IN + actions_h + INDEX_IN + 0.1


def draw_segmentations(panels: Sequence[Panel], path: Path | None = None) -> Drawn:
    """Draw the panels stacked, one figure sized to them (an Agg canvas, no pyplot); save to `path` when
    given."""
    measure = _Measure()
    n_max = max(len(p.actions) for p in panels)
    most = max(len(r.labels) for p in panels for r in (p.predicted, p.gold))
    # wide enough for every action's name, and for the labels of the busiest row side by side at MIN_CHARS
    label_room = most * (MIN_CHARS * measure.char_width() + 0.2) + 0.1
    width = max(6.0, LEFT_IN + STEP_IN * n_max + RIGHT_IN, label_room)
    layouts = []
    for p in panels:
        pred, pred_h = _layout_row(p.predicted, measure, width)
        gold, gold_h = _layout_row(p.gold, measure, width)
        act_h = max((measure(a, ACTION_PT, 90)[1] for a in p.actions), default=0.0)
        layouts.append((pred, pred_h, gold, gold_h, act_h))
    title_char = measure.char_width() * TITLE_PT / LABEL_PT
    measure.close()
    height = sum(_panel_height(ph, gh, ah) for _, ph, _, gh, ah in layouts)
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)  # data units are inches, y upwards
    ax.axis("off")
    drawn = Drawn(fig)
    top = height
    for i, (p, (pred, pred_h, gold, gold_h, act_h)) in enumerate(zip(panels, layouts)):
        title = textwrap.shorten(p.title, int((width - 0.2) / (1.25 * title_char)), placeholder="…")
        ax.text(0.1, top - 0.08, title, fontsize=TITLE_PT, va="top", ha="left", weight="bold")
        ax.text(0.1, top - 0.27, p.note, fontsize=TITLE_PT - 1, va="top", ha="left", color="0.3")
        y = top - TITLE_IN
        pred_top = y - sum(pred_h)  # the lanes sit above the predicted bar, lane 0 nearest
        bar_pred = pred_top - GAP_IN - BAR_IN
        bar_gold = bar_pred - BAR_IN
        gold_lanes_top = bar_gold - GAP_IN
        acts_top = gold_lanes_top - sum(gold_h) - GAP_IN
        n = len(p.actions)
        x0 = LEFT_IN
        for name, row, yb in (("predicted", p.predicted, bar_pred), ("gold", p.gold, bar_gold)):
            ax.text(x0 - 0.08, yb + BAR_IN / 2, name, ha="right", va="center", fontsize=LABEL_PT + 0.5)
            patches = []
            for j, (a, b) in enumerate(row.segments):
                patches.append(ax.add_patch(Rectangle((x0 + STEP_IN * a, yb), STEP_IN * (b - a), BAR_IN,
                                                          fc=COLOURS[j % 10], ec="white", lw=1.2, alpha=0.85)))
                num = str(j + 1)
                if len(num) == 1 or b - a >= 2:  # the segment's number, where it fits (a step holds a digit)
                    ax.text(x0 + STEP_IN * (a + b) / 2, yb + BAR_IN / 2, num, ha="center", va="center",
                            fontsize=ACTION_PT, color="white", weight="bold")
            drawn.bars[(i, name)] = patches
        _draw_labels(ax, drawn, pred, pred_top, pred_h, up=True, edge=bar_pred + BAR_IN)
        _draw_labels(ax, drawn, gold, gold_lanes_top, gold_h, up=False, edge=bar_gold)
        for b in {e for s in p.gold.segments for e in s} - {0, n}:  # gold cuts, down through the actions
            ax.plot([x0 + STEP_IN * b] * 2, [bar_gold, acts_top - act_h + 0.02], color="0.6", lw=0.6, ls=":", zorder=0)
        for k, a in enumerate(p.actions):
            nav = a.split(" ")[0] in NAV_WORDS
            drawn.actions.append(ax.text(x0 + STEP_IN * (k + 0.5), acts_top, a, rotation=90, ha="center", va="top",
                                         fontsize=ACTION_PT, color="0.45" if nav else "black"))
        ax.text(x0 - 0.08, acts_top - act_h - 0.03, "action", ha="right", va="top", fontsize=ACTION_PT, color="0.3")
        for k in range(0, n, 10):  # the action index, the x axis both rows share
            ax.text(x0 + STEP_IN * (k + 0.5), acts_top - act_h - 0.03, str(k), ha="center", va="top",
                    fontsize=ACTION_PT, color="0.3")
        top -= _panel_height(pred_h, gold_h, act_h)
        if i < len(panels) - 1:
            ax.plot([0.1, width - 0.1], [top, top], color="0.8", lw=0.8)
    if path is not None:
        save_figure(fig, path, dpi=DPI)
    return drawn


def _draw_labels(ax, drawn: Drawn, placed: list[_Placed], lanes_top: float, lane_h: list[float], up: bool,
                 edge: float) -> None:
    """Labels in their lanes; a thin line in the segment's colour joins each to its segment. Lanes stack
    away from the bar: upwards from the predicted row (lanes_top is its lane 0's bottom), downwards from the
    gold row (lanes_top is its lane 0's top)."""
    pad = BOX_PAD * LABEL_PT / 72
    for j, lab in enumerate(placed):
        off = sum(lane_h[: lab.lane])
        if up:
            y_near = lanes_top + off + 0.05  # the box's edge nearest the bar
            y_text, va = y_near + pad, "bottom"
        else:
            y_near = lanes_top - off - 0.05
            y_text, va = y_near - pad, "top"
        colour = COLOURS[j % 10]
        ax.plot([lab.anchor, lab.x], [edge, y_near], color=colour, lw=0.8, zorder=1)
        drawn.labels.append(ax.text(lab.x, y_text, lab.text, ha="center", va=va, fontsize=LABEL_PT, zorder=3,
                                    bbox=dict(boxstyle=f"round,pad={BOX_PAD}", fc="white", ec=colour, lw=1.0)))
